"""Recursive inference: a run (or a baseline) estimates whole sequences from their logs.

Honesty. The estimator (:func:`recursive_estimate`, and each baseline) receives the IMU
stream and the ground-truth pose at the first sample only. The rest of the ground truth is
read afterwards, for the ``/est/V/error`` channel alone.

The recursion, for a causal model trained on window-relative positions (see
``docs/models.md``): windows of T samples every S (the run's window and stride) slide over
the sequence. In window w, starting at sample s, the positions of samples already estimated
(from earlier windows) give the priors of their steps, re-referenced to the estimate at s;
the priors of the new steps are filled by ``passes`` refinement passes: run the model, shift
its output by one step into the unknown priors, run again. The new samples' estimates are
the estimate at s plus the model's output. The first window starts at the first pose, at
rest (OxIOD sequences start at rest), with zero priors. Sequences are advanced together,
window w of every sequence in one batch.

The attitude of an estimate is the phone's CoreMotion attitude aligned to the world at the
first pose (:func:`riotlog.baselines.world_attitude`): the models estimate positions only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from riotlog import atomic, baselines, logs, tables
from riotlog.errors import RiotlogError
from riotlog.schemas import channels as ch
from riotlog.schemas import names

#: refinement passes a window: each fills one more step of the unknown priors exactly (for
#: a causal model) and the rest approximately
DEFAULT_PASSES = 3


@dataclass
class SequenceInput:
    """What inference reads from a log. ``gt`` is kept apart: the estimators never get it."""

    seq_id: str
    log: Path
    t_ns: np.ndarray  # (n,)
    gyro: np.ndarray  # (n, 3) rad/s
    accel: np.ndarray  # (n, 3) m/s^2
    mag: np.ndarray  # (n, 3) uT
    attitude: np.ndarray  # (n, 4) CoreMotion (w, x, y, z)
    pos0: np.ndarray  # (3,) ground truth at the first sample (origin if the log has none)
    quat0: np.ndarray  # (4,)
    window: int | None  # the window length the log's sequence was ingested with
    gt: np.ndarray | None = field(default=None, repr=False)  # (n, 3), for the error channel only

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])

    def features(self, features: str) -> np.ndarray:
        """(n, F) float32 model inputs before standardisation, as the windows table holds them."""
        parts = [self.gyro, self.accel, self.mag]
        if features == names.FEATURES_IMU9_ATT:
            parts.append(self.attitude)
        elif features != names.FEATURES_IMU9:
            raise RiotlogError(f"unknown input feature set {features!r}")
        return np.concatenate(parts, axis=1).astype(np.float32)


def read_sequence(log: Path) -> SequenceInput:
    """The IMU stream and the first ground-truth pose of a log (CRCs checked)."""
    contents = logs.read_all(log)
    imu = contents.topic(names.TOPIC_IMU)
    if imu is None or not imu.data:
        raise RiotlogError(f"{log}: no {names.TOPIC_IMU} channel: not a riotlog log?")
    decode = ch.decoder(imu.schema.name, imu.schema.data)
    n = len(imu.data)
    arr = np.empty((n, 13), dtype=np.float32)
    for i, raw in enumerate(imu.data):
        m = decode(raw)
        g, a, b, o = m.angular_velocity, m.linear_acceleration, m.magnetic_field, m.orientation
        arr[i] = (g.x, g.y, g.z, a.x, a.y, a.z, b.x, b.y, b.z, o.w, o.x, o.y, o.z)
    t = np.asarray(imu.log_time, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t, arr = t[order], arr[order]
    meta = next((m.metadata for m in contents.metadata if m.name == names.METADATA_SEQUENCE), {})
    gt_msgs = contents.topic(names.TOPIC_GT_POSE)
    gt = None
    pos0, quat0 = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    if gt_msgs is not None and gt_msgs.data:
        gt_t, gt_pos, gt_quat = logs.decode_poses(gt_msgs)
        if gt_t.shape[0] == n and np.array_equal(np.sort(gt_t), t):
            o = np.argsort(gt_t, kind="stable")
            gt = gt_pos[o]
            pos0, quat0 = gt_pos[o][0].copy(), gt_quat[o][0].copy()
    window = int(meta["window"]) if "window" in meta else None
    return SequenceInput(meta.get("seq_id", log.stem), Path(log), t, arr[:, 0:3], arr[:, 3:6],
                         arr[:, 6:9], arr[:, 9:13].astype(np.float64), pos0, quat0, window, gt)


# --- the recursion ----------------------------------------------------------------------------
def _starts(n: int, window: int, stride: int) -> list[int]:
    """Window starts covering every sample: 0, S, 2S, ... and one ending at the last sample."""
    if n <= window:
        return [0]
    starts = list(range(0, n - window + 1, stride))
    if starts[-1] + window < n:
        starts.append(n - window)
    return starts


def recursive_estimate(model, norm, features: list[np.ndarray], *, window: int, stride: int,
                       passes: int = DEFAULT_PASSES, device: str = "cpu",
                       max_batch: int = 256) -> list[np.ndarray]:
    """Positions relative to the first pose, (n_i, 3) a sequence, from the inputs alone.

    ``features``: (n_i, F) per sequence, not yet standardised. Sequences advance together:
    window w of every sequence that has one goes in one batch (of at most ``max_batch``).
    """
    import torch

    if passes < 1:
        raise ValueError("passes must be at least 1")
    seqs = []
    for f in features:
        n = f.shape[0]
        padded = f if n >= window else np.concatenate([f, np.repeat(f[-1:], window - n, 0)])
        est = np.zeros((max(n, window), 3), dtype=np.float64)
        seqs.append({"x": norm.apply(torch.from_numpy(np.ascontiguousarray(padded))).numpy(),
                     "n": n, "est": est, "known": 1, "starts": _starts(n, window, stride)})
    steps = np.arange(window)
    with torch.no_grad():
        for w in range(max(len(s["starts"]) for s in seqs)):
            active = [s for s in seqs if w < len(s["starts"])]
            for b0 in range(0, len(active), max_batch):
                group = active[b0 : b0 + max_batch]
                _advance(model, group, w, window, steps, passes, device)
    return [s["est"][: s["n"]].copy() for s in seqs]


def _advance(model, group: list[dict], w: int, window: int, steps: np.ndarray, passes: int,
             device: str) -> None:
    import torch

    starts = [s["starts"][w] for s in group]
    x = np.stack([s["x"][a : a + window] for s, a in zip(group, starts)])  # (b, T, F)
    anchor = np.stack([s["est"][a] for s, a in zip(group, starts)])  # (b, 3)
    known = np.array([s["known"] - a for s, a in zip(group, starts)])  # (b,) steps known
    prior = np.zeros((len(group), window, 3))
    for i, (s, a) in enumerate(zip(group, starts)):
        k = known[i]
        if k > 1:
            prior[i, 1:k] = s["est"][a : a + k - 1] - anchor[i]
        prior[i, k:] = prior[i, k - 1]  # hold the last known relative position
    unknown = torch.from_numpy(steps[None, :] >= known[:, None])[:, :, None].to(device)
    xt = torch.from_numpy(x).to(device)
    pt = torch.from_numpy(prior.astype(np.float32)).to(device)
    for _ in range(passes):
        out = model(xt, pt)["pos"]  # (b, T, 3)
        shifted = torch.cat([torch.zeros_like(out[:, :1]), out[:, :-1]], dim=1)
        pt = torch.where(unknown, shifted, pt)
    rel = out.double().cpu().numpy()
    for i, (s, a) in enumerate(zip(group, starts)):
        k = known[i]
        s["est"][a + k : a + window] = anchor[i] + rel[i, k:]
        s["known"] = a + window


# --- the command --------------------------------------------------------------------------------
@dataclass
class InferReport:
    version: str
    sequences: list[str]
    logs: list[Path]
    windows: int
    seconds: float


def _lake_logs(lake: Path, split: str | None, part: str) -> list[Path]:
    seqs = tables.read_sequences(lake).to_pylist()
    if not seqs:
        raise RiotlogError(f"{lake}: no lake here (no tables/sequences.parquet); run riotlog ingest")
    if split is not None:
        from riotlog import splits

        labels, _ = splits.load_split(lake, split)
        ids = set(labels.filter(pa.compute.equal(labels["split"], part))["seq_id"].to_pylist())
        if not ids:
            raise RiotlogError(f"split {split} of {lake}: no window is labelled {part!r}")
        seqs = [r for r in seqs if r["seq_id"] in ids]
    return [lake / r["log_path"] for r in seqs]


def estimates_path(lake: Path, version: str, seq_id: str) -> Path:
    return tables.tables_dir(lake) / names.TABLE_ESTIMATES / version / f"{seq_id}.parquet"


def infer(run: str, lake: Path, *, split: str | None = None, part: str = names.SPLIT_TEST,
          log_paths: list[Path] | None = None, passes: int = DEFAULT_PASSES,
          device: str = "cpu", log=print) -> InferReport:
    """Estimate the sequences of ``split``'s ``part`` (or the given logs) with ``run``.

    ``run`` is a run's version under LAKE/runs/ or a baseline (stationary, strapdown, pdr).
    Every input is read and checked before any log is touched: on an error no log changes.
    """
    lake = Path(lake)
    t0 = time.perf_counter()
    paths = [Path(p) for p in log_paths] if log_paths else _lake_logs(lake, split, part)
    inputs = [read_sequence(p) for p in paths]
    if run in baselines.BASELINES:
        fn = baselines.BASELINES[run]
        results = [fn(s.t_ns, s.gyro, s.accel, s.mag, s.attitude, s.pos0, s.quat0)
                   for s in inputs]
        windows = 0
        info = {"method": run, "kind": "baseline"}
    else:
        from riotlog.train.runs import load_run

        model, run_info, norm = load_run(lake, run, device=device)
        window = int(run_info["window"])
        stride = int(run_info.get("stride") or window // 2)
        features = run_info.get("features", names.FEATURES_IMU9)
        for s in inputs:
            if s.window is not None and s.window != window:
                raise RiotlogError(f"{s.log}: ingested with windows of {s.window} samples, but "
                                   f"run {run} was trained on windows of {window}")
        rel = recursive_estimate(model, norm, [s.features(features) for s in inputs],
                                 window=window, stride=stride, passes=passes, device=device)
        results = [(s.pos0[None, :] + r, baselines.world_attitude(s.attitude, s.quat0))
                   for s, r in zip(inputs, rel)]
        windows = sum(len(_starts(s.n, window, stride)) for s in inputs)
        info = {"method": run, "kind": "run", "model": str(run_info.get("model")),
                "split": str(run_info.get("split")), "passes": str(passes)}
    for s, (pos, quat) in zip(inputs, results):
        logs.write_estimates(logs.read_all(s.log), run, s.t_ns, pos, quat, info, gt=s.gt)
        _write_estimates_table(lake, run, s, pos, quat)
        if log:
            log(f"{s.seq_id}: {s.n:,} samples -> {s.log}")
    return InferReport(run, [s.seq_id for s in inputs], paths, windows, time.perf_counter() - t0)


def _write_estimates_table(lake: Path, version: str, s: SequenceInput, pos: np.ndarray,
                           quat: np.ndarray) -> None:
    import io

    import pyarrow.parquet as pq

    cols = {"seq_id": pa.array([s.seq_id] * s.n, pa.string()),
            "sample": np.arange(s.n, dtype=np.int32), "t_ns": s.t_ns}
    for i, c in enumerate("xyz"):
        cols[f"pos_{c}"] = pos[:, i]
    for i, c in enumerate("wxyz"):
        cols[f"quat_{c}"] = quat[:, i]
    buf = io.BytesIO()
    pq.write_table(pa.table(cols), buf)
    atomic.write_bytes(estimates_path(lake, version, s.seq_id), buf.getvalue())


def windows_per_second(report: InferReport) -> float:
    return report.windows / report.seconds if report.seconds > 0 else math.nan
