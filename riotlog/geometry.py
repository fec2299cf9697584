"""Quaternion and rotation helpers on numpy arrays. Quaternions are (w, x, y, z)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def quat_mul(a: Any, b: Any, stack: Callable[..., Any] = np.stack) -> Any:
    """Hamilton product a * b of (..., 4) arrays: the project's one quaternion product.

    numpy arrays by default; torch tensors (on any device, gradients kept) with
    ``stack=torch.stack``, as the training augmentation calls it. The one specialisation
    elsewhere, ``riotlog.ingest.synth_motion.qmul`` (component-major, written in place, for
    the generator's inner loop), is tested to agree with this one (tests/test_geometry.py).
    """
    if stack is np.stack:
        a, b = np.asarray(a), np.asarray(b)
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], -1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def axis_angle_quat(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the x, y or z axis, (..., 4)."""
    half = np.asarray(angle, dtype=np.float64) / 2.0
    q = np.zeros(half.shape + (4,))
    q[..., 0] = np.cos(half)
    q[..., "xyz".index(axis) + 1] = np.sin(half)
    return q


def coremotion_quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """CoreMotion attitude as a quaternion: R = Rz(yaw) Rx(pitch) Ry(roll) (see OXIOD.md).

    The product qz(yaw) qx(pitch) qy(roll) written out: most of its terms are zero, and
    ingest computes it for every sample."""
    hz, hx, hy = (np.asarray(a, np.float64) / 2 for a in (yaw, pitch, roll))
    cz, sz, cx, sx, cy, sy = np.cos(hz), np.sin(hz), np.cos(hx), np.sin(hx), np.cos(hy), np.sin(hy)
    w, x, y, z = cz * cx, cz * sx, sz * sx, sz * cx  # qz(yaw) qx(pitch)
    return np.stack([w * cy - y * sy, x * cy - z * sy, w * sy + y * cy, z * cy + x * sy],
                    axis=-1)


def canonical(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions with w >= 0 (q and -q are the same rotation), and which were negated."""
    neg = q[..., 0] < 0
    return np.where(neg[..., None], -q, q), neg


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4): q v q*."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors or quaternions (..., k) scaled to unit norm."""
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped into [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def heading(q: np.ndarray) -> np.ndarray:
    """(...,) rad in [-pi, pi): the heading of attitudes q (..., 4) body -> world (z up), the
    angle of the twist about world z in the swing-twist split ``q = Rz(heading) * S`` where
    S turns about a horizontal axis (the tilt: it takes the body's up vector to world z).

    No Euler angles: it is well defined with the body upright (pitch 90°, where Euler yaw
    is in gimbal lock) and singular only for the body exactly upside down. For two attitudes
    with the same tilt, the difference of their headings is the rotation about z between them.
    """
    q = np.asarray(q, dtype=np.float64)
    return wrap_angle(2.0 * np.arctan2(q[..., 3], q[..., 0]))


def tilt(up_body: np.ndarray) -> np.ndarray:
    """(..., 4) the shortest-arc rotation T with ``T up_body = world z``, for the body's up
    vectors (..., 3) (any positive length): the attitude with the given tilt and heading 0.
    With the body exactly upside down, a half turn about x."""
    u = unit(up_body)
    q = np.stack([1.0 + u[..., 2], u[..., 1], -u[..., 0], np.zeros(u.shape[:-1])], axis=-1)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    flip = n[..., 0] < 1e-9
    return np.where(flip[..., None], np.array([0.0, 1.0, 0.0, 0.0]), q / np.where(n > 0, n, 1.0))


def lowpass(x: np.ndarray, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Zero-phase Gaussian low-pass (FFT) of ``x`` (n, ...) along axis 0: gain exp(-f²/2fc²)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 2:
        return x.copy()
    f = np.fft.rfftfreq(x.shape[0], 1.0 / rate_hz)
    gain = np.exp(-0.5 * (f / cutoff_hz) ** 2).reshape((-1,) + (1,) * (x.ndim - 1))
    return np.fft.irfft(np.fft.rfft(x, axis=0) * gain, x.shape[0], axis=0)


#: derived_attitude: the accelerometer's low-pass cut-off (measured: 2.1° median
#: tilt error against Vicon on the nexus 5 file, the best of 0.2-1 Hz and a complementary filter)
DERIVED_TILT_CUTOFF_HZ = 0.5
DERIVED_BIAS_S = 1.0  #: the gyro bias is the mean rate over the first second (sequences start at rest)


def up_from_accel(accel: np.ndarray, rate_hz: float = 100.0) -> np.ndarray:
    """(n, 3) the body's up vector (unit) for a device without CoreMotion attitude: the
    specific force ``accel`` (m/s², up at rest) low-passed at :data:`DERIVED_TILT_CUTOFF_HZ`,
    zero-phase (offline: it sees the whole stream)."""
    a = lowpass(accel, DERIVED_TILT_CUTOFF_HZ, rate_hz)
    norm = np.linalg.norm(a, axis=1, keepdims=True)
    return np.where(norm > 1e-6, a / np.maximum(norm, 1e-12), np.array([0.0, 0.0, 1.0]))


def derived_attitude(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                     rate_hz: float = 100.0) -> np.ndarray:
    """(n, 4) an attitude (w, x, y, z), body -> a z-up frame with an arbitrary heading, from the
    sensors alone, for devices without CoreMotion's: tilt from the zero-phase low-passed
    specific force ``accel`` (m/s², up at rest), heading from the integrated rate about that
    up axis of ``gyro`` (rad/s) less its mean over the first second. Offline (it sees the
    whole sequence), like CoreMotion's a reference frame of its own: q = Rz(yaw) * tilt."""
    t = np.asarray(t_ns, dtype=np.int64)
    n = t.shape[0]
    if n == 0:
        return np.zeros((0, 4))
    up = up_from_accel(accel, rate_hz)
    g = np.asarray(gyro, dtype=np.float64)
    live = (g != 0).any(axis=1)  # the first rows of some devices are zeros: not at rest, absent
    first = t - t[0] < DERIVED_BIAS_S * 1e9
    rest = first & live
    bias = g[rest].mean(axis=0) if rest.any() else np.zeros(3)
    rate = ((g - bias) * up).sum(axis=1) * live
    dt = np.diff(t, prepend=t[0]) / 1e9
    yaw = np.cumsum(rate * dt)
    return canonical(quat_mul(axis_angle_quat("z", yaw), tilt(up)))[0]


# --- the position error: one definition for the error channel, the errors view, the metrics ---
def position_error(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(n,) m: the 2D position error ``sqrt(dx² + dy²)`` of each sample, ``d = est - gt`` in
    the x-y plane (columns 0, 1 of (n, >= 2) positions); NaN where either is NaN.

    The one definition of the project's position error. Its users differ only in the
    ground truth they give it: the log's ``/est/V/error`` channel
    (:func:`riotlog.lake.channels.encode_error`) and the catalog's ``errors`` view
    (:func:`position_error_sql`, the same expression in SQL) take the raw ground truth the
    log holds; the metrics (:func:`riotlog.eval.metrics.position_errors`) take it after
    their Vicon repair (``repair_jumps``), so the two differ where a sample was repaired.
    """
    d = np.asarray(est, dtype=np.float64)[:, :2] - np.asarray(gt, dtype=np.float64)[:, :2]
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def position_error_sql(est: str, gt: str, dims: int = 2) -> str:
    """:func:`position_error` in DuckDB SQL, between the ``pos_x``, ``pos_y`` columns of the
    relations named ``est`` and ``gt`` (``dims=3``: ``pos_z`` too, the 3D error): the same
    operations, so the same value to the last bit."""
    terms = [f"({est}.pos_{c} - {gt}.pos_{c}) * ({est}.pos_{c} - {gt}.pos_{c})"
             for c in "xyz"[:dims]]
    return f"sqrt({' + '.join(terms)})"


# --- an estimate's covariance in the x-y plane: the covariance channel, the metrics ---
def xy_sigma(cov: np.ndarray) -> np.ndarray:
    """(n,) m: the x-y sigma ``sqrt((cov_xx + cov_yy) / 2)`` of (n, 3, 3) (or (n, 2, 2))
    position covariances (m²): the root of the mean variance over x and y, the one width of
    the x-y ellipse that the covariance channel (``sigma_xy_m``) and ``riotlog eval``
    (``sigma_xy_m``: its median over a sequence) give."""
    c = np.asarray(cov, dtype=np.float64)
    return np.sqrt(0.5 * (c[:, 0, 0] + c[:, 1, 1]))


def xy_ellipse(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 1-sigma ellipse of the x-y block of (n, 3, 3) (or (n, 2, 2)) covariances (m²):
    (semi-major (n,) m, semi-minor (n,) m, angle (n,) rad in [-pi/2, pi/2] of the major axis
    from x towards y), the square roots of the block's eigenvalues and its first eigenvector's
    direction (a rounding below zero of the smaller eigenvalue is taken as zero)."""
    c = np.asarray(cov, dtype=np.float64)
    a, b, d = c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]
    mean = 0.5 * (a + d)
    r = np.hypot(0.5 * (a - d), b)
    return (np.sqrt(mean + r), np.sqrt(np.maximum(mean - r, 0.0)),
            0.5 * np.arctan2(2.0 * b, a - d))


# --- the direction of travel: the arrows of the /gt/travel and /est/V/travel channels ---
#: travel_yaw's defaults: riotlog.schemas.names.TRAVEL_WINDOW_S and TRAVEL_MIN_SPEED_M_S
#: (the foundation imports no stage; tests/test_geometry.py checks that they agree)
TRAVEL_WINDOW_S = 1.0
TRAVEL_MIN_SPEED_M_S = 0.2


def travel_yaw(t_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray | None = None, *,
               window_s: float = TRAVEL_WINDOW_S,
               min_speed: float = TRAVEL_MIN_SPEED_M_S) -> np.ndarray:
    """(n,) rad in [-pi, pi): the direction of travel of a trajectory, the angle from x
    towards y of its horizontal displacement over the last ``window_s`` seconds
    (1 s): ``pos(t) - pos(t - window_s)``, from the earliest sample
    where less than that is there.

    Where the horizontal speed over that span is under ``min_speed`` m/s
    (0.2 m/s), or positions are NaN, the last direction is held;
    before the first movement, the first direction of travel; a trajectory that never moves
    keeps the yaw of its first pose's +x axis (``quat`` (n, 4) or (4,) w, x, y, z; 0 without
    one). ``t_ns`` (n,) int ns, non-decreasing; ``pos`` (n, >= 2) m.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    p = np.asarray(pos, dtype=np.float64)[:, :2]
    n = t.shape[0]
    if n == 0:
        return np.zeros(0)
    back = np.searchsorted(t, t - round(window_s * 1e9), side="left")  # (n,) earliest in the span
    d = p - p[back]  # (n, 2) m
    dt = (t - t[back]) / 1e9
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(d[:, 0], d[:, 1]) / dt
    moving = (dt > 0) & np.isfinite(speed) & (speed >= min_speed)
    if not moving.any():
        if quat is None:
            return np.zeros(n)
        q = np.asarray(quat, dtype=np.float64).reshape(-1, 4)[0]
        x = rotate(q, np.array([1.0, 0.0, 0.0]))
        return np.full(n, wrap_angle(np.arctan2(x[1], x[0])))
    last = np.where(moving, np.arange(n), -1)
    last = np.maximum.accumulate(last)  # (n,) the latest moving sample at or before each
    last[last < 0] = int(np.flatnonzero(moving)[0])  # before the first movement: its direction
    return wrap_angle(np.arctan2(d[last, 1], d[last, 0]))


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(n, 4) w, x, y, z: rotations by ``yaw`` (n,) rad about world z (+x turned to ``yaw``)."""
    return axis_angle_quat("z", np.asarray(yaw, dtype=np.float64))
