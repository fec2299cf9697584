"""Methods that learn nothing, to show beside every model: standing still, strapdown
integration and pedestrian dead reckoning.

Each is a function with the one honest signature of :data:`Baseline`::

    (t_ns, gyro, accel, mag, attitude, pos0, quat0) -> (pos (n, 3), quat (n, 4))

``t_ns`` (n,) int64 ns; ``gyro`` (n, 3) rad/s; ``accel`` (n, 3) specific force m/s^2
(points up at rest); ``mag`` (n, 3) µT; ``attitude`` (n, 4) CoreMotion quaternion (w, x, y,
z), body -> CoreMotion's reference frame, whose yaw reference is arbitrary; ``pos0`` (3,) m
and ``quat0`` (4,) (w, x, y, z) the ground-truth pose (Vicon marker, world frame) at the
first sample. That first pose is all a baseline sees of the ground truth: the signature
has no room for more. Outputs are in the ground truth's terms: positions of the marker in
the world frame (m) and the marker's attitude (w, x, y, z, w >= 0), so they compare
directly with ``pos`` and ``quat`` of the samples table. Inputs are never modified.
Stationary and strapdown use neither ``gyro`` nor ``mag`` (strapdown takes CoreMotion's
attitude, which already fuses the gyro); PDR takes its heading from the magnetometer-aided
filter of :mod:`riotlog.odometry.heading`, self-aligned (a baseline learns nothing).

**World alignment.** CoreMotion's reference frame has z up (its gravity is good) but an
arbitrary yaw; the Vicon world also has z up. The phone's world attitude at t0 is the
marker's, ``quat0``, with the constant phone -> marker rotation taken off (OxIOD.md: about
172° about z plus about 3° of tilt, :data:`PHONE_TO_MARKER_YAW_DEG`); the rotation from
CoreMotion's frame to the world is that times ``attitude[0]*``, of which only the rotation
about z (its twist about z) is kept: the tilt comes from CoreMotion itself. The same
alignment is then applied at every sample; CoreMotion's yaw drift is not corrected (strapdown).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from riotlog import geometry
from riotlog.odometry import heading as heading_sources
from riotlog.odometry.estimator import Estimate, SequenceInput
from riotlog.errors import RiotlogError
from riotlog.schemas import names

#: The signature every baseline (and every honest estimator) has.
Baseline = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                     np.ndarray], tuple[np.ndarray, np.ndarray]]

# --- constants -----------------------------------------------------------------------------
#: The phone -> marker rotation about z (degrees): see :mod:`riotlog.odometry.heading`.
PHONE_TO_MARKER_YAW_DEG = heading_sources.PHONE_TO_MARKER_YAW_DEG

#: A fixed forward direction in the phone's body frame, halfway between its top (+y) and
#: its back (-z): its horizontal part points ahead for a phone held in front, from flat
#: (top ahead) to upright with the screen towards the walker (back ahead). PDR used it at
#: first; it fails where the phone is carried reversed (6 of the 10 multi-device handheld
#: sequences) or in a pocket or bag, so PDR now finds the walking direction from the
#: acceleration (:func:`walking_direction`). Kept for :func:`heading`.
PDR_FORWARD_BODY = np.array([0.0, 1.0, -1.0]) / np.sqrt(2.0)
#: PDR: Hann window (s) low-passing the specific-force magnitude (half power near 3 Hz,
#: above walking's and running's step rates of 1.3-2.8 Hz).
PDR_LOWPASS_S = 0.25
#: PDR: Hann window (s) of the slow part taken off the level-frame acceleration before its
#: principal axis is fitted (posture changes, gravity leaking through the tilt).
PDR_DETREND_S = 2.0
#: PDR: the walking direction's sign. Walking, the body decelerates along the walking
#: direction just after the foot strikes (the vertical acceleration's peak): the mean of
#: a_vertical(t) * a_forward(t + PDR_GAIT_LAG_S) is negative when the axis points ahead.
#: It gave the right sign on every handheld and pocket sequence of 22 real ones
#: (docs/odometry.md); it fails running (once) and the handbag (where the axis itself is off).
PDR_GAIT_LAG_S = 0.15
#: PDR: least time between two steps, s.
PDR_MIN_STEP_S = 0.3
#: PDR: a step is a peak of the low-passed magnitude at least this far above G, m/s^2 ...
PDR_PEAK_MIN = 0.25
#: ... with a peak-to-trough swing (a_max - a_min over the step) at least this big, m/s^2.
#: Both chosen on the synthetic generator so that slow walking (0.5 m/s, the weakest
#: bounce) still counts within 5% while a trolley's rolling vibration (4-14 Hz, removed by
#: the low-pass) gives none.
PDR_SWING_MIN = 0.6
#: PDR: a step after a longer pause than this (s) is taken to start this long before its peak.
PDR_MAX_STEP_S = 1.0
#: PDR: the mean step length, m. Measured on the 19 real walking Vicon sequences of an OxIOD
#: root (all but the two trolleys, which take no steps, and running): their ground-truth path
#: (2D, every 0.5 s) over the steps :func:`detect_steps` finds, 0.547 m (per sequence 0.45-0.58;
#: pocket and handbag as long as in the hand). Chosen there only; checked on the ten
#: large-scale walks, whose walker steps 0.61-0.64 m: PDR walks 86-88% of their Tango path.
PDR_STEP_M = 0.547
#: PDR: Weinberg's exponent, L ~ (a_max - a_min)^(1/4): within a walk a step's length follows
#: its swing about the walk's median swing (:func:`step_lengths`).
WEINBERG_EXPONENT = 0.25


phone_to_marker = heading_sources.phone_to_marker
marker_attitude = heading_sources.marker_attitude


# --- shared pieces ---------------------------------------------------------------------------
def _check(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
           attitude: np.ndarray, pos0: np.ndarray, quat0: np.ndarray) -> int:
    t = np.asarray(t_ns)
    n = t.shape[0] if t.ndim == 1 else -1
    if n < 1:
        raise RiotlogError(f"t_ns: expected shape (n,) with n >= 1, got {t.shape}")
    for name, a, k in (("gyro", gyro, 3), ("accel", accel, 3), ("mag", mag, 3),
                       ("attitude", attitude, 4)):
        if np.shape(a) != (n, k):
            raise RiotlogError(f"{name}: expected shape ({n}, {k}), got {np.shape(a)}")
    if np.shape(pos0) != (3,) or np.shape(quat0) != (4,):
        raise RiotlogError(f"pos0 and quat0: expected shapes (3,) and (4,), got "
                           f"{np.shape(pos0)} and {np.shape(quat0)}")
    if n > 1 and np.any(np.diff(t) < 0):  # equal neighbours: repeated IMU stamps (large scale)
        k = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise RiotlogError(f"t_ns: timestamps must not decrease (sample {k + 1}: {int(t[k + 1])} "
                           f"ns after {int(t[k])} ns)")
    return n


def _unit(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def world_yaw(attitude0: np.ndarray, quat0: np.ndarray) -> float:
    """The yaw (rad) of CoreMotion's reference frame in the world at t0: the twist about z
    of ``quat0 * phone_to_marker()* * attitude0*``."""
    q_phone0 = geometry.quat_mul(_unit(quat0), geometry.quat_conj(phone_to_marker()))
    q = geometry.quat_mul(q_phone0, geometry.quat_conj(_unit(attitude0)))
    w, z = float(q[0]), float(q[3])
    if abs(w) < 1e-12 and abs(z) < 1e-12:
        return 0.0  # CoreMotion's z upside down against the world's: no twist to speak of
    return 2.0 * float(np.arctan2(z, w))


def world_attitude(attitude: np.ndarray, quat0: np.ndarray) -> np.ndarray:
    """(n, 4) the phone's attitude body -> world: CoreMotion's ``attitude`` (n, 4) turned
    about z by :func:`world_yaw` at t0 (:func:`riotlog.odometry.heading.coremotion`)."""
    return heading_sources.coremotion(attitude, quat0)


def _seconds(t_ns: np.ndarray) -> np.ndarray:
    t = np.asarray(t_ns, dtype=np.int64)
    return (t - t[0]).astype(np.float64) / names.NS_PER_S


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral of y (n, k) over t (n,) s, 0 at t[0]."""
    out = np.zeros_like(y)
    if y.shape[0] > 1:
        dt = np.diff(t)[:, None]
        np.cumsum(0.5 * dt * (y[1:] + y[:-1]), axis=0, out=out[1:])
    return out


