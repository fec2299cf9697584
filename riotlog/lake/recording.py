"""One sequence in memory: the IMU stream and the ground truth, in SI units, as arrays.

This is what ingest makes from the CSV files, what a log is written from, and what the
tables hold row for row. Arrays are indexed by sample: row k is at ``t_ns[k]``.

A device without CoreMotion (the nexus 5) has no attitude, gravity or user acceleration:
those arrays are None (``imu_fields`` lists what the device measured), never zeros. A
sample without ground truth (flags in ``names.FLAGS_NO_GT``) has NaN position and attitude.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from riotlog.schemas import names


@dataclass
class Quality:
    """Counts of the source's quirks; every one is also flagged per sample."""

    imu_duplicates: int = 0  #: IMU rows equal to the previous row in columns 1-15
    vicon_repeats: int = 0  #: Vicon positions equal to the previous row's
    vicon_jumps: int = 0  #: steps of more than VICON_JUMP_M between consecutive rows
    quat_flips: int = 0  #: rows whose stored quaternion has the opposite sign of the previous
    imu_reordered: int = 0  #: IMU rows stored out of time order (large scale), sorted
    imu_zero_rows: int = 0  #: rows whose gyro or magnetometer is all zero (nexus 5 start-up)
    gt_missing: int = 0  #: samples without ground truth (any of names.FLAGS_NO_GT)
    gt_stale: int = 0  #: samples on held (stale) Tango rows, interpolated


@dataclass
class Recording:
    seq_id: str
    metadata: dict[str, str]
    #: (n,) int64 ns, the recording's unix time (names.TIME_SOURCE_*), non-decreasing
    t_ns: np.ndarray
    attitude_rpy: np.ndarray | None  #: (n, 3) float32 CoreMotion roll, pitch, yaw, rad
    attitude: np.ndarray | None  #: (n, 4) float32 CoreMotion attitude quaternion (w, x, y, z)
    gyro: np.ndarray  #: (n, 3) float32 rotation rate, rad/s
    accel: np.ndarray  #: (n, 3) float32 specific force, m/s^2 (points up at rest)
    gravity: np.ndarray | None  #: (n, 3) float32 gravity in the body frame, m/s^2
    user_accel: np.ndarray | None  #: (n, 3) float32 acceleration without gravity, m/s^2
    mag: np.ndarray  #: (n, 3) float32 magnetic field, microtesla
    vicon_frame: np.ndarray  #: (n,) int64 Vicon frame counter (Tango: the Tango row, -1 if none)
    pos: np.ndarray  #: (n, 3) float64 ground-truth position, m (world frame, z up); NaN: none
    quat: np.ndarray  #: (n, 4) float64 ground-truth attitude (w, x, y, z), w >= 0; NaN: none
    flags: np.ndarray  #: (n,) uint16 FLAG_* bits
    quality: Quality = field(default_factory=Quality)
    sample: np.ndarray | None = None  #: (n,) row index in the source file (None: 0, 1, ...)
    gt_source: str = names.GT_VICON
    #: per-sequence figures for the sequences table (the Tango alignment's), column -> value
    figures: dict = field(default_factory=dict)
    time_source: str = names.TIME_SOURCE_NONE  #: where t_ns's absolute time comes from
    #: +- ns of t_ns's absolute time (the spacing of samples is exact); None: no date
    time_precision_ns: int | None = None

    def clock_metadata(self) -> dict[str, str]:
        """The METADATA_SEQUENCE entries that say what the log's clock means."""
        start = int(self.t_ns[0]) if self.n else 0
        secs, ns = divmod(start, names.NS_PER_S)
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(secs)) + f".{ns:09d}Z"
        prec = ("" if self.time_precision_ns is None
                else f"{self.time_precision_ns / names.NS_PER_S:.9f}".rstrip("0").rstrip("."))
        return {names.START_TIME_KEY: stamp, names.START_NS_KEY: str(start),
                names.TIME_SOURCE_KEY: self.time_source, names.TIME_PRECISION_KEY: prec}

    @property
    def imu_fields(self) -> tuple[str, ...]:
        """The /imu fields the device measured, in names.IMU_FIELDS_ALL order."""
        have = {names.IMU_FIELD_GRAVITY: self.gravity, names.IMU_FIELD_USER_ACCEL: self.user_accel,
                names.IMU_FIELD_ATTITUDE: self.attitude}
        return tuple(f for f in names.IMU_FIELDS_ALL if have.get(f, self.gyro) is not None)

    @property
    def samples_index(self) -> np.ndarray:
        return self.sample if self.sample is not None else np.arange(self.n, dtype=np.int64)

    @property
    def has_gt(self) -> np.ndarray:
        """(n,) bool: the samples with ground truth."""
        return (self.flags & names.FLAGS_NO_GT) == 0

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])

    def duration_s(self) -> float:
        return float(self.t_ns[-1] - self.t_ns[0]) / 1e9 if self.n else 0.0

    def distance_m(self) -> float:
        """Length of the ground-truth path in the x-y plane, m, summed over consecutive
        samples that both have ground truth (a drop-out adds nothing)."""
        if self.n < 2:
            return 0.0
        step = np.linalg.norm(np.diff(self.pos[:, :2], axis=0), axis=1)
        return float(np.nansum(step))
