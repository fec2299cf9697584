"""Heading sources: the phone's attitude in the world from its IMU stream and the
ground-truth pose at the first sample, shared by the baselines and the models.

Every source writes the phone's attitude (body -> world, w, x, y, z) as
``q = Rz(psi) * T(up)``: ``T(up)`` is the tilt, the shortest-arc rotation taking the body's
up vector onto world z (:func:`riotlog.geometry.tilt`), and ``psi`` the heading
(:func:`riotlog.geometry.heading`). No Euler angles, so no gimbal lock with the phone
upright. The tilt always comes from gravity: CoreMotion's (its attitude reproduces its
gravity column to 2e-6 G), or for a device without CoreMotion attitude (Android) from the
accelerometer (:func:`riotlog.geometry.up_from_accel`). The sources differ in how ``psi`` evolves:

- :data:`SOURCE_COREMOTION`: CoreMotion's attitude turned about z to match the first pose.
  Its yaw drifts (75-260° over a handheld OxIOD sequence; OXIOD.md), so it is the worst.
- :data:`SOURCE_GYRO`: the gyro integrated from the first pose's heading. Right scale,
  a bias of 0.3-1 °/s handheld: excellent on a trolley, poor when carried.
- :data:`SOURCE_FILTER`: a complementary filter: the gyro, pulled slowly (``tau_s``) to
  the magnetometer's heading, with a slow gyro-bias term. Best everywhere measured
  (docs/odometry.md). The magnetometer's heading needs a reference, the field's direction
  in the world: either *self-aligned* (:data:`ALIGN_SELF`, the first ``align_s`` seconds of
  the sequence's gyro heading against its magnetometer: valid anywhere, learns nothing) or
  a *field* learned from training sequences with ground truth (:data:`ALIGN_FIELD`,
  :func:`learn_field`; valid in the room it was learned in only).

Honesty: a source sees the IMU stream and the first pose only. The filter, the
self-alignment and the accelerometer's tilt are offline (they use the whole stream), never
the ground truth after t0. Only :func:`learn_field` reads ground truth, of other sequences.

Frames (OXIOD.md): the Vicon marker's attitude is ``q_phone * Rz(172°)``
(:data:`PHONE_TO_MARKER_YAW_DEG`); only the first pose's *heading* is used, so the ~3° of
tilt between phone and marker never enters.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.schemas import names

# --- frames -----------------------------------------------------------------------------------
#: Rotation about z, degrees, from the phone's body frame to the Vicon marker frame
#: (:data:`riotlog.schemas.names.PHONE_TO_MARKER_YAW_DEG`, where ingest finds it too).
PHONE_TO_MARKER_YAW_DEG = names.PHONE_TO_MARKER_YAW_DEG

#: the sources, the alignments and the tilt origins an estimate's info names
SOURCE_COREMOTION = "coremotion"
SOURCE_GYRO = "gyro"
SOURCE_FILTER = "filter"
#: the filter where the magnetometer is steady (:func:`magnetometer_steady`), the gyro elsewhere
SOURCE_AUTO = "auto"
SOURCES = (SOURCE_COREMOTION, SOURCE_GYRO, SOURCE_FILTER, SOURCE_AUTO)
#: auto: the largest standard deviation of the field's magnitude (µT) over a sequence at
#: which the magnetometer is trusted. Measured on the real corpus: 1.7-3.0 µT in OxIOD's Vicon
#: room for the iPhones (4.9 for the uncalibrated nexus 5), 5.0-6.1 on large scale's floor 1,
#: 6.1-14.3 on floor 4, where steel disturbs the field and the self-aligned filter's heading
#: errs by 84-126° (median) against the gyro's 5-13°. Chosen on those sequences.
MAG_STEADY_MAX_UT = 5.5
ALIGN_FIRST_POSE = "first-pose"  #: coremotion, gyro: the first pose's heading, nothing more
ALIGN_SELF = "self"  #: filter: the magnetometer aligned over the sequence's first seconds
ALIGN_FIELD = "field"  #: filter: the magnetometer aligned to a field learned from training data
#: a learned field is used for a sequence only where its direction lies within this many
#: degrees of the one the sequence's own first seconds give (:func:`field_offset`). Measured
#: on the holdout split's learned field: 0.2-8.7 deg on all 22 Vicon-room sequences, 2-106 deg
#: on the 10 large-scale ones (another building, Tango's per-sequence world frame).
FIELD_AGREE_MAX_DEG = 15.0
TILT_COREMOTION = "coremotion"
TILT_ACCEL = "accel"

#: gyro samples slower than this (rad/s) at the start count as rest for the bias estimate
REST_GYRO_MAX = 0.05
#: the longest initial rest used for the gyro-bias estimate, s
REST_MAX_S = 3.0
#: fewest rest samples for a rest bias
REST_MIN_SAMPLES = 20
#: a hard-iron offset (µT) smaller than this is left uncorrected (noise of the circle fit)
HARD_IRON_MIN_UT = 1.5


@dataclass(frozen=True)
class FilterGains:
    """The complementary filter's settings. Defaults: the gains tuned for ATE on 6 real
    OxIOD sequences and checked on 16 others (docs/odometry.md): a slow pull, because the
    magnetometer's own heading error repeats with each loop of the room and a fast pull
    turns it into position error."""

    tau_s: float = 40.0  #: s, time constant of the pull towards the magnetometer's heading
    bias_tau_s: float = 25.0  #: s, the bias loop: b' = -e / (tau_s * bias_tau_s) * up
    max_bias_rad_s: float = 0.05  #: rad/s, the bias estimate's bound
    align_s: float = 20.0  #: s, self-alignment window at the start of the sequence
    rest_bias: bool = False  #: start from the mean gyro of an initial rest (:func:`rest_bias`)
    hard_iron: bool = False  #: remove a hard-iron offset fitted as a circle (:func:`hard_iron_circle`)


#: self-aligned (baselines; anywhere): tuned tau 40 s, bias 25 s, no rest bias, no circle
SELF_GAINS = FilterGains()
#: with a learned field: the same gains plus the rest bias and the hard-iron circle
FIELD_GAINS = FilterGains(rest_bias=True, hard_iron=True)


@dataclass(frozen=True)
class MagneticField:
    """The horizontal geomagnetic field in the world frame, µT, learned from sequences with
    ground truth (:func:`learn_field`). In OxIOD's Vicon room 14-17.5 µT, pointing the same
    way in every sequence within a few degrees."""

    x_ut: float
    y_ut: float
    sequences: int = 0  #: how many sequences it was learned from

    @property
    def direction(self) -> float:
        """rad: the field's heading in the world x-y plane."""
        return math.atan2(self.y_ut, self.x_ut)

    @property
    def strength_ut(self) -> float:
        return math.hypot(self.x_ut, self.y_ut)

    def text(self) -> str:
        """``"x,y"`` in µT, as an estimate's info and a run's files store it."""
        return f"{self.x_ut:.4f},{self.y_ut:.4f}"

    @classmethod
    def parse(cls, text: str, sequences: int = 0) -> MagneticField:
        try:
            x, y = (float(v) for v in text.split(","))
        except ValueError as e:
            raise RiotlogError(f"magnetic field: expected 'x,y' in µT, got {text!r}") from e
        return cls(x, y, sequences)


