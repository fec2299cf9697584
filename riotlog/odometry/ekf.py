"""An extended Kalman filter that fuses a network's window displacements with the heading
filter's sensors: gyro propagation, magnetometer updates where the field is steady.

Honest like every estimator: it reads the IMU stream, the first pose, and the network's own
estimate of the same sequence (its window steps: :class:`Steps`), nothing of the ground
truth after t0. Pure numpy; no stage above :mod:`riotlog.odometry` is imported.

State (radians, seconds, metres):

- ``psi``: the phone's heading now (the twist about world z, :func:`riotlog.geometry.heading`);
- ``b``: the gyro's bias about the vertical, rad/s (heading increments are ``dpsi - b dt``);
- ``d``: the magnetometer reference's error, rad: the field's direction in the world is known
  only from the sequence's own first seconds (self-aligned) or a learned field
  (:mod:`riotlog.odometry.heading`), and every magnetometer heading shares that one offset;
- one clone ``(p_x, p_y, p_z, psi)`` for each window whose samples are still ahead: the
  filter's position and heading at the window's anchor sample ``a`` (stochastic cloning, as
  TLIO keeps past states), with every cross-covariance.

Propagation, sample to sample, by the gyro's rate about the world vertical with the tilt from
the attitude as the heading filter takes it (:func:`riotlog.odometry.heading.body_up`,
``heading.magnetometer_heading``'s increments), a heading random walk and a bias random walk.
Updates, once a ``mag_every_s`` where the field is steady (the heading filter's criterion,
:func:`heading.magnetometer_steady`; ``auto`` takes the gyro alone elsewhere): the
magnetometer's heading (the heading filter's target) as ``psi + d`` with noise ``mag_deg``,
one reading a period: the circular mean over the period of each sample's target less the
heading the gyro carried to that sample (the phone turns within a period).

The window steps: **the displacement as a control input of the position**, with its
covariance and the heading's Jacobian, from the anchor's clone. Window j moves the sequence
from its anchor ``a`` to each of its new samples k (those after the previous window's last,
up to its own last ``b``): ``p(k) = p(a) + Rz(psi(a)) l(k)``, ``l(k)`` the network's own
motion ``est[k] - est[a]`` in the window's frame (turned back by the heading ``psi_net(a)``
the recursion turned it by; ``l(b)`` is the step's ``disp``). So the filter puts the
network's displacement where its own heading says, not where the network's heading source
did; its covariance is the clone's carried through ``[I, dR/dpsi l]`` plus the step's ``cov``
turned into the world, spread over the window's samples in proportion ``(k - a) / (b - a)``.
A later window's anchor is one of these samples and is cloned there, with its correlations.

Why a control input and not a measurement update of ``p(b) - p(a)``: nothing else observes
the position (no fixes), so the state has no position of its own at ``b`` to weigh the step
against; an update would set it to the step's anyway, and through the heading's Jacobian it
would let the network's displacement direction pull the heading, which a level-frame network
cannot see (it is given its inputs turned by the heading). As a control the position follows
the displacements exactly and the heading is the sensors' alone; what the filter adds is the
heading (gyro bias, reference offset, magnetometer weighed by their variances), positions
corrected through the clones' correlation with it (a magnetometer update that turns the
heading turns the positions of the windows still open with it), and a covariance.

Outputs a sample: the position ``p(k)`` above (the network's own estimate between steps, plus
the filter's correction), the attitude ``Rz(psi) * tilt`` in the marker's terms
(:func:`heading.marker_attitude`), the position covariance (n, 3, 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import heading
from riotlog.schemas import names

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Noise:
    """The filter's noises (1-sigma), chosen from docs/odometry.md's measured figures."""

    #: the first pose's heading (the Vicon marker's, about 3° of tilt from the phone's)
    psi0_deg: float = 1.0
    #: heading random walk, °/√s: the gyro's heading error once its bias is out (the `gyro`
    #: source errs 17° median over 3-4 minute room sequences, most of it bias)
    heading_rw_deg: float = 0.3
    #: initial gyro bias about the vertical, °/s (bias 0.1-0.4 °/s on the carried sequences)
    bias0_deg_s: float = 0.15
    bias_rw_deg_s: float = 0.002  #: bias random walk, °/s/√s
    #: one magnetometer heading (a period's circular mean), °: its error is correlated over
    #: tens of seconds (±7° on a good room sequence, 10-41° for 150 s on a bad pocket one), so
    #: one reading a period is weighed as this much white noise
    mag_deg: float = 20.0
    mag_every_s: float = 1.0  #: s between magnetometer updates
    #: the magnetometer reference's error, °: self-aligned, 20 s of readings (20° / √20; the
    #: gyro bias's share, b times half the window, is added with its correlation); with a
    #: learned field
    ref_self_deg: float = 5.0
    ref_field_deg: float = 3.0
    #: a window step's covariance where the network has none: per horizontal axis and
    #: vertical, m, for a step of ``step_samples`` samples (scaled by its length). From the
    #: networks' RTE at 1 s on held-out sequences (0.21-0.34 m, docs/odometry.md): 0.2 m an axis
    fixed_step_xy_m: float = 0.2
    fixed_step_z_m: float = 0.05
    fixed_step_samples: int = 99

    def info(self) -> dict[str, str]:
        return {"ekf_psi0_deg": f"{self.psi0_deg:g}", "ekf_heading_rw_deg_rt_s": f"{self.heading_rw_deg:g}",
                "ekf_bias0_deg_s": f"{self.bias0_deg_s:g}", "ekf_bias_rw_deg_s_rt_s": f"{self.bias_rw_deg_s:g}",
                "ekf_mag_deg": f"{self.mag_deg:g}", "ekf_mag_every_s": f"{self.mag_every_s:g}",
                "ekf_ref_self_deg": f"{self.ref_self_deg:g}", "ekf_ref_field_deg": f"{self.ref_field_deg:g}"}

    def fixed_cov(self, samples: np.ndarray) -> np.ndarray:
        """(k, 3, 3) m²: the fixed step covariance for steps of ``samples`` (k,) samples."""
        f = np.maximum(np.asarray(samples, dtype=np.float64), 1.0) / self.fixed_step_samples
        cov = np.zeros((f.shape[0], 3, 3))
        cov[:, 0, 0] = cov[:, 1, 1] = f * self.fixed_step_xy_m ** 2
        cov[:, 2, 2] = f * self.fixed_step_z_m ** 2
        return cov


DEFAULT_NOISE = Noise()


@dataclass
class Steps:
    """A network's window steps, as :class:`riotlog.train.estimator.WindowSteps` holds them
    (any object with these attributes will do)."""

    a: np.ndarray  #: (k,) int, each window's anchor sample
    b: np.ndarray  #: (k,) int, its last new sample
    disp: np.ndarray  #: (k, 3) m, est[b] - est[a] in the window's frame
    cov: np.ndarray | None  #: (k, 3, 3) m² in that frame, or None
    psi: np.ndarray | None  #: (k,) rad, the heading that turned it into the world (level frame)


@dataclass
class Filtered:
    """One sequence's filter output."""

    pos: np.ndarray  #: (n, 3) m, world
    quat: np.ndarray  #: (n, 4) the marker's attitude (w, x, y, z)
    cov: np.ndarray  #: (n, 3, 3) m², position covariance
    psi: np.ndarray  #: (n,) rad, the filter's phone heading
    psi_var: np.ndarray  #: (n,) rad², its variance
    bias: np.ndarray  #: (n,) rad/s, the gyro bias about the vertical
    info: dict[str, str] = field(default_factory=dict)


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _writers(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) the window that wrote each sample: window j the samples after the previous
    window's last new sample up to its own (``b``); the first sample -1 (the first pose);
    samples after the last window's ``b`` (none, for a complete recursion) the last window."""
    w = np.full(n, -1, dtype=np.int64)
    lo = 0
    for j in range(a.shape[0]):
        hi = min(int(b[j]), n - 1)
        if hi > lo:
            w[lo + 1 : hi + 1] = j
            lo = hi
    if a.shape[0]:
        w[lo + 1 :] = a.shape[0] - 1
    return w


