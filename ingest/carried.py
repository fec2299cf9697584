"""The phone's attitude in the ground truth's world, where the ground truth tracks another body.

Large scale's ground truth is a Google Tango phone the walker carries beside the recording
phone, not rigidly attached to it (no constant rotation fits their body rates,
``docs/oxiod.md``): its positions are the walker's path, its attitude is the Tango's own.
Taken as the phone's (through the Vicon marker's mounting), it puts the phone's heading
about 155° off on 9 of the 10 real files, so a network trained on them learns the walking
direction backwards (``docs/odometry.md``).

The phone's own attitude is known up to its heading: CoreMotion's has the tilt right and a
yaw on an arbitrary reference that drifts. The missing rotation about the vertical, θ(t), is
the one that best maps the phone's acceleration (CoreMotion's user acceleration turned into
its world) onto the ground truth's (the second derivative of its positions), both low-passed
to :data:`CUTOFF_HZ`: as complex numbers ``z = a_x + i a_y``, θ is the angle of
``Σ conj(z_phone) z_gt`` over a sliding window of :data:`WINDOW_S` (a window follows the drift
of CoreMotion's yaw). Measured on the 20 real Vicon sequences with CoreMotion attitude, against
the phone's heading from the marker: median error 7.1°, 90th percentile 19.6° (handheld
4-5°, the worst iPhone 5 file 26°; the fit's correlation ``carried_r`` 0.25-0.96). The marker's
own heading is 163-180° from the fitted phone's there (``carried_turn_deg``): the 172° mounting
riotlog assumes. On large scale the Tango's own heading is 9-19° from the phone's on 9 files,
-131° on floor1-4 (``carried_r`` 0.43-0.72: the two bodies bounce apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riotlog import geometry
from riotlog.schemas import names

CUTOFF_HZ = 1.0  #: both accelerations low-passed here: the two bodies bounce apart in the gait band
WINDOW_S = 30.0  #: the sliding window of the fit (s): long enough for a few turns
_RATE = names.SYN_RATE_HZ


@dataclass(frozen=True)
class CarriedAttitude:
    """The phone's attitude turned onto the ground truth's world, and how well it fits."""

    quat: np.ndarray  #: (n, 4) phone body -> ground-truth world (w, x, y, z), NaN without ground truth
    r: float  #: the correlation of the two accelerations, the phone's turned by the fit
    turn_deg: float  #: circular mean of (the ground truth's own heading - the phone's fitted)

    def marker(self) -> np.ndarray:
        """(n, 4) the same attitude as the Vicon marker's would be, the samples table's
        convention: ``q_phone * Rz(PHONE_TO_MARKER_YAW_DEG)``."""
        mount = geometry.axis_angle_quat("z", np.radians(names.PHONE_TO_MARKER_YAW_DEG))
        return geometry.quat_mul(self.quat, mount)

    def figures(self) -> dict:
        return {"carried_r": round(self.r, 4), "carried_turn_deg": round(self.turn_deg, 2)}


def _complex_xy(v: np.ndarray) -> np.ndarray:
    return v[:, 0] + 1j * v[:, 1]


def _window_sum(z: np.ndarray, k: int) -> np.ndarray:
    """Centred sums of ``z`` over ``k`` samples (fewer at the ends)."""
    c = np.concatenate([[0], np.cumsum(z)])
    i = np.arange(z.shape[0])
    lo, hi = np.clip(i - k // 2, 0, z.shape[0]), np.clip(i + (k - k // 2), 0, z.shape[0])
    return c[hi] - c[lo]


def phone_attitude(attitude: np.ndarray, user_accel: np.ndarray, gt_pos: np.ndarray,
                   gt_quat: np.ndarray) -> CarriedAttitude:
    """``attitude`` (n, 4) CoreMotion's, phone -> its world; ``user_accel`` (n, 3) m/s² in the
    phone's frame, as the IMU file stores it (the negated acceleration: ``docs/oxiod.md``);
    ``gt_pos`` (n, 3) m and ``gt_quat`` (n, 4) the ground truth on the same 100 Hz samples,
    NaN where there is none. The result is NaN where the ground truth is (everywhere, with
    ``r`` 0, where fewer than two samples have some)."""
    att = geometry.unit(np.asarray(attitude, np.float64))
    has = np.isfinite(gt_pos).all(axis=1)
    if has.sum() < 2:
        return CarriedAttitude(np.full(att.shape, np.nan), 0.0, float("nan"))
    idx = np.arange(gt_pos.shape[0])
    filled = np.stack([np.interp(idx, idx[has], gt_pos[has, i]) for i in range(3)], axis=1)
    # the line from the first position to the last taken out first: the FFT's low-pass sees
    # the path as periodic, and its jump back would ring at both ends (a line has no acceleration)
    line = filled[0] + (filled[-1] - filled[0]) * (idx / max(len(idx) - 1, 1))[:, None]
    pos = geometry.lowpass(filled - line, CUTOFF_HZ, _RATE)
    acc_gt = np.zeros_like(pos)
    acc_gt[1:-1] = (pos[2:] - 2.0 * pos[1:-1] + pos[:-2]) * (_RATE * _RATE)
    acc_phone = geometry.lowpass(-geometry.rotate(att, np.asarray(user_accel, np.float64)),
                                 CUTOFF_HZ, _RATE)
    zp, zg = _complex_xy(acc_phone), _complex_xy(acc_gt)
    # a sample counts where it and its neighbours have ground truth (the difference is real)
    valid = has & np.roll(has, 1) & np.roll(has, -1)
    valid[[0, -1]] = False
    c = np.where(valid, np.conj(zp) * zg, 0.0)
    theta = np.angle(_window_sum(c, int(WINDOW_S * _RATE)))  # in [-pi, pi]
    quat = geometry.quat_mul(geometry.axis_angle_quat("z", theta), att)
    quat[~has] = np.nan
    # how well the fitted turn maps one acceleration onto the other (the drift taken out)
    fitted = np.sum(np.real(c * np.exp(-1j * theta)))
    power = np.sqrt(np.sum(np.abs(zp[valid]) ** 2) * np.sum(np.abs(zg[valid]) ** 2))
    r = float(fitted / power) if power > 0 else 0.0
    ok = has & np.isfinite(gt_quat).all(axis=1)
    d = geometry.heading(geometry.unit(np.where(ok[:, None], gt_quat, 1.0))) - geometry.heading(quat)
    turn = float(np.degrees(np.angle(np.mean(np.exp(1j * d[ok]))))) if ok.any() else float("nan")
    return CarriedAttitude(quat, r, turn)