@dataclass
class Heading:
    """The phone's attitude from one source, and what made it."""

    quat: np.ndarray  #: (n, 4) phone body -> world (w, x, y, z)
    info: dict[str, str]  #: heading=<source>, alignment=..., tilt=... (an estimate's info)


# --- frames ---------------------------------------------------------------------------------
def phone_to_marker() -> np.ndarray:
    """(4,) the rotation q with ``q_marker = q_phone * q`` (:data:`PHONE_TO_MARKER_YAW_DEG`)."""
    return geometry.axis_angle_quat("z", np.radians(PHONE_TO_MARKER_YAW_DEG))


def phone_from_marker(quat_marker: np.ndarray) -> np.ndarray:
    """The phone's attitude for the marker's, (..., 4): ``q_marker * conj(phone_to_marker())``."""
    return geometry.quat_mul(geometry.unit(quat_marker), geometry.quat_conj(phone_to_marker()))


def marker_attitude(q_world_phone: np.ndarray) -> np.ndarray:
    """(n, 4) the marker's attitude for the phone's, canonical (w >= 0)."""
    return geometry.canonical(geometry.quat_mul(q_world_phone, phone_to_marker()))[0]


def _seconds(t_ns: np.ndarray) -> np.ndarray:
    t = np.asarray(t_ns, dtype=np.int64)
    return (t - t[0]).astype(np.float64) / names.NS_PER_S


