"""The physics behind :mod:`riotlog.ingest.synth`: a pedestrian's path in the Vicon room, the
phone's pose on that path, and the inertial readings the pose implies.

Frames. *world*: the Vicon room, x and y horizontal, z up, metres, origin at the room's
centre. *person*: x forward along the walker's heading, y to the left, z up, origin on the
floor under the walker. *body*: the iOS device frame, x to the right of the screen, y to its
top, z out of the screen. A quaternion is (w, x, y, z) and rotates body vectors into its
parent frame.

Arrays are component-major: a ``(3, n)`` array holds the x, y and z rows, a ``(4, n)``
quaternion array the w, x, y, z rows, so that every component is contiguous and the
element-wise maths stays fast at millions of samples (``riotlog.geometry`` works on
``(..., 4)`` rows instead, which is what readers want).

The walk: a loop round the room (a squared ellipse whose size drifts from lap to lap),
walked at speeds that change, slow down in turns and stop, sometimes with an about-turn on
the spot; it starts with 1-2 s at rest. On it the phone is carried by hand, in a pocket,
in a bag or on a trolley, each with its own sway at the step and stride frequencies.

The motion is a set of smooth closed-form functions of time sampled at ``SYN_RATE_HZ``
with ``PAD`` extra samples either side. The IMU is derived from the sampled pose with
fourth-order central differences: their error, O(dt^4), is orders of magnitude below the
sensor noise, so integrating the gyro reproduces the attitude and double-integrating the
specific force reproduces the path (tests/ingest/test_synth.py checks both). A sequence is
drawn once (:class:`MotionModel`, :class:`ImuModel`) and evaluated in chunks of
``SIM_CHUNK`` rows, so its cost per row does not grow with its length.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from riotlog.schemas.names import ACTIVITIES, ATTACHMENTS, G, SYN_RATE_HZ

HANDHELD, POCKET, HANDBAG, TROLLEY = ATTACHMENTS
WALKING, SLOW_WALKING, RUNNING = ACTIVITIES

DT = 1.0 / SYN_RATE_HZ  #: s between samples
PAD = 2  #: samples computed beyond each end so the 5-point stencils need no special ends
#: Half extents (m) of the walkable part of the room in x and y; the real arena is about
#: 3 x 5.5 m and its Vicon positions span about x -1.7..1.9, y -2.9..3.0.
ARENA_HALF_M = (1.6, 2.85)
_THETA_STEP = 0.05  #: rad, node spacing of the arc-length table of the loop curve

#: Earth's field in the room, world frame (µT): 42 µT, 60° inclination, its horizontal part
#: pointing 25° left of the room's x axis (any fixed direction would do).
_INCLINATION = np.radians(60.0)
_DECLINATION = np.radians(25.0)
EARTH_FIELD_UT = 42.0 * np.array([np.cos(_INCLINATION) * np.cos(_DECLINATION),
                                  np.cos(_INCLINATION) * np.sin(_DECLINATION),
                                  -np.sin(_INCLINATION)])
#: The building's steel bends the field: three fixed plane waves (µT amplitude, wave vector
#: in rad/m, phase) give the room a smooth, repeatable magnetic map of a few µT.
_ANOMALY = (
    (np.array([2.5, -1.5, 1.0]), np.array([1.9, 0.7, 0.0]), 0.3),
    (np.array([-1.0, 2.0, 2.0]), np.array([-0.6, 1.4, 0.5]), 1.7),
    (np.array([1.5, 1.0, -2.0]), np.array([0.9, -1.1, 0.0]), 4.0),
)
#: A trolley's metal frame shields the phone (per body axis, on the room's field: the flat
#: phone's z is vertical) and is magnetised (a constant field in the body frame): about
#: 15 µT in all with a small positive mean z, as OxIOD's trolley files show.
_TROLLEY_SHIELDING = np.array([0.62, 0.62, 0.3])
_TROLLEY_FIELD_UT = np.array([1.2, 1.2, 16.0])


# --- fast elementary functions --------------------------------------------------------------
# This numpy's float64 sin and cos are scalar (~20 ns a value) while its float32 ones and
# exp, log, sqrt are vectorised; the simulation needs a few dozen sines a sample.
_SINCOS_N = 16384  #: table angles; 2 x 128 KB stay in the CPU cache
_SINCOS_STEP = 2.0 * np.pi / _SINCOS_N
_SIN_TABLE = np.sin(np.arange(_SINCOS_N) * _SINCOS_STEP)
_COS_TABLE = np.cos(np.arange(_SINCOS_N) * _SINCOS_STEP)


def sincos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sin x and cos x in float64 from the nearest table angle a and the remainder r
    (|r| < 2e-4 rad): cos r = 1 - r²/2 and sin r = r - r³/6 are off by < 6e-17, so the
    result is within a few 1e-16 x max(1, |x|) of np.sin and np.cos."""
    k = np.rint(x * (1.0 / _SINCOS_STEP))
    r = k * -_SINCOS_STEP
    r += x
    i = k.astype(np.int64)
    i &= _SINCOS_N - 1
    sa, ca = _SIN_TABLE.take(i), _COS_TABLE.take(i)
    r2 = r * r
    cr = 1.0 - 0.5 * r2
    r2 *= -1.0 / 6.0
    r2 += 1.0
    r2 *= r  # sin r
    sin = sa * cr
    sin += ca * r2
    ca *= cr
    sa *= r2
    ca -= sa
    return sin, ca


