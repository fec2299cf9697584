"""One sequence in memory: the IMU stream and the ground truth, in SI units, as arrays.

This is what ingest makes from the CSV files, what a log is written from, and what the
tables hold row for row. Arrays are indexed by sample: row k is at ``t_ns[k]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Quality:
    """Counts of the source's quirks; every one is also flagged per sample."""

    imu_duplicates: int = 0  #: IMU rows equal to the previous row in columns 1-15
    vicon_repeats: int = 0  #: Vicon positions equal to the previous row's
    vicon_jumps: int = 0  #: steps of more than VICON_JUMP_M between consecutive rows
    quat_flips: int = 0  #: rows whose stored quaternion has the opposite sign of the previous


@dataclass
class Recording:
    seq_id: str
    metadata: dict[str, str]
    t_ns: np.ndarray  #: (n,) int64, nanoseconds from the first sample
    attitude_rpy: np.ndarray  #: (n, 3) float32 CoreMotion roll, pitch, yaw, rad
    attitude: np.ndarray  #: (n, 4) float32 CoreMotion attitude quaternion (w, x, y, z)
    gyro: np.ndarray  #: (n, 3) float32 rotation rate, rad/s
    accel: np.ndarray  #: (n, 3) float32 specific force, m/s^2 (points up at rest)
    gravity: np.ndarray  #: (n, 3) float32 gravity in the body frame, m/s^2
    user_accel: np.ndarray  #: (n, 3) float32 acceleration without gravity, m/s^2
    mag: np.ndarray  #: (n, 3) float32 magnetic field, microtesla
    vicon_frame: np.ndarray  #: (n,) int64 Vicon frame counter
    pos: np.ndarray  #: (n, 3) float64 ground-truth position, m (world frame, z up)
    quat: np.ndarray  #: (n, 4) float64 ground-truth attitude (w, x, y, z), w >= 0
    flags: np.ndarray  #: (n,) uint16 FLAG_* bits
    quality: Quality = field(default_factory=Quality)

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])

    def duration_s(self) -> float:
        return float(self.t_ns[-1] - self.t_ns[0]) / 1e9 if self.n else 0.0

    def distance_m(self) -> float:
        """Length of the ground-truth path in the x-y plane, m."""
        if self.n < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.pos[:, :2], axis=0), axis=1).sum())