def _circmean(a: np.ndarray, w: np.ndarray | None = None) -> float:
    w = np.ones_like(a) if w is None else w
    return float(np.arctan2(np.sum(w * np.sin(a)), np.sum(w * np.cos(a))))


# --- tilt --------------------------------------------------------------------------------------
def has_attitude(attitude: np.ndarray | None) -> bool:
    """Whether ``attitude`` (n, 4) is a CoreMotion attitude stream: finite unit quaternions
    (a device without one, Android, gives zeros or nothing)."""
    if attitude is None:
        return False
    a = np.asarray(attitude, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 4 or a.shape[0] == 0 or not np.isfinite(a).all():
        return False
    return bool(np.all(np.abs(np.linalg.norm(a, axis=1) - 1.0) < 1e-3))


def up_from_attitude(attitude: np.ndarray) -> np.ndarray:
    """(n, 3) the body's up vector from CoreMotion's attitude: ``R^T z``, minus its gravity."""
    att = geometry.unit(attitude)
    return geometry.rotate(geometry.quat_conj(att), np.broadcast_to([0.0, 0.0, 1.0],
                                                                    att.shape[:-1] + (3,)))


def body_up(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
            attitude: np.ndarray | None) -> tuple[np.ndarray, str]:
    """(n, 3) the body's up vector and where it came from (:data:`TILT_COREMOTION` or
    :data:`TILT_ACCEL`)."""
    if has_attitude(attitude):
        return up_from_attitude(attitude), TILT_COREMOTION
    return geometry.up_from_accel(accel), TILT_ACCEL


# --- pieces of the filter ------------------------------------------------------------------
def rest_bias(t_ns: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """(3,) rad/s: the mean gyro over an initial rest: the leading samples, up to
    REST_MAX_S, whose |gyro| stays under REST_GYRO_MAX (all-zero rows, Android's first
    samples, skipped). Zeros if there is none: most real OxIOD ``syn/`` sequences are
    already turning at their first row."""
    g = np.asarray(gyro, dtype=np.float64)
    t = _seconds(t_ns)
    nz = np.flatnonzero(np.any(g != 0, axis=1))
    if nz.size == 0:
        return np.zeros(3)
    i0 = int(nz[0])
    moving = np.flatnonzero((np.linalg.norm(g[i0:], axis=1) > REST_GYRO_MAX)
                            | (t[i0:] - t[i0] > REST_MAX_S))
    i1 = i0 + (int(moving[0]) if moving.size else g.shape[0] - i0)
    if i1 - i0 < REST_MIN_SAMPLES:
        return np.zeros(3)
    return g[i0:i1].mean(axis=0)


def _yaw_increments(t_ns: np.ndarray, gyro: np.ndarray, tilt: np.ndarray,
                    bias: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """((n-1,) heading increments psi[k+1] - psi[k] from the gyro given the tilts (n, 4),
    (n-1,) dt in s): ``Rz(dpsi) = T[k] exp(w dt) T[k+1]*`` with the trapezoidal rate."""
    dt = np.diff(_seconds(t_ns))
    w = np.asarray(gyro, dtype=np.float64)
    if bias is not None:
        w = w - bias
    wm = 0.5 * (w[1:] + w[:-1])
    rate = np.linalg.norm(wm, axis=1)
    ang = rate * dt
    axis = wm / np.where(rate[:, None] > 0, rate[:, None], 1.0)
    dq = np.concatenate([np.cos(ang / 2)[:, None], axis * np.sin(ang / 2)[:, None]], axis=1)
    step = geometry.quat_mul(geometry.quat_mul(tilt[:-1], dq), geometry.quat_conj(tilt[1:]))
    return geometry.heading(step), dt


def _field_in_level_frame(tilt: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """(n, 3) µT: the field in the phone's tilt-removed frame (heading 0)."""
    return geometry.rotate(tilt, np.asarray(mag, dtype=np.float64))


def hard_iron_circle(tilt: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """(2,) µT: the centre of the circle (linear least squares) the horizontal field traces
    in the tilt-removed frame as the phone turns: a constant offset there (hard iron, with
    the tilt steady) shifts it. Assumes the sequence turns through a full circle."""
    m = _field_in_level_frame(tilt, mag)
    ok = np.all(np.isfinite(m), axis=1) & np.any(np.asarray(mag) != 0, axis=1)
    m = m[ok]
    if m.shape[0] < 3:
        return np.zeros(2)
    a = np.c_[2 * m[:, 0], 2 * m[:, 1], np.ones(m.shape[0])]
    x = np.linalg.lstsq(a, m[:, 0] ** 2 + m[:, 1] ** 2, rcond=None)[0]
    return x[:2]


def learn_field(sequences: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> MagneticField:
    """The world's horizontal field from training sequences with ground truth: an iterable
    of ``(attitude (n, 4) CoreMotion, mag (n, 3) µT, quat (n, 4) ground-truth marker
    attitude)``. Per sequence the tilt-removed field turned by the true heading, averaged
    (weighted by its strength); the result's direction is the circular mean of the
    sequences' (each one vote), its strength their median. Reads ground truth after t0:
    only ever call it on training sequences."""
    angs, strengths = [], []
    for attitude, mag, quat in sequences:
        tilt = geometry.tilt(up_from_attitude(attitude))
        psi = geometry.heading(geometry.quat_mul(phone_from_marker(quat), geometry.quat_conj(tilt)))
        m = _field_in_level_frame(tilt, mag)
        phi, h = np.arctan2(m[:, 1], m[:, 0]), np.hypot(m[:, 0], m[:, 1])
        ok = np.isfinite(phi) & (h > 0)
        if not ok.any():
            continue
        angs.append(_circmean(geometry.wrap_angle(psi[ok] + phi[ok]), h[ok]))
        strengths.append(float(np.median(h[ok])))
    if not angs:
        raise RiotlogError("learn_field: no sequence with a usable magnetometer")
    a = _circmean(np.asarray(angs))
    s = float(np.median(strengths))
    return MagneticField(s * math.cos(a), s * math.sin(a), len(angs))


# --- the sources -----------------------------------------------------------------------------
def coremotion(attitude: np.ndarray, quat0: np.ndarray) -> np.ndarray:
    """(n, 4) CoreMotion's attitude turned about z to the first pose's heading (``quat0``,
    the marker's): its tilt kept, its yaw drift not corrected."""
    att = geometry.unit(attitude)
    q = geometry.quat_mul(phone_from_marker(quat0), geometry.quat_conj(att[0]))
    w, z = float(q[0]), float(q[3])
    yaw = 0.0 if abs(w) < 1e-12 and abs(z) < 1e-12 else 2.0 * math.atan2(z, w)
    return geometry.quat_mul(geometry.axis_angle_quat("z", yaw), att)


def gyro_heading(t_ns: np.ndarray, gyro: np.ndarray, up: np.ndarray, quat0: np.ndarray, *,
                 bias: np.ndarray | None = None) -> np.ndarray:
    """(n, 4) the gyro integrated from the first pose's heading, tilt from ``up`` (n, 3)."""
    tilt = geometry.tilt(up)
    dpsi, _ = _yaw_increments(t_ns, gyro, tilt, bias)
    psi0 = float(geometry.heading(geometry.quat_mul(phone_from_marker(quat0),
                                                    geometry.quat_conj(tilt[0]))))
    psi = psi0 + np.concatenate([[0.0], np.cumsum(dpsi)])
    return geometry.quat_mul(geometry.axis_angle_quat("z", psi), tilt)


@dataclass
class _FilterInputs:
    """What the filter derives from a sequence's IMU before its recursion."""

    b0: np.ndarray  #: (3,) rad/s initial gyro bias
    tilt: np.ndarray  #: (n, 4)
    dpsi: np.ndarray  #: (n-1,) gyro heading increments
    dt: np.ndarray  #: (n-1,) s
    psi0: float  #: the first pose's phone heading, rad
    phi: np.ndarray  #: (n,) the field's heading in the tilt-removed frame, rad
    valid: np.ndarray  #: (n,) samples whose magnetometer reads a field
    upm: np.ndarray  #: (n-1, 3) mid-step up vectors


def _filter_inputs(t_ns: np.ndarray, gyro: np.ndarray, up: np.ndarray, mag: np.ndarray,
                   quat0: np.ndarray, gains: FilterGains) -> _FilterInputs:
    n = np.asarray(t_ns).shape[0]
    b0 = rest_bias(t_ns, gyro) if gains.rest_bias else np.zeros(3)
    tilt = geometry.tilt(up)
    dpsi, dt = _yaw_increments(t_ns, gyro, tilt)
    psi0 = float(geometry.heading(geometry.quat_mul(phone_from_marker(quat0),
                                                    geometry.quat_conj(tilt[0]))))
    m = _field_in_level_frame(tilt, mag)
    if gains.hard_iron:
        c = hard_iron_circle(tilt, mag)
        if math.hypot(c[0], c[1]) > HARD_IRON_MIN_UT:
            m = m - np.array([c[0], c[1], 0.0])
    phi, h = np.arctan2(m[:, 1], m[:, 0]), np.hypot(m[:, 0], m[:, 1])
    valid = np.isfinite(phi) & (h > 1e-6) & np.any(np.asarray(mag) != 0, axis=1)
    upm = 0.5 * (up[1:] + up[:-1]) if n > 1 else np.zeros((0, 3))  # the bias acts on up . b
    return _FilterInputs(b0, tilt, dpsi, dt, psi0, phi, valid, upm)


def _self_reference(t_ns: np.ndarray, f: _FilterInputs, gains: FilterGains) -> float | None:
    """rad: the field's world heading as the sequence itself gives it, the circular mean over
    the first ``align_s`` s of the gyro heading from the first pose plus the magnetometer's
    heading in the phone's frame; None without a magnetometer."""
    win = (_seconds(t_ns) <= gains.align_s) & f.valid
    if not win.any():
        win = f.valid
    if not win.any():
        return None
    psi_g = f.psi0 + np.concatenate([[0.0], np.cumsum(f.dpsi - f.dt * (f.upm @ f.b0))])
    return _circmean(geometry.wrap_angle(psi_g[win] + f.phi[win]))


def field_offset(t_ns: np.ndarray, gyro: np.ndarray, up: np.ndarray, mag: np.ndarray,
                 quat0: np.ndarray, field: MagneticField,
                 gains: FilterGains = None) -> float | None:  # type: ignore[assignment]
    """rad: how far a learned ``field``'s direction lies from the one the sequence's own first
    seconds give (:func:`_self_reference`, from the first pose): a few degrees in the room
    the field was learned in, anything elsewhere (another building, a ground truth whose
    world frame is not that room's). None without a magnetometer. IMU and first pose only."""
    g = gains or FIELD_GAINS
    ref = _self_reference(t_ns, _filter_inputs(t_ns, gyro, up, mag, quat0, g), g)
    return None if ref is None else float(geometry.wrap_angle(np.array(field.direction - ref)))


def magnetometer_heading(t_ns: np.ndarray, gyro: np.ndarray, up: np.ndarray, mag: np.ndarray,
                         quat0: np.ndarray, *, field: MagneticField | None = None,
                         gains: FilterGains = SELF_GAINS) -> tuple[_FilterInputs, np.ndarray | None]:
    """What the filter derives from a sequence's IMU (gyro increments, tilt, the first pose's
    heading) and the phone's heading as the magnetometer gives it, ``wrap(psi_ref - phi)``
    (n,) rad, 0 where it reads no field (``valid`` False): the target :func:`complementary`
    pulls towards, and :mod:`riotlog.odometry.ekf`'s measurement. ``psi_ref`` is ``field``'s
    direction, or self-aligned (:func:`_self_reference`); None without any magnetometer."""
    f = _filter_inputs(np.asarray(t_ns, dtype=np.int64), gyro, up, mag, quat0, gains)
    psi_ref = field.direction if field is not None else _self_reference(t_ns, f, gains)
    if psi_ref is None:
        return f, None
    return f, np.where(f.valid, geometry.wrap_angle(psi_ref - f.phi), 0.0)


def complementary(t_ns: np.ndarray, gyro: np.ndarray, up: np.ndarray, mag: np.ndarray,
                  quat0: np.ndarray, *, field: MagneticField | None = None,
                  gains: FilterGains = SELF_GAINS) -> np.ndarray:
    """(n, 4) the complementary heading filter, tilt from ``up`` (n, 3):

        psi' = (w - b) . up + e / tau_s          e = wrap(psi_ref - (psi + phi))
        b'   = -e / (tau_s * bias_tau_s) * up    (|b| <= max_bias_rad_s)

    ``phi`` is the field's heading in the phone's tilt-removed frame, ``psi_ref`` the
    field's world heading: ``field``'s direction, or without one (self-alignment) the
    circular mean over the first ``align_s`` s of ``psi_gyro + phi``, ``psi_gyro`` the gyro
    heading from the first pose. Magnetometer rows of zeros are not used."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    n = t_ns.shape[0]
    f, target = magnetometer_heading(t_ns, gyro, up, mag, quat0, field=field, gains=gains)
    if target is None:  # no magnetometer at all: the gyro alone
        return gyro_heading(t_ns, gyro, up, quat0, bias=f.b0)
    # e = wrap(target - psi)
    kp = 1.0 / gains.tau_s
    ki = 1.0 / (gains.tau_s * gains.bias_tau_s) if gains.bias_tau_s > 0 else 0.0
    psi = np.empty(n)
    p = f.psi0
    bx, by, bz = (float(v) for v in f.b0)
    dp, dtl, tg, use = f.dpsi.tolist(), f.dt.tolist(), target.tolist(), f.valid.tolist()
    ux, uy, uz = f.upm[:, 0].tolist(), f.upm[:, 1].tolist(), f.upm[:, 2].tolist()
    two_pi, mb2 = 2.0 * math.pi, gains.max_bias_rad_s ** 2
    if n:
        psi[0] = p
    for k in range(n - 1):  # a scalar recursion: plain floats are ~20x faster than numpy here
        d = dtl[k]
        p += dp[k] - d * (ux[k] * bx + uy[k] * by + uz[k] * bz)
        if use[k + 1]:
            e = (tg[k + 1] - p + math.pi) % two_pi - math.pi
            p += kp * d * e
            if ki:
                s = ki * d * e
                bx, by, bz = bx - s * ux[k], by - s * uy[k], bz - s * uz[k]
                nb = bx * bx + by * by + bz * bz
                if nb > mb2:
                    r = gains.max_bias_rad_s / math.sqrt(nb)
                    bx, by, bz = bx * r, by * r, bz * r
        psi[k + 1] = p
    return geometry.quat_mul(geometry.axis_angle_quat("z", psi), f.tilt)


def magnetometer_steady(mag: np.ndarray) -> tuple[bool, float]:
    """(whether to trust the magnetometer, the standard deviation of the field's magnitude in
    µT over the samples that read a field): an IMU-only test, no ground truth."""
    m = np.linalg.norm(np.asarray(mag, dtype=np.float64), axis=1)
    ok = np.isfinite(m) & (m > 0)
    std = float(np.std(m[ok])) if ok.sum() > 1 else math.inf
    return std <= MAG_STEADY_MAX_UT, std


def auto_choice(mag: np.ndarray) -> tuple[str, str]:
    """What :data:`SOURCE_AUTO` takes for a sequence's magnetometer: (source, why)."""
    steady, std = magnetometer_steady(mag)
    return (SOURCE_FILTER if steady else SOURCE_GYRO,
            f"auto: field magnitude std {std:.1f} uT {'<=' if steady else '>'} "
            f"{MAG_STEADY_MAX_UT:g}")


def estimate(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
             attitude: np.ndarray | None, quat0: np.ndarray, *, source: str = SOURCE_FILTER,
             field: MagneticField | None = None, gains: FilterGains | None = None) -> Heading:
    """The phone's attitude from ``source`` (one of :data:`SOURCES`), for a sequence's IMU
    stream (as the baselines take it) and the marker's first attitude ``quat0``. The filter
    self-aligns unless given a learned ``field``; ``gains`` default to :data:`SELF_GAINS`
    or :data:`FIELD_GAINS`. The returned info says what was used."""
    if source not in SOURCES:
        raise RiotlogError(f"unknown heading source {source!r} (known: {', '.join(SOURCES)})")
    if source == SOURCE_AUTO:
        chosen, why = auto_choice(mag)
        h = estimate(t_ns, gyro, accel, mag, attitude, quat0, source=chosen, field=field,
                     gains=gains)
        h.info["heading_choice"] = why
        return h
    if source == SOURCE_COREMOTION:
        if not has_attitude(attitude):
            raise RiotlogError("heading source 'coremotion': the sequence has no CoreMotion "
                               "attitude (use 'gyro' or 'filter')")
        return Heading(coremotion(attitude, quat0), {"heading": source,
                                                     "alignment": ALIGN_FIRST_POSE,
                                                     "tilt": TILT_COREMOTION})
    up, tilt_from = body_up(t_ns, gyro, accel, attitude)
    if source == SOURCE_GYRO:
        return Heading(gyro_heading(t_ns, gyro, up, quat0),
                       {"heading": source, "alignment": ALIGN_FIRST_POSE, "tilt": tilt_from})
    check = None
    if field is not None:
        off = field_offset(t_ns, gyro, up, mag, quat0, field, gains)
        if off is None or abs(math.degrees(off)) > FIELD_AGREE_MAX_DEG:
            check = (f"learned field {field.text()} uT "
                     + ("unusable: no magnetometer" if off is None else
                        f"{abs(math.degrees(off)):.1f} deg from the sequence's own")
                     + f" (> {FIELD_AGREE_MAX_DEG:g}): self-aligned")
            field = None
        else:
            check = (f"learned field {abs(math.degrees(off)):.1f} deg from the sequence's own "
                     f"(<= {FIELD_AGREE_MAX_DEG:g})")
    g = gains or (SELF_GAINS if field is None else FIELD_GAINS)
    q = complementary(t_ns, gyro, up, mag, quat0, field=field, gains=g)
    info = {"heading": source, "alignment": ALIGN_SELF if field is None else ALIGN_FIELD,
            "tilt": tilt_from, "heading_tau_s": f"{g.tau_s:g}",
            "heading_bias_tau_s": f"{g.bias_tau_s:g}"}
    if field is None:
        info["heading_align_s"] = f"{g.align_s:g}"
    else:
        info["field_ut"] = field.text()
    if check is not None:
        info["field_check"] = check
    return Heading(q, info)
