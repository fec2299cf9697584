"""A network's window steps made from a known trajectory, as the recursion
(riotlog.train.estimator) chains them, and a flat walk whose sensors have exactly the noises
riotlog.odometry.ekf assumes: what the filter's tests fuse."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riotlog import geometry
from riotlog.odometry import ekf
from riotlog.odometry import heading as H
from riotlog.schemas import names

WINDOW, STRIDE = 100, 50


def starts(n: int, window: int = WINDOW, stride: int = STRIDE) -> list[int]:
    """The recursion's window starts: 0, S, 2S, ... and one ending at the last sample."""
    from riotlog.train.estimator import _starts

    return _starts(n, window, stride)


def network(pos: np.ndarray, psi_true: np.ndarray, psi_net: np.ndarray, *,
            cov: np.ndarray | None = None, rng: np.random.Generator | None = None,
            window: int = WINDOW, stride: int = STRIDE) -> tuple[np.ndarray, ekf.Steps]:
    """(est (n, 3), steps): a level-frame network that sees each window's true displacement
    in the phone's level frame (turned by the true heading ``psi_true`` at its anchor), adds a
    random walk of covariance ``cov`` (3, 3) m² at the window's last step (if given), and is
    turned into the world by ``psi_net`` at the anchor, chained as the recursion chains it:
    a window's new samples are its anchor's estimate plus its own displacements."""
    n = pos.shape[0]
    est = np.zeros((n, 3))
    est[0] = pos[0]
    known = 1
    rows = []
    chol = None if cov is None else np.linalg.cholesky(cov / (window - 1))
    for a in starts(n, window, stride):
        end = min(a + window, n)
        rel = geometry.rotate(geometry.axis_angle_quat("z", -psi_true[a]), pos[a:end] - pos[a])
        if chol is not None:
            inc = rng.normal(size=(end - a, 3)) @ chol.T
            inc[0] = 0.0
            rel = rel + np.cumsum(inc, axis=0)
        world = geometry.rotate(geometry.axis_angle_quat("z", psi_net[a]), rel)
        k = known - a
        est[a + k : end] = est[a] + world[k:]
        known = end
        b = end - 1
        rows.append((a, b, rel[b - a], None if cov is None else cov * (b - a) / (window - 1),
                     psi_net[a]))
    steps = ekf.Steps(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                      np.array([r[2] for r in rows]),
                      None if cov is None else np.stack([r[3] for r in rows]),
                      np.array([r[4] for r in rows]))
    return est, steps


FIELD = np.array([16.0, -6.0, -38.0])  #: µT, the world's field


@dataclass
class FlatWalk:
    """A phone carried flat (tilt none), walking a wandering path at a steady speed; its gyro
    and magnetometer have the noises of ``noise`` (riotlog.odometry.ekf.Noise) exactly."""

    t_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    attitude: np.ndarray
    pos: np.ndarray  #: (n, 3) m, truth
    psi: np.ndarray  #: (n,) rad, the phone's true heading
    marker: np.ndarray  #: (n, 4) the marker's true attitude
    bias: float  #: rad/s, the gyro's bias about the vertical

    def imu(self) -> tuple[np.ndarray, ...]:
        return self.t_ns, self.gyro, self.accel, self.mag, self.attitude


def flat_walk(seconds: float, seed: int, *, noise: ekf.Noise = ekf.DEFAULT_NOISE,
              bias: float | None = None, mag_offset_deg: float = 0.0,
              speed: float = 1.2) -> FlatWalk:
    """``seconds`` of walking. The gyro about z reads the heading rate plus ``bias`` (drawn
    from the filter's initial bias if None) plus white noise of the filter's heading random
    walk; the magnetometer reads the world's field turned by the true heading plus, in each
    ``noise.mag_every_s`` period, one offset drawn from ``noise.mag_deg`` (plus
    ``mag_offset_deg`` throughout)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * names.SYN_RATE_HZ) + 1
    dt = 1.0 / names.SYN_RATE_HZ
    t = np.arange(n) * dt
    rate = np.zeros(n)
    for f, amp in ((0.013, 0.35), (0.041, 0.25), (0.11, 0.15)):  # turning, rad/s
        rate += amp * np.sin(2 * math.pi * f * t + rng.uniform(0, 2 * math.pi))
    psi = 0.4 + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    walk_dir = psi + 0.3  # the walking direction, a constant angle off the phone's heading
    vel = speed * np.stack([np.cos(walk_dir), np.sin(walk_dir), np.zeros(n)], 1)
    pos = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, 0)])
    pos += [1.0, -2.0, 1.1]
    b = float(rng.normal(0, noise.bias0_deg_s * math.pi / 180)) if bias is None else bias
    sig = noise.heading_rw_deg * math.pi / 180 / math.sqrt(dt)  # white rate noise, rad/s
    gz = rate + b + rng.normal(0, sig, n)
    gyro = np.stack([np.zeros(n), np.zeros(n), gz], 1)
    every = round(noise.mag_every_s / dt)
    blocks = rng.normal(0, noise.mag_deg * math.pi / 180, n // every + 2)
    # the block k*every - every + 1 .. k*every is the filter's k-th reading
    err = blocks[(np.arange(n) + every - 1) // every] + math.radians(mag_offset_deg)
    q_mag = geometry.axis_angle_quat("z", psi + err)
    mag = geometry.rotate(geometry.quat_conj(q_mag), np.broadcast_to(FIELD, (n, 3)))
    accel = np.broadcast_to([0.0, 0.0, names.G], (n, 3)).copy()
    q = geometry.axis_angle_quat("z", psi)
    attitude = geometry.quat_mul(geometry.axis_angle_quat("z", 1.3), q)  # CoreMotion's own yaw
    return FlatWalk(np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS, gyro, accel, mag,
                    attitude, pos, psi, H.marker_attitude(q), b)
