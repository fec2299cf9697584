"""A trained run as an estimator: recursive sliding-window inference (:class:`RunEstimator`).

Honesty. :class:`RunEstimator` implements :class:`riotlog.odometry.estimator.Estimator`: it
receives the IMU stream and the ground-truth pose at the first sample only
(:class:`~riotlog.odometry.estimator.SequenceInput`), never the rest of the ground truth.

The recursion, for a causal model trained on window-relative positions (see
``docs/models.md``): windows of T samples every S (the run's window and stride) slide over
the sequence. In window w, starting at sample s, the positions of samples already estimated
(from earlier windows) give the priors of their steps, re-referenced to the estimate at s;
the priors of the new steps are filled by ``passes`` refinement passes: run the model, shift
its output by one step into the unknown priors, run again. The new samples' estimates are
the estimate at s plus the model's output. The first window starts at the first pose, at
rest (OxIOD sequences start at rest), with zero priors. Sequences are advanced together,
window w of every sequence in one batch.

Uncertainty. Where the model returns ``"pos_var"`` (a run with a covariance head, an
ensemble), each new sample's covariance is its window anchor's plus the window's variance
turned into the world (:func:`recursion`): ``Estimate.cov``. :meth:`RunEstimator.estimate_steps`
gives, beside each estimate, the window steps (:class:`WindowSteps`) a filter fuses.

The models estimate positions only. The attitude written with them is, in the body frame,
the phone's CoreMotion attitude aligned to the world at the first pose
(:func:`riotlog.odometry.heading.coremotion`) and, in the level frame, the
magnetometer filter's (aligned with the field the run learned from its training sequences
where the sequence agrees with it, :mod:`riotlog.train.field`; self-aligned elsewhere), whose
heading also turns the outputs into the world; both in the ground truth's terms (the
marker's attitude), as the baselines write theirs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import heading
from riotlog.odometry.estimator import Estimate, SequenceInput
from riotlog.schemas import names
from riotlog.schemas.runinfo import RunInfo
from riotlog.train import frames
from riotlog.train.field import run_field
from riotlog.train.runs import load_run

#: refinement passes a window: each fills one more step of the unknown priors exactly (for
#: a causal model) and the rest approximately
DEFAULT_PASSES = 3


@dataclass
class WindowSteps:
    """One sequence's network displacements, one row a window of the recursion, in order.

    Window w, anchored at sample ``a[w]`` (its first sample, estimated by earlier windows),
    gives the samples after the ones already known; its step runs from ``a[w]`` to ``b[w]``,
    the window's last new sample. ``disp[w]`` is ``est[b] - est[a]`` in the window's frame:
    in the level frame before the turn by the world heading ``psi[w]`` (so
    ``rotate_z(disp, psi) == est[b] - est[a]``), in the body frame as the model gave it (then
    already the world's). A filter fuses these (:mod:`riotlog.odometry`'s EKF estimator).
    """

    a: np.ndarray  #: (k,) int, the sample a step starts at (the window's anchor)
    b: np.ndarray  #: (k,) int, the sample it ends at (the window's last new sample)
    disp: np.ndarray  #: (k, 3) m, est[b] - est[a] in the window's frame
    #: (k, 3, 3) m², the covariance of disp in that frame (diagonal: the model's ``pos_var``
    #: at step b - a); None where the model has no covariance head
    cov: np.ndarray | None
    psi: np.ndarray | None  #: (k,) rad, the world heading that turned it (level frame), else None


class RunEstimator:
    """The run ``version`` of a lake (``LAKE/runs/<version>/``), loaded once."""

    def __init__(self, lake: Path, version: str, *, passes: int = DEFAULT_PASSES,
                 device: str = "cpu", alignment: str = heading.ALIGN_FIELD) -> None:
        model, run_info, norm = load_run(Path(lake), version, device=device)
        if alignment not in (heading.ALIGN_FIELD, heading.ALIGN_SELF):
            raise RiotlogError(f"alignment: expected {heading.ALIGN_FIELD} or {heading.ALIGN_SELF}, "
                               f"got {alignment!r}")
        self._setup(version, model, run_info, norm, passes, device,
                    run_field(run_info) if alignment == heading.ALIGN_FIELD else None)

    @classmethod
    def of_model(cls, model, norm, run_info: RunInfo, *, version: str = "in-memory",
                 passes: int = DEFAULT_PASSES, device: str = "cpu") -> RunEstimator:
        """The estimator of a model already in memory, ``run_info`` the record a run's
        ``run.json`` would hold (inference reads its window, stride, features, input_frame);
        headings self-aligned (no learned field). ``riotlog bench infer`` times it."""
        self = cls.__new__(cls)
        self._setup(version, model, run_info, norm, passes, device, None)
        return self

    def _setup(self, version: str, model, run_info: RunInfo, norm, passes: int, device: str,
               field) -> None:
        self.version = version
        self.passes = passes
        self.device = device
        self.model, self.run_info, self.norm = model, run_info, norm
        #: the field learned with the run, used where a sequence agrees with it (level frame)
        self.field = field
        self.window = self.run_info.window
        self.stride = self.run_info.stride or self.window // 2
        self.features = self.run_info.features
        self.frame = self.run_info.input_frame
        self._heading_info: dict[str, str] = {"heading": heading.SOURCE_COREMOTION,
                                              "alignment": heading.ALIGN_FIRST_POSE}

    def check(self, seqs: list[SequenceInput]) -> None:
        for s in seqs:
            if s.window is not None and s.window != self.window:
                raise RiotlogError(f"{s.log}: ingested with windows of {s.window} samples, but "
                                   f"run {self.version} was trained on windows of {self.window}")

    def estimate(self, seqs: list[SequenceInput]) -> list[Estimate]:
        return [e for e, _ in self._estimate(seqs, None)]

    def estimate_steps(self, seqs: list[SequenceInput]) -> list[tuple[Estimate, WindowSteps]]:
        """As :meth:`estimate` (honest), with each sequence's window steps beside its estimate."""
        return self._estimate(seqs, None)

    def estimate_with_truth(self, seqs: list[SequenceInput],
                            truth: list[np.ndarray]) -> list[Estimate]:
        """NOT honest: each window's position priors from the ground truth ``truth`` (n, 3)
        a sequence, as in training cycle 1 (``riotlog infer RUN --priors truth``)."""
        return [e for e, _ in self._estimate(seqs, [t - t[:1] for t in truth])]

    def _estimate(self, seqs: list[SequenceInput],
                  truth: list[np.ndarray] | None) -> list[tuple[Estimate, WindowSteps]]:
        if self.frame == names.FRAME_INPUT_BODY:
            rec = recursion(self.model, self.norm, [s.features(self.features) for s in seqs],
                            window=self.window, stride=self.stride, passes=self.passes,
                            device=self.device, truth=truth, members=self._ensemble())
            # in the ground truth's terms: the marker's attitude (the phone's, turned by the
            # phone-to-marker rotation), as the baselines write it
            return [(Estimate(s.pos0[None, :] + r.pos,
                              heading.marker_attitude(heading.coremotion(s.attitude, s.quat0)),
                              _spread_info(r.members), cov=r.cov), r.steps)
                    for s, r in zip(seqs, rec)]
        # level frame: inputs turned with the phone's own attitude, outputs into the world
        # with the heading source (the self-aligned filter: IMU and first pose only)
        tilted, rel_heading, world_heading, attitudes, infos = [], [], [], [], []
        hint = self.features == names.FEATURES_IMU6_WALK
        for s in seqs:
            u, h = frames.tilted(s.features(names.FEATURES_IMU6 if hint else self.features),
                                 s.attitude)
            src = heading.estimate(s.t_ns, s.gyro, s.accel, s.mag, s.attitude, s.quat0,
                                   source=heading.SOURCE_AUTO, field=self.field)
            info = dict(src.info)
            psi = geometry.heading(src.quat)
            if self.frame == names.FRAME_INPUT_WALK or hint:  # IMU only, as in training
                a = frames.walk_angle(s.t_ns, s.accel, s.attitude if s.attitude_source
                                      == names.ATTITUDE_COREMOTION else None, s.gyro)
                if hint:
                    u = np.concatenate([u, frames.walk_hint(a, u.shape[0])], axis=1)
                else:
                    u, psi = frames.rotate_z(u, np.full(u.shape[0], -a)), psi + a
                info["walk_angle_deg"] = f"{math.degrees(a):.1f}"
            infos.append(info)
            tilted.append(u)
            rel_heading.append(h)
            world_heading.append(psi)
            attitudes.append(heading.marker_attitude(src.quat))
        rec = recursion(self.model, self.norm, tilted, window=self.window, stride=self.stride,
                        passes=self.passes, device=self.device, rel_heading=rel_heading,
                        world_heading=world_heading, truth=truth, members=self._ensemble())
        for r, info in zip(rec, infos):
            info.update(_spread_info(r.members))
        self._heading_info = {"heading": heading.SOURCE_AUTO, "alignment": (
            heading.ALIGN_SELF if self.field is None else
            f"{heading.ALIGN_FIELD} where it agrees with the sequence, else {heading.ALIGN_SELF}")}
        return [(Estimate(s.pos0[None, :] + r.pos, q, i, cov=r.cov), r.steps)
                for s, r, q, i in zip(seqs, rec, attitudes, infos)]

    def _ensemble(self) -> bool:
        """Whether the recursion should carry the members' offsets (an ensemble)."""
        return bool(self.run_info.members)

    def info(self) -> dict[str, str]:
        members = self.run_info.members
        ens = {"ensemble": f"{len(members)} members: {', '.join(m.version for m in members)}"
               } if members else {}
        return {"method": self.version, names.ESTIMATE_KIND_KEY: names.ESTIMATE_KIND_RUN, "model": self.run_info.model,
                "split": self.run_info.split, "passes": str(self.passes),
                "input_frame": self.frame, **ens, **self._heading_info}

    def windows(self, seqs: list[SequenceInput]) -> int:
        return sum(len(_starts(s.n, self.window, self.stride)) for s in seqs)


