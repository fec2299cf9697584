"""``riotlog infer``: an estimator over a lake's logs, its estimates written back.

Honesty. :func:`read_sequence` reads a log's IMU stream and its ground-truth pose at the
first sample into a :class:`~riotlog.odometry.estimator.SequenceInput`; the rest of the
ground truth is returned apart and goes to the ``/est/V/error`` channel only, after
estimation. An estimator (a baseline, or a trained run from :mod:`riotlog.train`) is given
the inputs and nothing else.

Every input is read and checked before any log is touched: on an error no log changes (in
one process; spread over workers, each log is checked before it is touched: see below). An
estimate's covariance (``Estimate.cov``) is checked too (shape, finite, no negative variance)
and written with its poses (:func:`riotlog.lake.estimates.write`).
The estimates are written under the lake's lock (:mod:`riotlog.lake.lock`): two ``infer``
runs of one lake estimate at the same time and write one after the other, each log read
again under the lock, so neither loses the other's version. The writer first finishes what
a killed run left half done (:func:`riotlog.lake.estimates.repair`) and says so.

Devices without CoreMotion (the nexus 5: its /imu messages have no orientation) get the
attitude :func:`riotlog.geometry.derived_attitude` makes from their accelerometer and gyro,
the same the windows table holds for them; ``SequenceInput.attitude_source`` says so. Where
the ground truth starts late (a Tango drop-out), the first pose is the first one there is.

Spread (``jobs`` > 1, or ``ray``): one task a log through :func:`riotlog.engine.run`. The
estimator goes to the workers as an :class:`EstimatorSpec` and is built there; each task
reads its log, checks it with the estimator, estimates it and writes it (journalled, as
here), and sends back a small :class:`Estimated`. The driver holds the lake's lock (on an
object-store lake its lease) while the tasks run, repairs first as here, and reports each
sequence as it finishes; a sequence that fails is reported as failed (``InferReport.failed``)
and the others go on. On an ``s3://`` lake (``lake_url``) each task works in a stage of its
own (:func:`riotlog.stage.task_stage`): its log and the run's folder pulled, what it commits
published at once. ``truth_priors`` (not honest) runs here only.
"""

from __future__ import annotations

import os
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from riotlog import engine, geometry, stage, store
from riotlog.errors import RiotlogError, one_line
from riotlog.lake import channels as enc
from riotlog.lake import estimates, lock, logs, splits, tables
from riotlog.odometry.estimator import Estimator, SequenceInput, TruthPriorsEstimator
from riotlog.schemas import names


def read_sequence(log: Path) -> tuple[SequenceInput, np.ndarray | None]:
    """A log's IMU stream and first ground-truth pose, and apart from them its whole ground
    truth (n, 3) for the error channel (None if the log has none); CRCs checked."""
    bulk = logs.open_bulk(log)
    channels = bulk.topics_messages([names.TOPIC_IMU, names.TOPIC_GT_POSE])  # chunks read once
    got = channels.get(names.TOPIC_IMU)
    if got is None or not len(got[0]):
        raise RiotlogError(f"{log}: no {names.TOPIC_IMU} channel: not a riotlog log?")
    imu_msgs, imu_schema = got
    imu = enc.decode_imu(imu_msgs, imu_schema, log)
    n = len(imu_msgs)
    has_orientation = bool(imu["has_orientation"][0])
    t = imu_msgs.log_time
    order = np.argsort(t, kind="stable")
    t = t[order]
    gyro, accel, mag = imu["gyro"][order], imu["accel"][order], imu["mag"][order]
    attitude = imu["attitude"][order].astype(np.float64)
    source = names.ATTITUDE_COREMOTION
    if not has_orientation:
        attitude = geometry.derived_attitude(t, gyro, accel).astype(np.float32).astype(np.float64)
        source = names.ATTITUDE_DERIVED
    meta = bulk.metadata_dict(names.METADATA_SEQUENCE)
    gt_got = channels.get(names.TOPIC_GT_POSE)
    poses = None if gt_got is None else logs.read_poses(bulk, names.TOPIC_GT_POSE, gt_got)
    gt = None
    pos0, quat0 = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    if poses is not None and poses[0].shape[0]:
        gt_t, gt_pos, gt_quat = poses
        o = np.argsort(gt_t, kind="stable")
        gt_t, gt_pos, gt_quat = gt_t[o], gt_pos[o], gt_quat[o]
        at = _subset(gt_t, t) if 0 < gt_t.shape[0] < n else None
        if gt_t.shape[0] == n and np.array_equal(gt_t, t):
            gt = gt_pos
            pos0, quat0 = gt_pos[0].copy(), gt_quat[0].copy()
        elif at is not None:
            # ground truth on some samples only (Tango drop-outs): NaN elsewhere
            gt = np.full((n, 3), np.nan)
            gt[at] = gt_pos
            pos0, quat0 = gt_pos[0].copy(), gt_quat[0].copy()
    window = int(meta["window"]) if "window" in meta else None
    return SequenceInput(meta.get("seq_id", log.stem), Path(log), t, gyro, accel, mag,
                         attitude, pos0, quat0, window,
                         attitude_source=source), gt


