"""``riotlog infer``: an estimator over a lake's logs, its estimates written back.

Honesty. :func:`read_sequence` reads a log's IMU stream and its ground-truth pose at the
first sample into a :class:`~riotlog.odometry.estimator.SequenceInput`; the rest of the
ground truth is returned apart and goes to the ``/est/V/error`` channel only, after
estimation. An estimator (a baseline, or a trained run from :mod:`riotlog.train`) is given
the inputs and nothing else.

Every input is read and checked before any log is touched: on an error no log changes. An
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
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riotlog import geometry
from riotlog.errors import RiotlogError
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
    sequences: list[str]
    logs: list[Path]
    windows: int
    seconds: float


def lake_logs(lake: Path, split: str | None, part: str) -> list[Path]:
    """The logs of the lake's sequences, or of those with windows labelled ``part`` in ``split``."""
    seqs = tables.read_sequences(lake).to_pylist()
    if not seqs:
        raise RiotlogError(f"{lake}: no lake here (no tables/sequences.parquet); run riotlog ingest")
    if split is not None:
        ids = splits.part_windows(lake, split, part)
        seqs = [r for r in seqs if r["seq_id"] in ids]
    return [lake / r["log_path"] for r in seqs]


def infer(estimator: Estimator, lake: Path, *, split: str | None = None,
          part: str = names.SPLIT_TEST, log_paths: list[Path] | None = None,
          truth_priors: bool = False, wait: bool = True, log=print) -> InferReport:
    """Estimate the sequences of ``split``'s ``part`` (or the given logs) with ``estimator``
    and write its version into each log and the estimates table.

    ``truth_priors`` (not honest, never the default): feed a :class:`TruthPriorsEstimator`
    the ground truth after t0 as its position priors; the version written is the
    estimator's with ``names.TRUTH_PRIORS_SUFFIX`` and its record says what it used.
    ``wait=False``: fail at once, writing nothing, if another writer holds the lake's lock.
    """
    lake = Path(lake)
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