def filter_sequence(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
                    attitude: np.ndarray | None, quat0: np.ndarray, pos0: np.ndarray,
                    est: np.ndarray, steps, *, field: heading.MagneticField | None = None,
                    noise: Noise = DEFAULT_NOISE) -> Filtered:
    """The filter over one sequence: its IMU stream and first pose (``quat0`` the marker's
    attitude), the network's estimate ``est`` (n, 3) world positions and its window
    ``steps`` (:class:`Steps`). ``field``: a learned magnetic field, used where the heading
    filter would use it (it agrees with the sequence's own first seconds)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    n = t_ns.shape[0]
    est = np.asarray(est, dtype=np.float64)
    a_s, b_s = np.asarray(steps.a, dtype=np.int64), np.asarray(steps.b, dtype=np.int64)
    k_steps = a_s.shape[0]
    if est.shape != (n, 3):
        raise RiotlogError(f"ekf: estimate of shape {est.shape}, expected ({n}, 3)")
    if n and (k_steps == 0 or a_s[0] != 0 or np.any(np.diff(b_s) < 0) or np.any(b_s < a_s)
              or np.any(a_s >= n)):
        raise RiotlogError("ekf: expected window steps from sample 0, in order of their last "
                           "samples, each ending at or after its anchor inside the sequence")
    disp = np.asarray(steps.disp, dtype=np.float64).reshape(-1, 3)
    cov = steps.cov
    fixed = cov is None
    cov = noise.fixed_cov(b_s - a_s) if fixed else np.asarray(cov, dtype=np.float64)
    psi_net = None if steps.psi is None else np.asarray(steps.psi, dtype=np.float64)

    # --- the heading filter's inputs: tilt, gyro increments about the vertical, magnetometer
    up, tilt_from = heading.body_up(t_ns, gyro, accel, attitude)
    choice = heading.estimate(t_ns, gyro, accel, mag, attitude, quat0, source=heading.SOURCE_AUTO,
                              field=field).info  # the heading filter's own decisions, reused
    use_field = field if choice.get("alignment") == heading.ALIGN_FIELD else None
    f, target = heading.magnetometer_heading(t_ns, gyro, up, mag, quat0, field=use_field)
    use_mag = choice.get("heading") == heading.SOURCE_FILTER and target is not None
    every = max(1, round(noise.mag_every_s * names.SYN_RATE_HZ))
    if n > 1:
        period = float(np.median(np.diff(t_ns))) / names.NS_PER_S
        every = max(1, round(noise.mag_every_s / period)) if period > 0 else every
    # self-aligned, the readings of the alignment window made the reference: their errors
    # are in ``d`` already, so the updates start after it (the gyro carries the first pose)
    first_update_ns = int(t_ns[0]) + (0 if use_field is not None else
                                      int(heading.SELF_GAINS.align_s * names.NS_PER_S)) if n else 0

    q_psi = (noise.heading_rw_deg * _DEG) ** 2
    q_b = (noise.bias_rw_deg_s * _DEG) ** 2
    r_mag = (noise.mag_deg * _DEG) ** 2
    # state: [psi, b, d] + 4 a live clone (p_x, p_y, p_z, psi)
    x = np.array([f.psi0, 0.0, 0.0])
    var_b = (noise.bias0_deg_s * _DEG) ** 2
    P = np.diag([(noise.psi0_deg * _DEG) ** 2, var_b,
                 ((noise.ref_field_deg if use_field is not None else noise.ref_self_deg) * _DEG) ** 2])
    if use_field is None:  # self-aligned on the gyro heading, whose bias drifts it by b t
        half = heading.SELF_GAINS.align_s / 2.0
        P[1, 2] = P[2, 1] = var_b * half
        P[2, 2] += var_b * half ** 2
    slot: dict[int, int] = {}  # window -> index of its clone's p_x in x
    writer = _writers(n, a_s, b_s)
    anchors_at: dict[int, list[int]] = {}
    for j in range(k_steps):
        anchors_at.setdefault(int(a_s[j]), []).append(j)
    ends_at: dict[int, list[int]] = {}
    for j in range(k_steps - 1):  # the last window's clone stays for any tail
        ends_at.setdefault(int(min(b_s[j], n - 1)), []).append(j)

    out_pos = np.zeros((n, 3))
    out_cov = np.zeros((n, 3, 3))
    out_psi = np.zeros(n)
    out_psi_var = np.zeros(n)
    out_bias = np.zeros(n)
    updates = 0
    span = np.maximum(b_s - a_s, 1).astype(np.float64)
    rot_cov = [None] * k_steps  # each window's step covariance in the world, once its clone is
    for k in range(n):
        if k:
            d = float(f.dt[k - 1])
            x[0] += float(f.dpsi[k - 1]) - d * x[1]
            P[0, :] -= d * P[1, :]
            P[:, 0] -= d * P[:, 1]
            P[0, 0] += q_psi * d
            P[1, 1] += q_b * d
            if use_mag and k % every == 0 and t_ns[k] > first_update_ns:
                lo = max(0, k - every + 1)
                ok = f.valid[lo : k + 1]
                if ok.sum() * 2 >= ok.shape[0]:
                    # each reading against the heading the gyro carried to it (the phone
                    # turns within a period), their circular mean the innovation
                    e = target[lo : k + 1] - np.append(out_psi[lo:k], x[0])
                    e = e[ok] - x[2]
                    y = math.atan2(float(np.sin(e).mean()), float(np.cos(e).mean()))
                    h_p = P[0, :] + P[2, :]  # H = e_psi + e_d
                    s_ = h_p[0] + h_p[2] + r_mag
                    gain = h_p / s_
                    x += gain * y
                    P -= np.outer(gain, h_p)
                    P = 0.5 * (P + P.T)
                    updates += 1
        # the position at k: the network's own motion from its window's anchor, turned by the
        # filter's heading there
        j = int(writer[k])
        g_row = None
        if j < 0:
            pos_k, cov_k = np.asarray(pos0, dtype=np.float64).copy(), np.zeros((3, 3))
        else:
            i = slot[j]
            aj = int(a_s[j])
            lw = est[k] - est[aj]
            if psi_net is not None:
                lw = _rz(-float(psi_net[j])) @ lw
                r = _rz(float(x[i + 3]))
                turned = r @ lw
                jac = np.array([-turned[1], turned[0], 0.0])
            else:  # body frame: the network's displacements are already the world's
                turned, jac = lw, np.zeros(3)
            pos_k = x[i : i + 3] + turned
            g_row = np.zeros((3, x.shape[0]))
            g_row[:, i : i + 3] = np.eye(3)
            g_row[:, i + 3] = jac
            if rot_cov[j] is None:
                r = _rz(float(x[i + 3])) if psi_net is not None else np.eye(3)
                rot_cov[j] = r @ cov[j] @ r.T
            frac = (k - aj) / span[j]
            cov_k = g_row @ P @ g_row.T + frac * rot_cov[j]
        out_pos[k], out_cov[k] = pos_k, cov_k
        out_psi[k], out_psi_var[k], out_bias[k] = x[0], P[0, 0], x[1]
        for w in anchors_at.get(k, ()):  # clone (p(k), psi(k)) for the windows anchored here
            m = x.shape[0]
            g = np.zeros((4, m))
            if g_row is not None:
                g[:3] = g_row
            g[3, 0] = 1.0
            noise_w = np.zeros((4, 4))
            noise_w[:3, :3] = cov_k - (g_row @ P @ g_row.T if g_row is not None else 0.0)
            x = np.concatenate([x, pos_k, [x[0]]])
            gp = g @ P
            P = np.block([[P, gp.T], [gp, gp @ g.T + noise_w]])
            slot[w] = m
        for w in ends_at.get(k, ()):  # a window whose samples are all placed: marginalise
            i = slot.pop(w)
            keep = np.r_[0:i, i + 4 : x.shape[0]]
            x, P = x[keep], P[np.ix_(keep, keep)]
            for v, iv in slot.items():
                if iv > i:
                    slot[v] = iv - 4

    tilt = geometry.tilt(up)
    quat = heading.marker_attitude(geometry.quat_mul(geometry.axis_angle_quat("z", out_psi), tilt))
    steady = choice.get("heading_choice", "")
    info = {"filter": "ekf", "ekf_tilt": tilt_from,
            "ekf_heading_updates": (f"magnetometer every {noise.mag_every_s:g} s: {updates}"
                                    if use_mag else "none: the gyro alone"),
            "ekf_alignment": ("none" if not use_mag else heading.ALIGN_FIELD if use_field
                              is not None else heading.ALIGN_SELF),
            "ekf_bias_deg_s": f"{math.degrees(x[1]):.3f}",
            "ekf_step_cov": "fixed" if fixed else "network"}
    if steady:
        info["heading_choice"] = steady
    return Filtered(out_pos, quat, out_cov, out_psi, out_psi_var, out_bias, info)