def _spread_info(offsets: np.ndarray | None) -> dict[str, str]:
    """An ensemble's ``member_spread_m``: the root mean square over the members of the
    distance between the final position each member's own displacements give (with the
    ensemble's priors, see :func:`recursion`'s ``members``) and the ensemble's."""
    if offsets is None or offsets.shape[0] == 0:
        return {}
    off = offsets[:, -1]  # (M, 3) m
    return {"member_spread_m": f"{math.sqrt(float(np.mean(np.sum(off ** 2, axis=1)))):.3f}"}


# --- the recursion ----------------------------------------------------------------------------
def _starts(n: int, window: int, stride: int) -> list[int]:
    """Window starts covering every sample: 0, S, 2S, ... and one ending at the last sample."""
    if n <= window:
        return [0]
    starts = list(range(0, n - window + 1, stride))
    if starts[-1] + window < n:
        starts.append(n - window)
    return starts


@dataclass
class Recursed:
    """One sequence's result of :func:`recursion`."""

    pos: np.ndarray  #: (n, 3) m, relative to the first pose, in the world frame
    #: (n, 3, 3) m², each position's covariance in the world frame (0 at the first pose), where
    #: the model returns ``"pos_var"``; else None
    cov: np.ndarray | None
    steps: WindowSteps
    #: (M, n, 3) m, an ensemble's members' offsets from ``pos`` (``members=True``), else None
    members: np.ndarray | None = None


