"""Simulated motion: walks from the synthetic generator's physics, with the IMU a baseline
or a heading source gets and the ground truth it must not."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riotlog import geometry
from riotlog.ingest import synth_motion as sm
from riotlog.odometry import baselines as B
from riotlog.schemas import names

HANDHELD, POCKET, HANDBAG, TROLLEY = names.ATTACHMENTS
WALKING, SLOW_WALKING, RUNNING = names.ACTIVITIES


@dataclass
class Walk:
    """A simulated sequence: the IMU a baseline gets, the ground truth it must not."""

    t_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    attitude: np.ndarray  #: CoreMotion's, with its own yaw reference and drift
    pos: np.ndarray  #: (n, 3) marker position, m
    quat: np.ndarray  #: (n, 4) marker attitude
    steps: float  #: steps taken, from the simulated stride phase

    def imu(self) -> tuple[np.ndarray, ...]:
        return self.t_ns, self.gyro, self.accel, self.mag, self.attitude


def simulate(attachment: str, activity: str, seconds: float, stream: list[int]) -> Walk:
    """A walk from the synthetic generator's physics (riotlog.ingest.synth_motion)."""
    n = int(seconds * names.SYN_RATE_HZ)
    rng = np.random.default_rng(stream)
    model = sm.MotionModel.draw(rng, attachment, activity, n)
    motion = model.chunk(0, n)
    imu = sm.ImuModel.draw(rng, sm.SensorErrors.draw(rng), attachment,
                           model.heading0).readings(rng, motion, 0)
    psi, speed = model.psi[sm.PAD:-sm.PAD], model.speed[sm.PAD:-sm.PAD]
    moving = 1.0 - np.exp(-((speed / 0.2) ** 2)) > 0.5  # the gait's own "walking" weight
    steps = float((np.diff(psi, prepend=psi[0]) / np.pi)[moving].sum())  # π of ψ a step
    marker = geometry.canonical(geometry.quat_mul(motion.attitude.T, B.phone_to_marker()))[0]
    return Walk(np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS, imu.rate.T, imu.force.T,
                imu.mag.T, geometry.coremotion_quat(*imu.euler), motion.position.T, marker,
                steps)