def _subset(t_gt: np.ndarray, t: np.ndarray) -> np.ndarray | None:
    """Indices into ``t`` (sorted) of the times ``t_gt`` (sorted), one sample each, or None
    if some ground-truth time is not a sample time."""
    at = np.searchsorted(t, t_gt)
    ok = (at < t.shape[0]) & (t[np.minimum(at, t.shape[0] - 1)] == t_gt)
    if not ok.all():
        return None
    # equal times (IMU rows with one time stamp): give each pose the next free sample
    rank = np.arange(t_gt.shape[0]) - np.searchsorted(t_gt, t_gt)
    return at + rank


@dataclass
class InferReport:
    version: str
    sequences: list[str]  #: those estimated and written
    logs: list[Path]  #: the logs asked for
    windows: int
    seconds: float
    #: one line a log whose task failed (spread only: here, any error stops before a write)
    failed: list[str] = field(default_factory=list)


@runtime_checkable
class EstimatorSpec(Protocol):
    """A picklable recipe of an estimator: what a worker builds its own from."""

    def build(self, lake: Path) -> Estimator:
        """The estimator, read from the lake folder ``lake`` (a run's files)."""

    def lake_prefixes(self, lake: Path) -> list[str]:
        """The lake's folders the estimator reads (``runs/<version>/``), as keys' prefixes."""


@dataclass(frozen=True)
class Estimated:
    """What a task sends back of its log: small, whatever the log's size."""

    seq_id: str
    samples: int
    windows: int
    stats: dict[str, int]  #: the task's object-store requests and bytes (riotlog.store)
    pid: int  #: the process it ran in (its requests are counted there already if ours)


def lake_logs(lake: Path, split: str | None, part: str) -> list[Path]:
    """The logs of the lake's sequences, or of those with windows labelled ``part`` in ``split``."""
    seqs = tables.read_sequences(lake).to_pylist()
    if not seqs:
        raise RiotlogError(f"{lake}: no lake here (no tables/sequences.parquet); run riotlog ingest")
    if split is not None:
        ids = splits.part_windows(lake, split, part)
        seqs = [r for r in seqs if r["seq_id"] in ids]
    return [lake / r["log_path"] for r in seqs]


def infer(estimator: Estimator | EstimatorSpec, lake: Path, *, split: str | None = None,
          part: str = names.SPLIT_TEST, log_paths: list[Path] | None = None,
          truth_priors: bool = False, wait: bool = True, log=print, ray: str | None = None,
          jobs: int = 1, lake_url: str | None = None) -> InferReport:
    """Estimate the sequences of ``split``'s ``part`` (or the given logs) with ``estimator``
    and write its version into each log and the estimates table.

    ``truth_priors`` (not honest, never the default): feed a :class:`TruthPriorsEstimator`
    the ground truth after t0 as its position priors; the version written is the
    estimator's with ``names.TRUTH_PRIORS_SUFFIX`` and its record says what it used.
    ``wait=False``: fail at once, writing nothing, if another writer holds the lake's lock.
    ``ray`` or ``jobs`` > 1: one task a log (the module docstring); ``estimator`` must then
    be an :class:`EstimatorSpec`; ``lake_url``: the ``s3://`` lake ``lake`` is the stage of.
    """
    lake = Path(lake)
    if ray is None and jobs == 1:
        est = estimator.build(lake) if isinstance(estimator, EstimatorSpec) else estimator
        return _infer_here(est, lake, split, part, log_paths, truth_priors, wait, log)
    if truth_priors:
        raise RiotlogError(f"--priors {names.PRIORS_TRUTH} (not honest) runs in one process: "
                           "not with --ray or --jobs")
    if not isinstance(estimator, EstimatorSpec):
        raise RiotlogError(f"{estimator.version}: --ray and --jobs build the estimator in each "
                           "worker, from a name; this one has none")
    return _infer_spread(estimator, lake, split, part, log_paths, wait, log, ray, jobs, lake_url)