def recursive_estimate(model, norm, features: list[np.ndarray], *, window: int, stride: int,
                       passes: int = DEFAULT_PASSES, device: str = "cpu", max_batch: int = 256,
                       rel_heading: list[np.ndarray] | None = None,
                       world_heading: list[np.ndarray] | None = None,
                       truth: list[np.ndarray] | None = None) -> list[np.ndarray]:
    """Positions relative to the first pose, (n_i, 3) a sequence: :func:`recursion`'s ``pos``."""
    return [r.pos for r in recursion(model, norm, features, window=window, stride=stride,
                                     passes=passes, device=device, max_batch=max_batch,
                                     rel_heading=rel_heading, world_heading=world_heading,
                                     truth=truth)]


def recursion(model, norm, features: list[np.ndarray], *, window: int, stride: int,
              passes: int = DEFAULT_PASSES, device: str = "cpu", max_batch: int = 256,
              rel_heading: list[np.ndarray] | None = None,
              world_heading: list[np.ndarray] | None = None,
              truth: list[np.ndarray] | None = None, members: bool = False) -> list[Recursed]:
    """Positions relative to the first pose, (n_i, 3) a sequence, from the inputs alone, with
    their covariance (where the model has a covariance head) and the window steps.

    ``features``: (n_i, F) per sequence, not yet standardised. Sequences advance together:
    window w of every sequence that has one goes in one batch (of at most ``max_batch``).

    The level frame (:mod:`riotlog.train.frames`): ``features`` are the tilted vectors,
    ``rel_heading`` (n_i,) the heading of the attitude that tilted them and
    ``world_heading`` (n_i,) the phone's world heading from a heading source, rad. Window w
    at s gets its inputs turned by ``rel_heading - rel_heading[s]``, its priors by
    ``-world_heading[s]`` and its outputs back by ``world_heading[s]``.

    The covariance, where the model returns ``"pos_var"`` (B, T, 3) (the diagonal variance
    of each window-relative position, m², in the frame of ``"pos"``): each new sample
    ``s + j`` of window w gets its anchor's covariance plus the window's variance at step j
    turned into the world: ``cov[s + j] = cov[s] + R diag(pos_var[j]) R^T``, R the turn by
    ``world_heading[s]`` about z (level frame) or the identity (body frame). The anchor's
    uncertainty is carried, the window's added; the first pose's is 0 (it is given).

    ``truth`` (n_i, 3) a sequence, relative to the first pose: NOT honest. Every window's
    priors are then the true positions relative to the window's first, shifted a step, as
    in training cycle 1 (the windows still chain: each new sample is the model's estimate
    at s plus its output).

    ``members`` True, for a model that returns ``"member_pos"`` (M, B, T, 3) (an
    :class:`~riotlog.train.ensemble.Ensemble`): each result's ``members`` is (M, n_i, 3) m, each
    member's offset from the estimate, carried as the estimate is: a new sample's offset is
    its window anchor's plus the member's output minus the mean, turned into the world. The
    estimate is the members' mean, so the offsets average to 0; a member's offset is where
    its own displacements, fed the ensemble's priors, would have put each sample.
    """
    import torch

    if passes < 1:
        raise ValueError("passes must be at least 1")
    level = rel_heading is not None
    seqs = []
    for i, f in enumerate(features):
        n = f.shape[0]
        padded = f if n >= window else np.concatenate([f, np.repeat(f[-1:], window - n, 0)])
        est = np.zeros((max(n, window), 3), dtype=np.float64)
        s = {"n": n, "est": est, "known": 1, "starts": _starts(n, window, stride),
             "cov": None, "steps": []}
        if members:
            s["members"] = None  # (M, n, 3) once the model says M
        if truth is not None:
            s["truth"] = _pad(truth[i], window)
        if level:
            s["x"] = np.ascontiguousarray(padded)
            s["h"] = _pad(rel_heading[i], window)
            s["psi"] = _pad(world_heading[i], window)
        else:
            s["x"] = norm.apply(torch.from_numpy(np.ascontiguousarray(padded))).numpy()
        seqs.append(s)
    if level:
        def frame(group, starts, x):
            h = np.stack([s["h"][a : a + window] for s, a in zip(group, starts)])  # (b, T)
            x = frames.rotate_z(x, h - h[:, :1]).astype(np.float32)
            return norm.apply(torch.from_numpy(x)).numpy(), np.array(
                [s["psi"][a] for s, a in zip(group, starts)])
    else:
        frame = None
    steps = np.arange(window)
    with torch.no_grad():
        for w in range(max(len(s["starts"]) for s in seqs)):
            active = [s for s in seqs if w < len(s["starts"])]
            for b0 in range(0, len(active), max_batch):
                group = active[b0 : b0 + max_batch]
                _advance(model, group, w, window, steps, passes, device, frame)
    return [Recursed(s["est"][: s["n"]].copy(),
                     None if s["cov"] is None else s["cov"][: s["n"]].copy(),
                     _window_steps(s["steps"], level),
                     None if not members else (np.zeros((0, s["n"], 3)) if s["members"] is None
                                               else s["members"][:, : s["n"]].copy()))
            for s in seqs]