def normal(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal noise, float64 ``shape``, by Box-Muller in float32 (the noise
    needs no more precision; it is some 1.5x faster than ``rng.standard_normal``)."""
    size = int(np.prod(shape))
    u = rng.random((2, (size + 1) // 2), dtype=np.float32)
    radius = np.sqrt(np.float32(-2.0) * np.log1p(-u[0]))  # 1 - u in (0, 1]
    angle = np.float32(2.0 * np.pi) * u[1]
    out = np.empty(2 * u.shape[1])
    out[:u.shape[1]] = radius * np.cos(angle)
    out[u.shape[1]:] = radius * np.sin(angle)
    return out[:size].reshape(shape)


# --- quaternions, component-major -------------------------------------------------------
def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b; either may be a constant (4,) or (4, n).

    :func:`riotlog.geometry.quat_mul`'s product, specialised for the generator's
    component-major (4, n) quaternions: written into one output in place, without the
    transposes and temporaries a (n, 4) call would make. tests/test_geometry.py checks that
    the two agree, bit for bit, on random inputs."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    if a.ndim == 1 and b.ndim == 1:
        return np.array([aw * bw - ax * bx - ay * by - az * bz,
                         aw * bx + ax * bw + ay * bz - az * by,
                         aw * by - ax * bz + ay * bw + az * bx,
                         aw * bz + ax * by - ay * bx + az * bw])
    out = np.empty((4, max(a.shape[-1] if a.ndim > 1 else 1, b.shape[-1] if b.ndim > 1 else 1)))
    np.multiply(aw, bw, out=out[0])
    out[0] -= ax * bx
    out[0] -= ay * by
    out[0] -= az * bz
    np.multiply(aw, bx, out=out[1])
    out[1] += ax * bw
    out[1] += ay * bz
    out[1] -= az * by
    np.multiply(aw, by, out=out[2])
    out[2] -= ax * bz
    out[2] += ay * bw
    out[2] += az * bx
    np.multiply(aw, bz, out=out[3])
    out[3] += ax * by
    out[3] -= ay * bx
    out[3] += az * bw
    return out


def qmul_z(sin_half: np.ndarray, cos_half: np.ndarray, q: np.ndarray) -> np.ndarray:
    """qaxis(2, a) * q from sin(a/2) and cos(a/2): a turn about the parent's z axis (qmul
    with the zero terms left out; tested against riotlog.geometry.quat_mul)."""
    w, x, y, z = q
    return np.stack([cos_half * w - sin_half * z, cos_half * x - sin_half * y,
                     cos_half * y + sin_half * x, cos_half * z + sin_half * w])


def qconj(q: np.ndarray) -> np.ndarray:
    out = -q
    out[0] = q[0]
    return out


def qaxis(axis: int, angle: np.ndarray | float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about body axis 0, 1 or 2 (x, y, z): (4,) or (4, n)."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    out = np.zeros((4,) + half.shape)
    if half.ndim == 0:
        out[0], out[axis + 1] = np.cos(half), np.sin(half)
    else:
        out[axis + 1], out[0] = sincos(half)
    return out


def qeuler(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """qaxis(2, yaw) * qaxis(0, pitch) * qaxis(1, roll), i.e. R = Rz Rx Ry, (4, n)."""
    sy, cy = sincos(0.5 * yaw)
    sp, cp = sincos(0.5 * pitch)
    sr, cr = sincos(0.5 * roll)
    w, x, y, z = cy * cp, cy * sp, sy * sp, sy * cp  # qz * qx
    return np.stack([w * cr - y * sr, x * cr - z * sr, w * sr + y * cr, x * sr + z * cr])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q v q*: body vectors (3, n) or (3,) into the parent frame."""
    w, u = q[0], q[1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def rotate_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q* v q: parent-frame vectors into the body frame."""
    w, u = q[0], q[1:]
    t = 2.0 * _cross(u, v)
    return v - w * t + _cross(u, t)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def qlog(q: np.ndarray) -> np.ndarray:
    """Rotation vector (3, n), rad, of unit quaternions near the identity (w > 0).

    2 atan(|u|/w) u/|u| by its series in x² = |u|²/w², exact to 1e-12 for rotations below
    0.2 rad (the steps between neighbouring samples); larger ones take the exact formula."""
    u = q[1:]
    x2 = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) / (q[0] * q[0])
    if x2.max(initial=0.0) > 0.0025:
        norm = np.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        small = norm < 1e-12
        exact = 2.0 * np.arctan2(norm, q[0]) / np.where(small, 1.0, norm)
        return u * np.where(small, 2.0 / q[0], exact)
    series = 1.0 + x2 * (-1.0 / 3.0 + x2 * (1.0 / 5.0 + x2 * (-1.0 / 7.0 + x2 / 9.0)))
    return u * (2.0 / q[0] * series)


def euler_zxy(q: np.ndarray) -> np.ndarray:
    """CoreMotion's (roll, pitch, yaw) (3, n), rad, with R = Rz(yaw) Rx(pitch) Ry(roll)."""
    w, x, y, z = q
    r21 = 2.0 * (y * z + w * x)
    r20 = 2.0 * (x * z - w * y)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r01 = 2.0 * (x * y - w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    return np.stack([np.arctan2(-r20, r22), np.arcsin(np.clip(r21, -1.0, 1.0)),
                     np.arctan2(-r01, r11)])


def gravity_from_euler(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """CoreMotion's gravity column (3, n), G: R^T (0, 0, -1) for R = Rz Rx(pitch) Ry(roll)."""
    sp, cp = sincos(pitch)
    sr, cr = sincos(roll)
    return np.stack([cp * sr, -sp, -cp * cr])


# --- smooth building blocks ----------------------------------------------------------------
def _smoothstep(u: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 on [0, 1] with zero first and second derivatives at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class _Ramps:
    """A signal that holds constant levels joined by non-overlapping quintic ramps: ramp i
    runs from ``before[i]`` at ``start[i]`` to ``after[i]`` at ``start[i] + length[i]``."""

    start: np.ndarray
    length: np.ndarray
    before: np.ndarray
    after: np.ndarray
    initial: float

    @classmethod
    def build(cls, ramps: list[tuple[float, float, float, float]], initial: float) -> _Ramps:
        arr = np.array(ramps, dtype=np.float64).reshape(-1, 4)
        return cls(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], initial)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        if self.start.size == 0:
            return np.full_like(t, self.initial)
        i = np.searchsorted(self.start, t, side="right") - 1
        j = np.maximum(i, 0)
        u = (t - self.start[j]) / self.length[j]
        value = self.before[j] + (self.after[j] - self.before[j]) * _smoothstep(u)
        return np.where(i < 0, self.initial, value)


_BLOCK = 128  #: samples per block of _Wave's angle addition


@dataclass(frozen=True)
class _Wave:
    """A smooth random wobble Σ a sin(2π f t + φ), drawn once, evaluated on any span."""

    amplitude: np.ndarray
    freq: np.ndarray  #: Hz
    phase: np.ndarray  #: rad

    @classmethod
    def draw(cls, rng: np.random.Generator, rms: float, f_lo: float, f_hi: float,
             k: int = 3) -> _Wave:
        """``k`` sinusoids between ``f_lo`` and ``f_hi`` Hz, ``rms`` root-mean-square (in
        the caller's unit)."""
        freq = rng.uniform(f_lo, f_hi, k)
        phase = rng.uniform(0.0, 2.0 * np.pi, k)
        weight = rng.normal(size=k)
        return cls(weight * rms * np.sqrt(2.0 / np.sum(weight * weight)), freq, phase)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """The wobble on the uniform grid ``t`` (spacing DT): sin(α_m + β_j) = sin α_m cos β_j
        + cos α_m sin β_j over blocks of _BLOCK samples needs a sine only once a block."""
        n = t.size
        blocks = -(-n // _BLOCK)
        start = t[0] + np.arange(blocks) * (_BLOCK * DT)
        step = np.arange(_BLOCK) * DT
        out = np.zeros((blocks, _BLOCK))
        for a, f, p in zip(self.amplitude, self.freq, self.phase):
            w = 2.0 * np.pi * f
            alpha = w * start + p
            out += (a * np.sin(alpha))[:, None] * np.cos(w * step)
            out += (a * np.cos(alpha))[:, None] * np.sin(w * step)
        return out.ravel()[:n]


def _cumtrapz(y: np.ndarray) -> np.ndarray:
    """Running trapezoid integral of samples ``y`` spaced DT, starting at 0."""
    out = np.empty_like(y)
    out[0] = 0.0
    np.cumsum(0.5 * DT * (y[1:] + y[:-1]), out=out[1:])
    return out


# --- gait and the walking plan ----------------------------------------------------------------
@dataclass(frozen=True)
class Gait:
    """How an activity moves: speeds in m/s, step frequency in Hz, amplitudes in m."""

    speed: float  #: typical walking speed between stops
    step_hz: float  #: steps (not strides) per second at that speed
    bob_m: float  #: vertical oscillation of the body, once per step
    sway_m: float  #: lateral oscillation, once per stride (two steps)
    surge_m: float  #: forward oscillation, once per step
    lateral_accel: float  #: m/s^2 a walker accepts in a turn before slowing down
    ramp_s: float  #: how long a change of speed takes
    bout_s: tuple[float, float]  #: range of the time walked between stops


GAITS: dict[str, Gait] = {
    WALKING: Gait(1.15, 1.85, 0.022, 0.020, 0.012, 1.6, 1.3, (12.0, 35.0)),
    SLOW_WALKING: Gait(0.5, 1.35, 0.010, 0.012, 0.006, 0.8, 1.3, (15.0, 40.0)),
    RUNNING: Gait(2.4, 2.8, 0.050, 0.025, 0.020, 4.5, 1.6, (10.0, 25.0)),
}


@dataclass(frozen=True)
class _Plan:
    """Commanded speed along the loop (m/s), heading turns made while standing (rad),
    and the times at which the walker starts walking the loop the other way round."""

    speed: _Ramps
    turn: _Ramps
    reversals: np.ndarray
    direction0: float
    rest_s: float


def _plan(rng: np.random.Generator, gait: Gait, duration: float, reverse_p: float) -> _Plan:
    """Walk, change speed every few seconds, stop, turn round on the spot (probability
    ``reverse_p`` per stop), walk on: until ``duration`` s. Starts with 1-2 s at rest."""
    rest = float(rng.uniform(1.0, 2.0))
    speeds: list[tuple[float, float, float, float]] = []
    turns: list[tuple[float, float, float, float]] = []
    reversals: list[float] = []
    t, level, heading_offset = rest, 0.0, 0.0
    while t < duration:
        bout_end = t + rng.uniform(*gait.bout_s)
        while t < bout_end and t < duration:
            new = gait.speed * rng.uniform(0.88, 1.12)
            ramp = gait.ramp_s * rng.uniform(0.8, 1.2)
            speeds.append((t, ramp, level, new))
            t, level = t + ramp + rng.uniform(3.0, 9.0), new
        ramp = gait.ramp_s * rng.uniform(0.8, 1.2)
        speeds.append((t, ramp, level, 0.0))
        t, level = t + ramp, 0.0
        stop = rng.uniform(1.2, 4.0)
        if rng.random() < reverse_p:  # turn round on the spot, walk the loop the other way
            turn_s = rng.uniform(1.8, 2.8) / min(1.0, 2.0 * reverse_p)
            stop = max(stop, turn_s + 0.6)
            start = t + 0.5 * (stop - turn_s)
            angle = np.pi if rng.random() < 0.5 else -np.pi
            turns.append((start, turn_s, heading_offset, heading_offset + angle))
            heading_offset += angle
            reversals.append(start + 0.5 * turn_s)
        t += stop
    direction0 = 1.0 if rng.random() < 0.5 else -1.0
    return _Plan(_Ramps.build(speeds, 0.0), _Ramps.build(turns, 0.0),
                 np.array(reversals), direction0, rest)


# --- the loop curve --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Loop:
    """A closed, slightly squared ellipse whose semi-axes drift from lap to lap:
    x = A(θ) X(θ), y = B(θ) Y(θ) with X = (cos θ - ε cos 3θ)/(1 - ε),
    Y = (sin θ + ε sin 3θ)/(1 - ε), |X|, |Y| <= 1 for ε <= 1/9, and
    A = a (1 + μa sin(κ θ + φa)), B likewise. The path's length per radian never vanishes."""

    a: float
    b: float
    mu_a: float
    mu_b: float
    k: float
    ph_a: float
    ph_b: float
    eps: float
    theta0: float

    @classmethod
    def draw(cls, rng: np.random.Generator, reach: float) -> _Loop:
        """A loop that stays ``reach`` m (the phone's distance from the walker) inside."""
        mu_a, mu_b = rng.uniform(0.0, 0.1, 2)
        a = rng.uniform(0.78, 0.95) * (ARENA_HALF_M[0] - reach) / (1.0 + mu_a)
        b = rng.uniform(0.82, 0.97) * (ARENA_HALF_M[1] - reach) / (1.0 + mu_b)
        return cls(a, b, mu_a, mu_b, rng.uniform(0.15, 0.45), *rng.uniform(0, 2 * np.pi, 2),
                   rng.uniform(0.0, 0.08), rng.uniform(0.0, 2 * np.pi))

    def eval(self, th: np.ndarray) -> tuple[np.ndarray, ...]:
        """x, y (m) and their first and second derivatives in θ."""
        s1, c1 = sincos(th)
        c3, s3 = c1 * (4.0 * c1 * c1 - 3.0), s1 * (3.0 - 4.0 * s1 * s1)
        k = 1.0 / (1.0 - self.eps)
        e = self.eps
        X, X1, X2 = k * (c1 - e * c3), k * (-s1 + 3 * e * s3), k * (-c1 + 9 * e * c3)
        Y, Y1, Y2 = k * (s1 + e * s3), k * (c1 + 3 * e * c3), k * (-s1 - 9 * e * s3)
        sin, cos = sincos(self.k * th)  # A and B drift at one rate, with their own phases
        A, A1, A2 = _modulated(self.a, self.mu_a, self.k, self.ph_a, sin, cos)
        B, B1, B2 = _modulated(self.b, self.mu_b, self.k, self.ph_b, sin, cos)
        return (A * X, B * Y, A1 * X + A * X1, B1 * Y + B * Y1,
                A2 * X + 2 * A1 * X1 + A * X2, B2 * Y + 2 * B1 * Y1 + B * Y2)

    def effort(self, th: np.ndarray, gait: Gait) -> np.ndarray:
        """d(commanded distance)/dθ, m/rad: path length per radian divided by the walker's
        slow-down factor g = (1 + (v² κ / a_lat)²)^(-1/4), so turns are walked slower."""
        _, _, x1, y1, x2, y2 = self.eval(th)
        rho = np.sqrt(x1 * x1 + y1 * y1)
        curvature = np.abs(x1 * y2 - y1 * x2) / rho ** 3
        return rho * (1.0 + (gait.speed ** 2 * curvature / gait.lateral_accel) ** 2) ** 0.25


def _modulated(a: float, mu: float, k: float, ph: float, sin_kt: np.ndarray,
               cos_kt: np.ndarray) -> tuple[np.ndarray, ...]:
    """a (1 + μ sin(kθ + φ)) and its first two θ-derivatives, from sin kθ and cos kθ."""
    sin = sin_kt * np.cos(ph) + cos_kt * np.sin(ph)
    cos = cos_kt * np.cos(ph) - sin_kt * np.sin(ph)
    return a * (1.0 + mu * sin), a * mu * k * cos, -a * mu * k * k * sin


def _theta_of(loop: _Loop, gait: Gait, distance: np.ndarray) -> np.ndarray:
    """Invert u(θ) = ∫ effort dθ at the commanded ``distance`` samples (m, signed, 0 at
    θ0): tabulate u with Simpson's rule on nodes _THETA_STEP apart and interpolate θ(u)
    with cubic Hermite pieces using dθ/du = 1/effort (error ~ step^4 / 384, 1e-8 rad)."""
    probe = loop.effort(loop.theta0 + np.linspace(0.0, 60.0, 6001), gait)
    lowest = 0.8 * float(probe.min())
    i_lo = int(np.floor(distance.min() / lowest / _THETA_STEP)) - 2
    i_hi = int(np.ceil(distance.max() / lowest / _THETA_STEP)) + 2
    nodes = loop.theta0 + _THETA_STEP * np.arange(i_lo, i_hi + 1)
    w = loop.effort(nodes, gait)
    w_mid = loop.effort(nodes[:-1] + 0.5 * _THETA_STEP, gait)
    u = np.zeros_like(nodes)
    np.cumsum(_THETA_STEP / 6.0 * (w[:-1] + 4.0 * w_mid + w[1:]), out=u[1:])
    u -= u[-i_lo]
    where = np.interp(distance, u, np.arange(u.size, dtype=np.float64))
    j = np.minimum(where.astype(np.int64), u.size - 2)
    h = u[j + 1] - u[j]
    s = where - j
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * nodes[j] + (s3 - 2 * s2 + s) * h / w[j]
            + (-2 * s3 + 3 * s2) * nodes[j + 1] + (s3 - s2) * h / w[j + 1])


# --- where the phone is relative to the walker -------------------------------------------------
@dataclass(frozen=True)
class _Stride:
    """Per-sample gait state: the stride phase ψ (rad, one cycle per stride of two steps)
    as sin ψ and cos ψ, ``move`` (0 standing, 1 walking) and ``settle`` (0 during the
    initial rest, 1 a second after it)."""

    t: np.ndarray
    sin: np.ndarray
    cos: np.ndarray
    move: np.ndarray
    settle: np.ndarray

    def stride(self, shift: float = 0.0) -> np.ndarray:
        """sin(ψ + shift): once per stride."""
        return self.sin * np.cos(shift) + self.cos * np.sin(shift)

    def step(self, shift: float = 0.0) -> np.ndarray:
        """sin(2ψ + shift): once per step."""
        sin2, cos2 = 2.0 * self.sin * self.cos, 1.0 - 2.0 * self.sin * self.sin
        return sin2 * np.cos(shift) + cos2 * np.sin(shift)


#: How a carried phone sits: its offset from the walker (3, n), m, in the walker's frame,
#: and its attitude (4, n) body -> walker frame, for a span of gait states.
Pose = Callable[[_Stride], tuple[np.ndarray, np.ndarray]]


def _body_oscillation(gait: Gait, st: _Stride) -> np.ndarray:
    """The walker's own bounce in the person frame (3, n), m: surge, sway, bob."""
    return np.stack([gait.surge_m * st.move * st.step(),
                     gait.sway_m * st.move * st.stride(),
                     -gait.bob_m * st.move * st.step(0.5 * np.pi)])


def _handheld(rng: np.random.Generator, gait: Gait, running: bool) -> Pose:
    """Held in front, screen up and tilted towards the face, top pointing ahead; the hand
    follows the body's bounce, trembles, and pumps with the arm when running."""
    hand = np.array([rng.uniform(0.28, 0.36), rng.uniform(-0.16, -0.06),
                     rng.uniform(1.02, 1.12) if running else rng.uniform(1.05, 1.2)])
    arm = 0.04 if running else 0.0  # m of forward-back hand pumping
    wobble = np.radians(8.0 if running else 1.5)
    tremor = [_Wave.draw(rng, rms, 0.1, 0.8) for rms in (0.012, 0.010, 0.010)]
    pitch0, roll0, yaw0 = rng.uniform(0.25, 0.65), rng.uniform(-0.12, 0.2), rng.uniform(-0.15, 0.15)
    sway = [_Wave.draw(rng, np.radians(deg), 0.05, 0.5) for deg in (3.0, 2.5, 3.0)]

    def pose(st: _Stride) -> tuple[np.ndarray, np.ndarray]:
        body = _body_oscillation(gait, st)
        stride = st.move * st.stride()
        offset = hand[:, None] + np.stack([
            0.7 * body[0] + arm * stride + st.settle * tremor[0](st.t),
            0.8 * body[1] + st.settle * tremor[1](st.t),
            0.8 * body[2] + 0.5 * arm * st.move * st.step(0.5 * np.pi)
            + st.settle * tremor[2](st.t),
        ])
        pitch = pitch0 + st.settle * sway[0](st.t) + wobble * st.move * st.stride(0.4)
        roll = roll0 + st.settle * sway[1](st.t) + np.radians(1.5) * stride
        yaw = yaw0 - 0.5 * np.pi + st.settle * sway[2](st.t) + np.radians(2.0) * stride
        return offset, qeuler(yaw, pitch, roll)

    return pose


# --- how an upright phone is mounted: pocket and bag ------------------------------------------
@dataclass(frozen=True)
class Mount:
    """One way of carrying an upright phone (in a trouser pocket, against a bag's wall): which
    way its screen faces and whether its top is up. The four of a placement share the plane
    of the thigh or the wall; ``screen_out``: the screen faces away from the walker's body."""

    screen_out: bool
    top_up: bool

    @property
    def name(self) -> str:
        return f"screen {'out' if self.screen_out else 'in'}, top {'up' if self.top_up else 'down'}"


#: Every placement's mount families, in a fixed order (synth cycles through them).
MOUNTS = tuple(Mount(out, up) for up in (True, False) for out in (True, False))
#: The placements that are mounted upright, one of MOUNTS each sequence.
UPRIGHT = (POCKET, HANDBAG)
#: rad: the phone's heading (the x axis of its level frame, its tilt removed) against the
#: walker's heading, screen out and top up: the walking direction in the level frame is minus
#: this. Measured on the real recordings (docs/odometry.md, "The walking direction from the
#: IMU"; 1 s steps of the Vicon path against the phone's heading, circular mean): the two
#: pockets walk at -35° and -56° (the screen faces ahead and 45° out, right front pocket),
#: the three bags at 154°, 162° and 175° (the phone stands against the bag's wall, its edge
#: ahead, its screen towards the body: the real bags hold the "screen in, top up" family).
#: Set so that the generator's own walks, measured the same way, come out at the real means
#: (-45° and 164°; the bag's pendulum and the phone's lean turn its measured direction by
#: about -10°, hence 6°, not 16°).
MOUNT_YAW = {POCKET: np.radians(45.0), HANDBAG: np.radians(6.0)}
#: rad: a sequence's own mount turns about the vertical by up to this off its family's: the
#: real pockets' walking directions lie 20° apart, the bags' within 21°
MOUNT_YAW_SPREAD = np.radians(10.0)
#: rad, (lo, hi): the phone's lean off upright, tipping its top over the screen (about its x
#: axis) and sideways (about its z axis), drawn per sequence. The real pockets' mean up vector
#: leans 4-5° off the phone's y axis, the bags' 13° (the top 9° back over the screen, 10°
#: sideways).
MOUNT_LEAN = {POCKET: ((np.radians(-1.0), np.radians(7.0)), (np.radians(0.0), np.radians(6.0))),
              HANDBAG: ((np.radians(3.0), np.radians(11.0)), (np.radians(5.0), np.radians(13.0)))}


def mount_attitude(rng: np.random.Generator, attachment: str, mount: Mount) -> np.ndarray:
    """The phone's attitude (4,) in the thigh's or the bag's frame (x ahead, z up) for one
    sequence: its family's, turned about the vertical by up to MOUNT_YAW_SPREAD and leaned
    within MOUNT_LEAN.

    Screen in or top down turns the phone half a turn about its y axis or its z axis, so
    its heading (its level frame's x) turns by a half turn for each: the walking direction
    in its level frame is the same for (out, up) and (in, down), opposite for the other two."""
    flips = (not mount.screen_out) + (not mount.top_up)
    yaw = MOUNT_YAW[attachment] + np.pi * flips + rng.uniform(-MOUNT_YAW_SPREAD, MOUNT_YAW_SPREAD)
    (p_lo, p_hi), (r_lo, r_hi) = MOUNT_LEAN[attachment]
    tip, side = rng.uniform(p_lo, p_hi), rng.uniform(r_lo, r_hi)
    # Rz(yaw) Rx(±90°) stands the phone's y axis up (top down: -y) with its heading at yaw
    pitch = 0.5 * np.pi + tip if mount.top_up else -0.5 * np.pi - tip
    return qmul(qmul(qaxis(2, yaw), qaxis(0, pitch)), qaxis(2, side))


def draw_mount(rng: np.random.Generator) -> Mount:
    """A mount family at random (a caller that cycles through MOUNTS passes its own)."""
    return MOUNTS[int(rng.integers(len(MOUNTS)))]


def _pocket(rng: np.random.Generator, gait: Gait, mount: Mount) -> Pose:
    """Upright in the right front trouser pocket as ``mount`` says (:func:`mount_attitude`),
    swinging with the thigh about the hip once per stride while the pelvis yaws and rolls a
    little."""
    # the thigh's flexion as the phone sees it: the real pockets lean 8-9° off upright (median)
    # and 12-17° (p90) while walking
    swing = np.radians(12.0 if gait.speed > 0.8 else 8.0)
    lever = np.array([rng.uniform(0.05, 0.08), 0.0, -rng.uniform(0.18, 0.24)])[:, None]
    hip = np.array([0.0, -rng.uniform(0.08, 0.12), 0.0])[:, None]
    hip_height = rng.uniform(0.9, 0.98)
    q_mount = mount_attitude(rng, POCKET, mount)

    def pose(st: _Stride) -> tuple[np.ndarray, np.ndarray]:
        q_pelvis = qmul(qaxis(2, np.radians(4.0) * st.move * st.sin),
                        qaxis(0, np.radians(3.0) * st.move * st.cos))
        q_leg = qaxis(1, -swing * st.move * st.stride(0.3))  # flexion about the left axis
        offset = _body_oscillation(gait, st)
        offset[2] += hip_height
        offset += rotate(q_pelvis, hip + rotate(q_leg, lever))
        return offset, qmul(qmul(q_pelvis, q_leg), q_mount)

    return pose


def _handbag(rng: np.random.Generator, gait: Gait, mount: Mount) -> Pose:
    """In a bag hanging from the right hand: a pendulum swinging fore and aft once per
    stride, rocking sideways once per step and slowly twisting; the phone stands in the bag
    against its wall as ``mount`` says (:func:`mount_attitude`)."""
    hand = np.array([rng.uniform(0.0, 0.08), -rng.uniform(0.22, 0.3),
                     rng.uniform(0.82, 0.9)])[:, None]
    strap = np.array([0.0, 0.0, -rng.uniform(0.2, 0.28)])[:, None]
    fore_aft, fore_aft_phase = np.radians(rng.uniform(8.0, 14.0)), rng.uniform(0, 2 * np.pi)
    sideways, sideways_phase = np.radians(rng.uniform(2.0, 5.0)), rng.uniform(0, 2 * np.pi)
    twist = _Wave.draw(rng, np.radians(10.0), 0.03, 0.3)
    q_mount = mount_attitude(rng, HANDBAG, mount)

    def pose(st: _Stride) -> tuple[np.ndarray, np.ndarray]:
        q_bag = qmul(qmul(qaxis(2, st.settle * twist(st.t)),
                          qaxis(1, fore_aft * st.move * st.stride(fore_aft_phase))),
                     qaxis(0, sideways * st.move * st.step(sideways_phase)))
        offset = hand + 0.6 * _body_oscillation(gait, st) + rotate(q_bag, strap)
        return offset, qmul(q_bag, q_mount)

    return pose


#: rad: how far a trolley phone's top may point off the trolley's way ahead (the real
#: trolleys share one forward axis within -6 to +4°, ODOMETRY.md)
TROLLEY_YAW_SPREAD = np.radians(6.0)


def _trolley(rng: np.random.Generator) -> Pose:
    """Flat on a trolley, top pointing ahead (within :data:`TROLLEY_YAW_SPREAD`), which is
    what follows the loop (its pusher walks behind): no step bounce, only a faint rolling
    vibration (tens of µm at 6-14 Hz) while moving."""
    top = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                    rng.uniform(0.56, 0.62)])[:, None]
    shake = [_Wave.draw(rng, 2e-5, 6.0, 14.0) for _ in range(3)]
    tilt = [_Wave.draw(rng, np.radians(0.05), 6.0, 14.0) for _ in range(2)]
    yaw = -0.5 * np.pi + rng.uniform(-TROLLEY_YAW_SPREAD, TROLLEY_YAW_SPREAD)
    q_mount = qmul(qmul(qaxis(2, yaw), qaxis(0, rng.uniform(-0.04, 0.04))),
                   qaxis(1, rng.uniform(-0.04, 0.04)))

    def pose(st: _Stride) -> tuple[np.ndarray, np.ndarray]:
        offset = top + st.move * np.stack([wave(st.t) for wave in shake])
        q_tilt = qmul(qaxis(0, st.move * tilt[0](st.t)), qaxis(1, st.move * tilt[1](st.t)))
        return offset, qmul(q_tilt, q_mount)

    return pose


#: How far (m) each attachment puts the phone from the walker's vertical axis, at most.
_REACH_M = {HANDHELD: 0.42, POCKET: 0.2, HANDBAG: 0.42, TROLLEY: 0.1}
#: Pushing a trolley is slower than walking, and turning it round on the spot is rarer
#: (and slower) than a walker's about-turn.
_SPEED_FACTOR = {TROLLEY: 0.75}
_REVERSE_P = {TROLLEY: 0.15}


def _pose(rng: np.random.Generator, attachment: str, activity: str, gait: Gait,
          mount: Mount | None) -> Pose:
    if attachment == HANDHELD:
        return _handheld(rng, gait, activity == RUNNING)
    if attachment in UPRIGHT:
        assert mount is not None
        return (_pocket if attachment == POCKET else _handbag)(rng, gait, mount)
    return _trolley(rng)


# --- the motion ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Motion:
    """Ground truth of ``n`` consecutive samples of a sequence, at SYN_RATE_HZ."""

    position: np.ndarray  #: (3, n) m, the phone in the world frame
    attitude: np.ndarray  #: (4, n) body -> world, sign-continuous
    heading: np.ndarray  #: (n,) rad, the walker's heading (person x axis), unwrapped
    rate: np.ndarray  #: (3, n) rad/s, body angular velocity in the body frame
    force: np.ndarray  #: (3, n) m/s^2, specific force in the body frame (+G up at rest)
    rest_s: float  #: s at rest at the start of the sequence

    @property
    def n(self) -> int:
        return int(self.heading.size)


SIM_CHUNK = 16_384  #: rows simulated at a time: small enough to stay in the CPU cache


@dataclass(frozen=True)
class MotionModel:
    """One sequence's walk: drawn once (plan, loop, how the phone is carried) with the few
    quantities that need the whole sequence (integrals along it) sampled in advance, then
    evaluated on any span of rows, so long sequences are simulated in cache-sized chunks.
    Padded arrays hold sample k at t = (k - PAD) DT."""

    n: int
    t: np.ndarray  #: (n + 2 PAD,) s
    speed: np.ndarray  #: (n + 2 PAD,) m/s commanded along the loop
    psi: np.ndarray  #: (n + 2 PAD,) rad, stride phase
    heading: np.ndarray  #: (n + 2 PAD,) rad, the walker's heading, unwrapped
    x: np.ndarray  #: (n + 2 PAD,) m, the walker (or trolley) in the world frame
    y: np.ndarray
    pose: Pose
    rest_s: float
    mount: Mount | None = None  #: how the phone is mounted (UPRIGHT placements), else None

    @classmethod
    def draw(cls, rng: np.random.Generator, attachment: str, activity: str,
             n_rows: int, mount: Mount | None = None) -> MotionModel:
        """``mount``: the family of an UPRIGHT placement (None: one at random); other
        placements have one way of being carried and take none."""
        if mount is not None and attachment not in UPRIGHT:
            raise ValueError(f"{attachment}: only {', '.join(UPRIGHT)} take a mount")
        gait = GAITS[activity]
        gait = replace(gait, speed=gait.speed * _SPEED_FACTOR.get(attachment, 1.0))
        t = (np.arange(n_rows + 2 * PAD) - PAD) * DT
        plan = _plan(rng, gait, n_rows * DT, _REVERSE_P.get(attachment, 0.5))
        loop = _Loop.draw(rng, _REACH_M[attachment])
        speed = plan.speed(t)
        reversed_ = np.searchsorted(plan.reversals, t) % 2 == 1
        direction = np.where(reversed_, -plan.direction0, plan.direction0)
        theta = _theta_of(loop, gait, _cumtrapz(direction * speed))
        x, y, x1, y1, _, _ = loop.eval(theta)
        heading = np.unwrap(np.arctan2(y1, x1)) + plan.turn(t)
        if plan.direction0 < 0:
            heading += np.pi
        stride_hz = 0.5 * gait.step_hz * (0.6 + 0.4 * speed / gait.speed)
        psi = rng.uniform(0, 2 * np.pi) + 2.0 * np.pi * _cumtrapz(stride_hz)
        if attachment in UPRIGHT and mount is None:
            mount = draw_mount(rng)
        return cls(n_rows, t, speed, psi, heading, x, y,
                   _pose(rng, attachment, activity, gait, mount), plan.rest_s, mount)

    @property
    def heading0(self) -> float:
        """The walker's heading at row 0, rad."""
        return float(self.heading[PAD])

    def chunk(self, start: int, stop: int) -> Motion:
        """The ground truth of rows [start, stop)."""
        span = slice(start, stop + 2 * PAD)
        t, speed = self.t[span], self.speed[span]
        stride = _Stride(t, *sincos(self.psi[span]), 1.0 - np.exp(-((speed / 0.2) ** 2)),
                         _smoothstep((t - self.rest_s) / 1.5))
        offset, q_attach = self.pose(stride)
        sin_half, cos_half = sincos(0.5 * self.heading[span])  # the walker's frame: about z
        cos_h = cos_half * cos_half - sin_half * sin_half
        sin_h = 2.0 * sin_half * cos_half
        position = np.stack([self.x[span] + cos_h * offset[0] - sin_h * offset[1],
                             self.y[span] + sin_h * offset[0] + cos_h * offset[1], offset[2]])
        attitude = qmul_z(sin_half, cos_half, q_attach)
        accel = (-position[:, 4:] + 16.0 * position[:, 3:-1] - 30.0 * position[:, 2:-2]
                 + 16.0 * position[:, 1:-3] - position[:, :-4]) / (12.0 * DT * DT)
        accel[2] += G
        inner = slice(PAD, -PAD)
        return Motion(position[:, inner], attitude[:, inner], self.heading[start + PAD:stop + PAD],
                      _body_rate(attitude), rotate_inv(attitude[:, inner], accel), self.rest_s)


def simulate_motion(rng: np.random.Generator, attachment: str, activity: str,
                    n_rows: int, mount: Mount | None = None) -> Motion:
    """A walk of ``n_rows`` samples with the phone carried as ``attachment`` (and
    ``mount``, :meth:`MotionModel.draw`), in one piece."""
    return MotionModel.draw(rng, attachment, activity, n_rows, mount).chunk(0, n_rows)


def _body_rate(q: np.ndarray) -> np.ndarray:
    """Body angular velocity (3, n - 4), rad/s, at the inner samples: the derivative of
    r(j) = log(q_k* q_{k+j}) at j = 0 by the 5-point stencil. With d_k = q_k* q_{k+1},
    q_k* q_{k+2} = d_k d_{k+1} and log(q_k* q_{k-j}) = -log(q_{k-j}* q_k)."""
    d1 = qmul(qconj(q[:, :-1]), q[:, 1:])  # d_k, k = 0 .. N-2
    d2 = qmul(d1[:, :-1], d1[:, 1:])  # q_k* q_{k+2}, k = 0 .. N-3
    r1, r2 = qlog(d1), qlog(d2)
    n = q.shape[1] - 2 * PAD
    ahead1, behind1 = r1[:, PAD:PAD + n], r1[:, PAD - 1:PAD - 1 + n]
    ahead2, behind2 = r2[:, PAD:PAD + n], r2[:, PAD - 2:PAD - 2 + n]
    return (8.0 * (ahead1 + behind1) - (ahead2 + behind2)) / (12.0 * DT)


# --- what the IMU makes of it ---------------------------------------------------------------------
@dataclass(frozen=True)
class SensorErrors:
    """One device's sensor errors: biases are fixed per device, noise is white (std)."""

    gyro_bias: np.ndarray  #: (3,) rad/s
    accel_bias: np.ndarray  #: (3,) m/s^2
    hard_iron: np.ndarray  #: (3,) µT
    gyro_noise: float = 0.0015  #: rad/s
    accel_noise: float = 0.012  #: m/s^2
    mag_noise: float = 0.3  #: µT

    @classmethod
    def draw(cls, rng: np.random.Generator) -> SensorErrors:
        return cls(rng.normal(0.0, 0.002, 3), rng.normal(0.0, 0.01, 3), rng.normal(0.0, 2.0, 3))

    @classmethod
    def none(cls) -> SensorErrors:
        z = np.zeros(3)
        return cls(z, z, z, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Imu:
    """What the phone reports, (3, n) each, before CoreMotion's gravity split."""

    euler: np.ndarray  #: CoreMotion roll, pitch, yaw, rad (its own, drifting yaw reference)
    rate: np.ndarray  #: rad/s, body frame
    force: np.ndarray  #: m/s^2, specific force, body frame
    mag: np.ndarray  #: µT, body frame, refreshed at 50 Hz (on even rows)


@dataclass(frozen=True)
class ImuModel:
    """A phone's sensors during one sequence: the device's errors and CoreMotion's yaw,
    which starts at an arbitrary reference, drifts slowly and under-reports turning by
    5-25% (OXIOD.md). Drawn once, applied chunk by chunk."""

    errors: SensorErrors
    attachment: str
    yaw_reference: float  #: rad
    under_report: float  #: fraction of the walker's turning CoreMotion misses
    drift_rate: float  #: rad/s
    drift: _Wave  #: rad
    heading0: float  #: the walker's heading at row 0, rad

    @classmethod
    def draw(cls, rng: np.random.Generator, errors: SensorErrors, attachment: str,
             heading0: float) -> ImuModel:
        return cls(errors, attachment, rng.uniform(-np.pi, np.pi), rng.uniform(0.05, 0.25),
                   rng.normal(0.0, 0.001), _Wave.draw(rng, 0.05, 0.002, 0.02), heading0)

    def readings(self, rng: np.random.Generator, motion: Motion, start: int) -> Imu:
        """The readings of rows [start, start + motion.n); ``start`` even, so that the
        magnetometer's 50 Hz samples fall on even rows of every chunk."""
        if start % 2:
            raise ValueError(f"start={start}: chunks must start on an even row")
        n, e = motion.n, self.errors
        rate = motion.rate + e.gyro_bias[:, None] + normal(rng, (3, n)) * e.gyro_noise
        force = motion.force + e.accel_bias[:, None] + normal(rng, (3, n)) * e.accel_noise
        fresh = np.arange(0, n, 2)
        mag = magnetometer(motion, self.attachment, fresh) + e.hard_iron[:, None]
        mag += normal(rng, mag.shape) * e.mag_noise
        mag = np.repeat(mag, 2, axis=1)[:, :n]
        t = (start + np.arange(n)) * DT
        yaw = (self.yaw_reference - self.under_report * (motion.heading - self.heading0)
               + self.drift_rate * t + self.drift(t))
        return Imu(euler_zxy(qmul_z(*sincos(0.5 * yaw), motion.attitude)), rate, force, mag)


def magnetometer(motion: Motion, attachment: str, rows: np.ndarray | None = None) -> np.ndarray:
    """The field (3, n), µT, in the body frame at ``rows`` (all by default) without device
    errors: Earth's field plus the room's anomaly, shielded and offset by the trolley's
    metal when on a trolley."""
    position = motion.position if rows is None else motion.position[:, rows]
    attitude = motion.attitude if rows is None else motion.attitude[:, rows]
    field = np.broadcast_to(EARTH_FIELD_UT[:, None], position.shape).copy()
    for amplitude, wave, phase in _ANOMALY:
        field += amplitude[:, None] * sincos(wave @ position + phase)[0]
    body = rotate_inv(attitude, field)
    if attachment == TROLLEY:
        body = _TROLLEY_SHIELDING[:, None] * body + _TROLLEY_FIELD_UT[:, None]
    return body