# --- the baselines ---------------------------------------------------------------------------
def stationary(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
               attitude: np.ndarray, pos0: np.ndarray,
               quat0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Never moves: the first pose at every sample. In OxIOD's small looped arena this
    scores an ATE near 3 m, better than most honest IMU-only methods, and an RTE at 1 s
    equal to the walking speed (OXIOD.md)."""
    n = _check(t_ns, gyro, accel, mag, attitude, pos0, quat0)
    q0 = geometry.canonical(np.asarray(quat0, dtype=np.float64))[0]  # as given, sign aside
    return (np.tile(np.asarray(pos0, dtype=np.float64), (n, 1)), np.tile(q0, (n, 1)))


def strapdown(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
              attitude: np.ndarray, pos0: np.ndarray,
              quat0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Strapdown inertial navigation: the specific force rotated into the world by the
    aligned CoreMotion attitude, minus gravity (G = 9.80665 m/s^2, up), integrated twice
    with the trapezoidal rule from rest at ``pos0`` (every OxIOD sequence starts at rest).
    Sensor bias and attitude error make it diverge quadratically in time; that is what it
    is here to show. No correction of any kind is applied. The gyro is not used: the
    attitude is CoreMotion's, which already fuses it."""
    _check(t_ns, gyro, accel, mag, attitude, pos0, quat0)
    q = world_attitude(attitude, quat0)
    acc = geometry.rotate(q, np.asarray(accel, dtype=np.float64))  # (n, 3) m/s^2, world
    acc[:, 2] -= names.G
    t = _seconds(t_ns)
    vel = _cumtrapz(acc, t)  # (n, 3) m/s, from rest
    pos = np.asarray(pos0, dtype=np.float64) + _cumtrapz(vel, t)
    return pos, marker_attitude(q)


def _lowpass(x: np.ndarray, t: np.ndarray, span_s: float = PDR_LOWPASS_S) -> np.ndarray:
    """Zero-phase Hann-window moving average over ``span_s``, ends padded by reflection."""
    period = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0 / names.SYN_RATE_HZ
    half = max(1, round(0.5 * span_s / period))
    win = np.hanning(2 * half + 3)[1:-1]
    win /= win.sum()
    if x.shape[0] <= half:
        return np.full_like(x, x.mean())
    padded = np.pad(x, half, mode="reflect")
    return np.convolve(padded, win, mode="valid")


def detect_steps(t_ns: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steps in the specific force (n, 3) m/s^2: ``(peaks, swing)``, the sample index of
    each step's peak and its a_max - a_min (m/s^2).

    The magnitude |accel| is low-passed (:data:`PDR_LOWPASS_S`); a step is a local maximum
    at least :data:`PDR_PEAK_MIN` above G, taken greedily by height with no two closer
    than :data:`PDR_MIN_STEP_S`; its swing is the peak minus the lowest value since the
    previous step (at most PDR_MAX_STEP_S back), and steps swinging less than
    :data:`PDR_SWING_MIN` are dropped (sway, not steps).
    """
    t = _seconds(t_ns)
    a = np.linalg.norm(np.asarray(accel, dtype=np.float64), axis=1)
    n = a.shape[0]
    if n < 3:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    smooth = _lowpass(a, t)
    peak = np.zeros(n, dtype=bool)
    peak[1:-1] = (smooth[1:-1] > smooth[:-2]) & (smooth[1:-1] >= smooth[2:])
    peak &= smooth > names.G + PDR_PEAK_MIN
    cand = np.flatnonzero(peak)
    taken: list[int] = []
    blocked = np.full(n, False)
    for i in cand[np.argsort(-smooth[cand], kind="stable")]:
        if blocked[i]:
            continue
        taken.append(int(i))
        lo = np.searchsorted(t, t[i] - PDR_MIN_STEP_S, side="right")
        hi = np.searchsorted(t, t[i] + PDR_MIN_STEP_S, side="left")
        blocked[lo:hi] = True
    steps = np.sort(np.array(taken, dtype=np.int64))
    swing = np.zeros(steps.shape[0])
    for s, i in enumerate(steps):
        back = np.searchsorted(t, t[i] - PDR_MAX_STEP_S, side="left")
        start = max(int(back), int(steps[s - 1]) if s else 0)
        swing[s] = smooth[i] - smooth[start:i + 1].min()
    keep = swing >= PDR_SWING_MIN
    return steps[keep], swing[keep]


def step_lengths(swing: np.ndarray) -> np.ndarray:
    """(steps,) m: each step's length, :data:`PDR_STEP_M` times Weinberg's
    ``(swing / median(swing))^(1/4)`` over the walk's own steps (``swing`` from
    :func:`detect_steps`, m/s^2).

    Weinberg's model ``K swing^(1/4)`` with one K (fitted on the generator, 0.42) ties the
    step to the bounce, and on the real sequences the bounce is the placement's, not the
    step's: the walking Vicon sequences step 0.45-0.58 m in every placement (median 0.55)
    while their median swing^(1/4) spans 1.18-1.46 (pocket and handbag bounce most), and the
    large-scale walker's 0.63 m steps swing like the room's. Normalised by the walk's own
    median the swing still shortens and lengthens the steps within a walk (turns, a
    change of pace: with one constant length the room's weighted ATE is 2.66 m against 2.60),
    and the scale is the one a pedometer takes, a step length. Offline: the median is the
    whole sequence's."""
    sw = np.asarray(swing, dtype=np.float64)
    if sw.size == 0:
        return np.zeros(0)
    return PDR_STEP_M * (sw / float(np.median(sw))) ** WEINBERG_EXPONENT


def heading(q_world_phone: np.ndarray) -> np.ndarray:
    """(n,) rad: the heading in the world x-y plane of :data:`PDR_FORWARD_BODY`, from the
    rotation itself (no Euler angles, so no gimbal lock with the phone upright)."""
    q = np.asarray(q_world_phone, dtype=np.float64)
    fwd = geometry.rotate(q, np.broadcast_to(PDR_FORWARD_BODY, q.shape[:-1] + (3,)))
    return np.arctan2(fwd[:, 1], fwd[:, 0])


def walking_direction(t_ns: np.ndarray, accel: np.ndarray, up: np.ndarray) -> float:
    """rad: the walking direction in the phone's level frame (its tilt removed, heading 0),
    one angle for the whole sequence (offline, from the IMU alone): the principal axis of
    the horizontal specific force (slow part removed, :data:`PDR_DETREND_S`), its sign from
    the gait phase (:data:`PDR_GAIT_LAG_S`). ``up`` (n, 3): the body's up vector.

    Walking rocks the body forwards and back far more than sideways, so the axis follows
    the walker's direction whatever way the phone is held; on 22 real sequences it is
    within 8-15° (median) of the true walking direction for a phone in the hand or a
    pocket, against 66-130° for the fixed body axis, which many recordings hold reversed.
    In a swinging handbag it is 50-140° off."""
    t = _seconds(t_ns)
    n = t.shape[0]
    if n < 3:
        return 0.0
    a = geometry.rotate(geometry.tilt(up), np.asarray(accel, dtype=np.float64))  # level frame
    hx = a[:, 0] - _lowpass(a[:, 0], t, PDR_DETREND_S)
    hy = a[:, 1] - _lowpass(a[:, 1], t, PDR_DETREND_S)
    av = a[:, 2] - _lowpass(a[:, 2], t, PDR_DETREND_S)
    h = np.stack([hx, hy], axis=1)
    _, vecs = np.linalg.eigh(h.T @ h)
    axis = vecs[:, 1]  # the largest eigenvalue's
    alpha = float(np.arctan2(axis[1], axis[0]))
    period = float(np.median(np.diff(t)))
    lag = max(1, round(PDR_GAIT_LAG_S / period))
    if n > lag and float(np.mean(av[:-lag] * (h[lag:] @ axis))) > 0:
        alpha += np.pi
    return float(geometry.wrap_angle(alpha))


def pdr(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
        attitude: np.ndarray, pos0: np.ndarray,
        quat0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pedestrian dead reckoning: steps from the specific-force magnitude
    (:func:`detect_steps`), each of the length :func:`step_lengths` gives it, along
    the mean walking heading over the step: the phone's heading from the self-aligned
    magnetometer-aided filter (:func:`riotlog.odometry.heading.estimate`) plus the walking
    direction in the phone's level frame (:func:`walking_direction`).
    Position moves linearly from one step's peak to the next (a step after a pause starts
    PDR_MAX_STEP_S before its peak) and holds between steps; height stays at ``pos0``'s.
    The attitude output is the filter's, as the marker's."""
    n = _check(t_ns, gyro, accel, mag, attitude, pos0, quat0)
    q = heading_sources.estimate(t_ns, gyro, accel, mag, attitude, quat0,
                                 source=heading_sources.SOURCE_AUTO).quat
    up, _ = heading_sources.body_up(t_ns, gyro, accel, attitude)
    t = _seconds(t_ns)
    peaks, swing = detect_steps(t_ns, accel)
    h = geometry.heading(q) + walking_direction(t_ns, accel, up)
    c, s = np.cos(h), np.sin(h)
    # a step spans (start, peak]: from the previous peak, or PDR_MAX_STEP_S before after a pause
    starts = np.searchsorted(t, t[peaks] - PDR_MAX_STEP_S, side="left")
    if peaks.size:
        starts = np.maximum(starts, np.r_[0, peaks[:-1]])
    length = step_lengths(swing)  # (steps,) m
    cc, cs = np.r_[0.0, np.cumsum(c)], np.r_[0.0, np.cumsum(s)]
    dirs = np.stack([cc[peaks + 1] - cc[starts + 1], cs[peaks + 1] - cs[starts + 1]], axis=1)
    norm = np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs = np.where(norm > 0, dirs / np.where(norm > 0, norm, 1.0), 0.0)  # circular mean
    disp = length[:, None] * dirs  # (steps, 2) m
    # each step's displacement spread evenly over the samples (start, peak], then summed
    inc = np.zeros((n, 2))
    for a, b, d in zip(starts.tolist(), peaks.tolist(), disp):
        if b > a:
            inc[a + 1:b + 1] += d / (b - a)
        else:
            inc[b] += d
    xy = np.cumsum(inc, axis=0)
    pos = np.empty((n, 3))
    pos[:, :2] = np.asarray(pos0, dtype=np.float64)[:2] + xy
    pos[:, 2] = float(pos0[2])
    return pos, marker_attitude(q)


#: Every baseline by name.
BASELINES: dict[str, Baseline] = {"stationary": stationary, "strapdown": strapdown, "pdr": pdr}


#: What each baseline's ``riotlog.estimate`` record says of its attitude and heading.
BASELINE_INFO: dict[str, dict[str, str]] = {
    "stationary": {"heading": "first-pose"},
    "strapdown": {"heading": heading_sources.SOURCE_COREMOTION,
                  "alignment": heading_sources.ALIGN_FIRST_POSE},
    "pdr": {"heading": heading_sources.SOURCE_AUTO, "alignment": heading_sources.ALIGN_SELF,
            "tilt": "coremotion (accel without CoreMotion attitude)",
            "heading_tau_s": f"{heading_sources.SELF_GAINS.tau_s:g}",
            "heading_bias_tau_s": f"{heading_sources.SELF_GAINS.bias_tau_s:g}",
            "heading_align_s": f"{heading_sources.SELF_GAINS.align_s:g}",
            "forward": "principal axis, sign from gait phase",
            "step_length": f"{PDR_STEP_M:g} m x (swing / median swing)^{WEINBERG_EXPONENT:g}"},
}


class BaselineEstimator:
    """A baseline behind the :class:`~riotlog.odometry.estimator.Estimator` protocol."""

    def __init__(self, name: str) -> None:
        if name not in BASELINES:
            raise RiotlogError(f"unknown baseline {name!r} (known: {', '.join(BASELINES)})")
        self.version = name
        self._fn = BASELINES[name]

    def check(self, seqs: list[SequenceInput]) -> None:
        return None

    def estimate(self, seqs: list[SequenceInput]) -> list[Estimate]:
        out = []
        for s in seqs:
            e = Estimate(*self._fn(s.t_ns, s.gyro, s.accel, s.mag, s.attitude, s.pos0, s.quat0))
            if self.version == "pdr":  # its heading source, chosen for this sequence
                e.info["heading"], e.info["heading_choice"] = heading_sources.auto_choice(s.mag)
            out.append(e)
        return out

    def info(self) -> dict[str, str]:
        return {"method": self.version, names.ESTIMATE_KIND_KEY: names.ESTIMATE_KIND_BASELINE, **BASELINE_INFO[self.version]}

    def windows(self, seqs: list[SequenceInput]) -> int:
        return 0