def _window_steps(rows: list[tuple], level: bool) -> WindowSteps:
    """The rows (a, b, disp (3,), var (3,) or None, psi or None) a window as WindowSteps."""
    var = [r[3] for r in rows]
    cov = None
    if rows and var[0] is not None:
        cov = np.zeros((len(rows), 3, 3))
        cov[:, [0, 1, 2], [0, 1, 2]] = np.stack(var)
    return WindowSteps(a=np.array([r[0] for r in rows], dtype=np.int64),
                       b=np.array([r[1] for r in rows], dtype=np.int64),
                       disp=np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 3),
                       cov=cov, psi=np.array([r[4] for r in rows]) if level else None)


def _pad(a: np.ndarray, window: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return a if a.shape[0] >= window else np.concatenate([a, np.repeat(a[-1:], window - a.shape[0], axis=0)])


def _turned_variance(var: np.ndarray, psi: np.ndarray | None) -> np.ndarray:
    """(b, T, 3, 3) m²: the diagonal variances ``var`` (b, T, 3) turned into the world about z
    by ``psi`` (b,) rad, ``R diag(var) R^T`` (as they are where ``psi`` is None)."""
    cov = np.zeros(var.shape + (3,))
    if psi is None:
        cov[..., [0, 1, 2], [0, 1, 2]] = var
        return cov
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]  # (b, 1)
    vx, vy = var[..., 0], var[..., 1]
    cov[..., 0, 0] = c * c * vx + s * s * vy
    cov[..., 1, 1] = s * s * vx + c * c * vy
    cov[..., 0, 1] = cov[..., 1, 0] = c * s * (vx - vy)
    cov[..., 2, 2] = var[..., 2]
    return cov