def _infer_here(estimator: Estimator, lake: Path, split: str | None, part: str,
                log_paths: list[Path] | None, truth_priors: bool, wait: bool,
                log) -> InferReport:
    t0 = time.perf_counter()
    paths = [Path(p) for p in log_paths] if log_paths else lake_logs(lake, split, part)
    read = [read_sequence(p) for p in paths]
    inputs = [s for s, _ in read]
    estimator.check(inputs)
    version = estimator.version
    if truth_priors:
        if not isinstance(estimator, TruthPriorsEstimator):
            raise RiotlogError(f"{estimator.version}: --priors {names.PRIORS_TRUTH} is for trained "
                               "runs (a window's position priors); this estimator has none")
        lacking = [s.log for s, (_, gt) in zip(inputs, read) if gt is None]
        if lacking:
            raise RiotlogError(f"{lacking[0]}: no ground truth to take the priors from")
        results = estimator.estimate_with_truth(inputs, [gt for _, gt in read])
        version += names.TRUTH_PRIORS_SUFFIX
        info = {**estimator.info(), "method": version, "priors": names.PRIORS_TRUTH,
                "ground_truth_after_t0": "yes: the position priors of every window (not honest)"}
    else:
        results = estimator.estimate(inputs)
        info = estimator.info()  # after estimating: it may say what the estimation found
    for s, e in zip(inputs, results):  # an estimator's bad covariance, before any write
        estimates.check_covariance(f"{s.log}: {version}", s.n, e.cov)
    with lock.lake_locked(lake, f"riotlog infer {version}", wait=wait):
        for line in estimates.repair(lake):
            if log:
                log(line)
        for s in inputs:  # every chunk of every log CRC-checked before any log is touched
            logs.check_log(s.log)
        for s, (_, gt), e in zip(inputs, read, results):
            estimates.write(lake, s.log, s.seq_id, version, s.t_ns, e.pos, e.quat,
                            {**info, **e.info}, gt=gt, cov=e.cov)
            if log:
                log(f"{s.seq_id}: {s.n:,} samples -> {s.log}")
    return InferReport(version, [s.seq_id for s in inputs], paths,
                       estimator.windows(inputs), time.perf_counter() - t0)


def _infer_spread(spec: EstimatorSpec, lake: Path, split: str | None, part: str,
                  log_paths: list[Path] | None, wait: bool, log, ray: str | None, jobs: int,
                  lake_url: str | None) -> InferReport:
    t0 = time.perf_counter()
    paths = [Path(p) for p in log_paths] if log_paths else lake_logs(lake, split, part)
    version = spec.build(lake).version  # an unknown run: one error here, not one a task
    prefixes = spec.lake_prefixes(lake) if lake_url else []
    known = {(lake / r["log_path"]).resolve(): r["seq_id"]
             for r in tables.read_sequences(lake).to_pylist()}
    calls = [(spec, os.path.abspath(lake), _log_key(lake, p, lake_url), version,
              known.get(p.resolve(), p.stem), lake_url, prefixes) for p in paths]
    done: dict[int, Estimated] = {}
    failed: dict[int, str] = {}

    def finished(i: int, result: Estimated | None, error: BaseException | None) -> None:
        if error is not None:
            failed[i] = one_line(error)
            if log:
                log(f"{calls[i][4]}: failed (the error at the end)")
            return
        assert result is not None
        if result.pid != os.getpid():  # counted in another process
            store.add_stats(result.stats)
        done[i] = result
        if log:
            log(f"{result.seq_id}: {result.samples:,} samples -> {paths[i]}")

    with lock.lake_locked(lake, f"riotlog infer {version}", wait=wait):
        for line in estimates.repair(lake):
            if log:
                log(line)
        engine.run(_infer_task, calls, finished, jobs=jobs, ray=ray)
    ok = [done[i] for i in sorted(done)]
    return InferReport(version, [r.seq_id for r in ok], paths, sum(r.windows for r in ok),
                       time.perf_counter() - t0, [failed[i] for i in sorted(failed)])


def _log_key(lake: Path, log: Path, lake_url: str | None) -> str:
    """Where a task finds the log: its key in the lake (an object-store lake's task stage
    holds nothing else), else its path."""
    try:
        return Path(os.path.abspath(log)).relative_to(os.path.abspath(lake)).as_posix()
    except ValueError:
        if lake_url:
            raise RiotlogError(f"{log}: not a log of the lake {lake_url}") from None
        return os.path.abspath(log)  # a worker's working folder is not ours


def _infer_task(spec: EstimatorSpec, lake: str, key: str, version: str, seq_id: str,
                lake_url: str | None, prefixes: list[str]) -> Estimated:
    """One log, in a worker: read, checked, estimated, written (see :func:`_infer_here`)."""
    before = store.stats()
    where = (stage.task_stage(lake_url, keys=[key], prefixes=prefixes,
                              know=estimates.written_keys(version, seq_id))
             if lake_url else nullcontext(Path(lake)))
    with where as here:
        try:
            est = spec.build(Path(here))
            s, gt = read_sequence(Path(here) / key)
            if s.seq_id != seq_id and lake_url:  # the log names another sequence
                stage_of = stage.active(here)
                if stage_of is not None:
                    stage_of.know(estimates.written_keys(version, s.seq_id))
            est.check([s])
            (e,) = est.estimate([s])
            estimates.check_covariance(f"{s.log}: {est.version}", s.n, e.cov)
            logs.check_log(s.log)
            estimates.write(Path(here), s.log, s.seq_id, est.version, s.t_ns, e.pos, e.quat,
                            {**est.info(), **e.info}, gt=gt, cov=e.cov)
            windows = est.windows([s])
        except (RiotlogError, OSError) as err:
            if not lake_url:
                raise
            # a task's folder means nothing to the user: the error names the object
            raise RiotlogError(stage.shown(one_line(err))) from None
    return Estimated(s.seq_id, s.n, windows, store.since(before), os.getpid())