def _advance(model, group: list[dict], w: int, window: int, steps: np.ndarray, passes: int,
             device: str, frame=None) -> None:
    import torch

    starts = [s["starts"][w] for s in group]
    x = np.stack([s["x"][a : a + window] for s, a in zip(group, starts)])  # (b, T, F)
    psi = None
    if frame is not None:
        x, psi = frame(group, starts, x)  # inputs in each window's frame; its world heading
    anchor = np.stack([s["est"][a] for s, a in zip(group, starts)])  # (b, 3)
    known = np.array([s["known"] - a for s, a in zip(group, starts)])  # (b,) steps known
    prior = np.zeros((len(group), window, 3))
    for i, (s, a) in enumerate(zip(group, starts)):
        k = known[i]
        if k > 1:
            prior[i, 1:k] = s["est"][a : a + k - 1] - anchor[i]
        prior[i, k:] = prior[i, k - 1]  # hold the last known relative position
    if "truth" in group[0]:  # not honest: the true relative positions, shifted a step
        for i, (s, a) in enumerate(zip(group, starts)):
            rel_true = s["truth"][a : a + window] - s["truth"][a]
            prior[i, 1:] = rel_true[:-1]
    given = known if "truth" not in group[0] else np.full_like(known, window)  # priors known
    if psi is not None:
        prior = frames.rotate_z(prior, -psi[:, None])  # world -> the window's frame
    unknown = torch.from_numpy(steps[None, :] >= given[:, None])[:, :, None].to(device)
    xt = torch.from_numpy(x).to(device)
    pt = torch.from_numpy(prior.astype(np.float32)).to(device)
    for _ in range(passes):
        out = model(xt, pt)  # {"pos": (b, T, 3)[, "pos_var": (b, T, 3)][, "member_pos"]}
        shifted = torch.cat([torch.zeros_like(out["pos"][:, :1]), out["pos"][:, :-1]], dim=1)
        pt = torch.where(unknown, shifted, pt)
    local = out["pos"].double().cpu().numpy()  # (b, T, 3) in each window's frame
    rel = local if psi is None else frames.rotate_z(local, psi[:, None])  # -> world
    var = out.get("pos_var")
    if var is not None:
        var = var.double().cpu().numpy()  # (b, T, 3) m², in each window's frame
        world_var = _turned_variance(var, psi)  # (b, T, 3, 3)
    dev = None
    if "members" in group[0] and "member_pos" in out:
        dev = out["member_pos"].double().cpu().numpy() - local  # (M, b, T, 3)
        if psi is not None:
            dev = frames.rotate_z(dev, psi[None, :, None])
    for i, (s, a) in enumerate(zip(group, starts)):
        k = known[i]
        s["est"][a + k : a + window] = anchor[i] + rel[i, k:]
        s["known"] = a + window
        last = min(window, s["n"] - a) - 1  # the step of the window's last new sample
        if var is not None:
            if s["cov"] is None:
                s["cov"] = np.zeros(s["est"].shape + (3,))
            s["cov"][a + k : a + window] = s["cov"][a] + world_var[i, k:]
        s["steps"].append((a, a + last, local[i, last], None if var is None else var[i, last],
                           None if psi is None else float(psi[i])))
        if dev is not None:
            if s["members"] is None:
                s["members"] = np.zeros((dev.shape[0], s["est"].shape[0], 3))
            m = s["members"]
            m[:, a + k : a + window] = m[:, a : a + 1] + dev[:, i, k:]
