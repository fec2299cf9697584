"""Evaluation: every estimate version in a lake's logs against the logs' ground truth.

For each sequence of the lake (or each with windows labelled ``part`` in a split), the
sequence's log is read whole: its ground truth ``/gt/pose``, the quality flags of ``/imu``
and each version's ``/est/V/pose``. An estimate is matched to the ground truth sample by
sample on its timestamps (an estimate may cover part of the sequence, e.g. from the end of
its first window; every estimate time must be a ground-truth time). A version with a
``/est/V/covariance`` channel also gets its 2-sigma coverage and x-y sigma
(``cover_2sigma``, ``sigma_xy_m``; NaN, shown blank, for the others). The metrics are
:func:`riotlog.eval.metrics.evaluate_sequence` on the matched samples: x-y plane, the ground
truth first repaired by :func:`riotlog.eval.metrics.repair_jumps` with the ``/imu`` flags (the
log keeps the original). Weighted means over sequences weigh each by its number of
samples, as the RIOT paper's "sequence length weighted" means.

The output folder (default ``LAKE/reports/eval-<name or UTC time>/``) gets
``metrics.parquet`` (one row a sequence and version: :data:`EVAL_SCHEMA`), plots
(:mod:`riotlog.eval.report`) and ``report.md``, written last: a folder with a ``report.md`` is
complete (an earlier run's ``report.md`` is removed first, so a run killed half way leaves
no report that disagrees with its tables). Files are replaced atomically; files of an
earlier run that this one does not write (the plots of sequences no longer evaluated) are
left as they are.

The stationary baseline (version ``names.VERSION_STATIONARY``) is shown whenever a log
has it, asked for or not: in a 3 x 5.5 m room it is the floor every model must beat.

Spread (``jobs`` > 1, or ``ray``): one task a sequence through :func:`riotlog.engine.run`
(:func:`evaluate_logs`), each reading its log (on an ``s3://`` lake, in a stage of its own
that pulls that log only) and sending back the versions the log holds and its
:class:`SequenceEval`; the driver resolves the versions from those, evaluates again the rare
log whose own versions were not the ones chosen, and writes the tables, plots and report
as above. The first log in table order that fails fails the evaluation, as here.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from contextlib import nullcontext
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa

from riotlog import atomic, engine, stage, store
from riotlog.lake import logs
from riotlog.eval import metrics, report
from riotlog.lake import lock, splits, tables
from riotlog.errors import RiotlogError, one_line
from riotlog.mcap.bulkread import Layout
from riotlog.schemas import names
from riotlog.schemas.tables import EVAL_SCHEMA
from riotlog.eval.results import (WEIGHTED_FIELDS, truth_prior_versions, EvalResult, SequenceEval,
                                  SequenceInfo, Trajectory)

# --- what is evaluated ------------------------------------------------------------------------
# --- choosing sequences and versions --------------------------------------------------------------
def select_sequences(lake: Path, split: str | None = None,
                     part: str = names.SPLIT_TEST) -> list[SequenceInfo]:
    """The lake's sequences, or those with at least one window labelled ``part`` in ``split``
    (the whole sequence is evaluated all the same: recursive inference runs over whole
    sequences)."""
    lake = Path(lake)
    seqs = tables.read_sequences(lake)
    if seqs.num_rows == 0:
        raise RiotlogError(f"{lake}: no sequences ({tables.sequences_path(lake)} is missing or "
                           "empty; run riotlog ingest first)")
    in_part: dict[str, int] | None = None
    if split is not None:
        in_part = splits.part_windows(lake, split, part, known=seqs["seq_id"].to_pylist())
    out = []
    for r in seqs.to_pylist():
        if in_part is not None and r["seq_id"] not in in_part:
            continue
        out.append(SequenceInfo(r["seq_id"], r["user"], r["attachment"], r["activity"],
                                r["device"], lake / r["log_path"], int(r.get("n_windows") or 0),
                                None if in_part is None else in_part[r["seq_id"]],
                                r.get("gt_source") or names.GT_VICON))
    return out


def resolve_versions(seqs: list[SequenceInfo], versions: list[str] | None, *,
                     add_stationary: bool = True, present: dict[str, list[str]] | None = None
                     ) -> tuple[list[str], dict[str, list[str]]]:
    """(versions in report order, seq_id -> the versions its log has).

    ``versions`` None: every version any log has. Asked-for versions must be in every log:
    one missing is a RiotlogError naming the log and the versions it has. The stationary
    baseline is put first wherever any log has it (``add_stationary``). ``present``: the
    versions of each log where they are known already (read by the tasks that hold them).
    """
    if present is None:
        present = {s.seq_id: logs.log_versions(s.log) for s in seqs}
    found = sorted({v for vs in present.values() for v in vs})
    if versions is None:
        chosen = found
        if not chosen:
            raise RiotlogError(f"no estimate versions (/est/<version>/pose) in the "
                               f"{len(seqs)} logs evaluated (first: {seqs[0].log}); "
                               "write estimates into the logs first")
    else:
        chosen = list(dict.fromkeys(versions))
        if not chosen:
            raise RiotlogError("no versions asked for")
        for v in chosen:
            lacking = [s for s in seqs if v not in present[s.seq_id]]
            if lacking:
                s = lacking[0]
                has = ", ".join(present[s.seq_id]) or "none"
                more = f" (and {len(lacking) - 1} more of the {len(seqs)} logs lack it)" \
                    if len(lacking) > 1 else ""
                raise RiotlogError(f"{s.log}: no estimate version {v!r} "
                                   f"({names.topic_est_pose(v)}); the log has versions: "
                                   f"{has}{more}")
    st = names.VERSION_STATIONARY
    if add_stationary and st in found and st not in chosen:
        chosen = [st, *chosen]
    if st in chosen:
        chosen = [st, *(v for v in chosen if v != st)]
    return chosen, present


# --- one log -----------------------------------------------------------------------------------
def imu_flags(log: logs.BulkLog, t_gt: np.ndarray) -> tuple[np.ndarray, str | None]:
    """(n,) FLAG_* bits of the ground-truth samples ``t_gt`` from a log's /imu; zeros and a
    note without it (``riotlog export --repaired`` repairs as the metrics do)."""
    return _imu_flags(log, log.topics_messages([names.TOPIC_IMU]).get(names.TOPIC_IMU), t_gt)


def _imu_flags(log: logs.BulkLog, got, t_gt: np.ndarray) -> tuple[np.ndarray, str | None]:
    """(n,) FLAG_* bits of the ground-truth samples from /imu (``got``: its messages and schema,
    or None); zeros and a note without it."""
    flags = np.zeros(t_gt.shape[0], dtype=np.int64)
    if got is None or not len(got[0]):
        return flags, (f"no {names.TOPIC_IMU} channel: the ground truth was repaired "
                       "from its positions alone (no quality flags)")
    msgs, schema = got
    f = Layout.of_schema(schema, ["flags"]).decode(msgs, path=log.path)["flags"]
    t = msgs.log_time
    if t.shape == t_gt.shape and np.array_equal(t, t_gt):
        return f, None
    order = np.argsort(t, kind="stable")
    t, f = t[order], f[order]
    idx = np.clip(np.searchsorted(t, t_gt), 0, max(t.shape[0] - 1, 0))
    hit = t[idx] == t_gt
    flags[hit] = f[idx[hit]]
    return flags, None


def _no_metrics(seq_id: str, version: str, t_ns: np.ndarray) -> metrics.SequenceMetrics:
    nan = float("nan")
    dur = float(t_ns[-1] - t_ns[0]) / names.NS_PER_S if t_ns.size else 0.0
    return metrics.SequenceMetrics(seq_id, version, int(t_ns.shape[0]), dur, nan, nan, nan, nan,
                                   nan, nan, nan, 0)


def _match(log: Path, version: str, t_est: np.ndarray, t_gt: np.ndarray) -> np.ndarray:
    """Indices into the ground truth of each estimate time; every one must be there."""
    idx = np.clip(np.searchsorted(t_gt, t_est), 0, max(t_gt.shape[0] - 1, 0))
    ok = t_gt[idx] == t_est if t_gt.size else np.zeros(t_est.shape, dtype=bool)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise RiotlogError(f"{log}: {names.topic_est_pose(version)}: {int((~ok).sum())} of "
                           f"{t_est.shape[0]} estimate times are not ground-truth sample times "
                           f"(first: {int(t_est[k])} ns); estimates must be on the log's clock")
    return idx


def evaluate_log(seq: SequenceInfo, versions: list[str]) -> SequenceEval:
    """Metrics of each of ``versions`` in ``seq``'s log; a version the log lacks, or a log
    without ground truth, gives a row of NaNs and a note."""
    contents = logs.open_bulk(seq.log)
    channels = contents.topics_messages(  # the chunks they share are read once
        [names.TOPIC_IMU, names.TOPIC_GT_POSE, *(names.topic_est_pose(v) for v in versions),
         *(names.topic_est_covariance(v) for v in versions)])
    info: dict[str, dict[str, str]] = {}
    for m in contents.metadata:
        if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") in versions:
            info[m.metadata["version"]] = {k: v for k, v in m.metadata.items() if k != "version"}
    est: dict[str, Trajectory] = {}
    est_quat: dict[str, np.ndarray] = {}
    est_cov: dict[str, np.ndarray] = {}  # the versions with a covariance
    for v in versions:
        mine = (names.topic_est_pose(v), names.topic_est_covariance(v))
        c = logs.read_estimate(contents, v, {t: channels[t] for t in mine if t in channels})
        if c is not None:
            t, pos, quat, cov = c
            order = np.argsort(t, kind="stable")
            est[v] = Trajectory(t[order], pos[order])
            est_quat[v] = quat[order]
            if cov is not None:
                est_cov[v] = cov[order]
    result = SequenceEval(seq, None, est, {}, [], estimate_info=info)
    gt_poses = (logs.read_poses(contents, names.TOPIC_GT_POSE, channels[names.TOPIC_GT_POSE])
                if names.TOPIC_GT_POSE in channels else None)
    if gt_poses is None or not gt_poses[0].shape[0]:
        result.notes.append(f"no ground truth ({names.TOPIC_GT_POSE}) in the log: no metrics")
        for v in versions:
            t = est[v].t_ns if v in est else np.zeros(0, dtype=np.int64)
            result.metrics.append(_no_metrics(seq.seq_id, v, t))
            result.row_notes[v] = "no ground truth"
        return result
    t_gt, gt_raw, gt_quat = gt_poses
    order = np.argsort(t_gt, kind="stable")
    t_gt, gt_raw, gt_quat = t_gt[order], gt_raw[order], gt_quat[order]
    flags, note = _imu_flags(contents, channels.get(names.TOPIC_IMU), t_gt)
    if note:
        result.notes.append(note)
    track = metrics.repair_jumps(gt_raw, flags)
    result.gt = Trajectory(t_gt, track.pos)
    for v in versions:
        if v not in est:
            result.metrics.append(_no_metrics(seq.seq_id, v, np.zeros(0, dtype=np.int64)))
            result.row_notes[v] = f"no {names.topic_est_pose(v)} in the log"
            result.notes.append(f"version {v!r} is not in this log")
            continue
        e = est[v]
        if t_gt.shape[0] < e.t_ns.shape[0]:  # ground truth on some samples only (Tango drop-outs)
            keep = np.isin(e.t_ns, t_gt)
            e = est[v] = Trajectory(e.t_ns[keep], e.pos[keep])  # plots and errors alike
            est_quat[v] = est_quat[v][keep]
            if v in est_cov:
                est_cov[v] = est_cov[v][keep]
        idx = _match(seq.log, v, e.t_ns, t_gt)
        full = idx.shape[0] == t_gt.shape[0]
        g, f = (gt_raw, flags) if full else (gt_raw[idx], flags[idx])
        result.metrics.append(metrics.evaluate_sequence(seq.seq_id, v, e.t_ns, e.pos, g, f,
                                                        est_quat[v], gt_quat[idx],
                                                        est_cov.get(v)))
        result.heading_errors[v] = metrics.heading_errors(est_quat[v], gt_quat[idx])
        repaired = track.pos if full else metrics.repair_jumps(g, f).pos
        result.errors[v] = metrics.position_errors(e.pos, repaired)
        if not full:
            result.notes.append(f"{v}: estimates for {idx.shape[0]} of the {t_gt.shape[0]} "
                                "samples; its metrics cover those only")
    return result


# --- one log a task ------------------------------------------------------------------------------
@dataclasses.dataclass
class LogEval:
    """What a task sends back of one log: the versions it holds, the versions it evaluated
    (None: it could not choose them alone) and their :class:`SequenceEval`."""

    present: list[str]
    versions: list[str] | None
    ev: SequenceEval | None
    stats: dict[str, int]  #: the task's object-store requests and bytes (riotlog.store)
    pid: int  #: the process it ran in


def _own_versions(seq: SequenceInfo, present: list[str],
                  versions: list[str] | None) -> list[str] | None:
    """The versions :func:`resolve_versions` would choose were this log the lake's only one
    (None where it would refuse): the lake's choice wherever the logs agree."""
    try:
        return resolve_versions([seq], versions, present={seq.seq_id: present})[0]
    except RiotlogError:
        return None


def _eval_task(seq: SequenceInfo, key: str, versions: list[str] | None, resolve: bool,
               lake_url: str | None) -> LogEval:
    """``evaluate_log`` of one sequence in a worker: of ``versions``, or (``resolve``) of
    those its own log makes :func:`resolve_versions` choose."""
    before = store.stats()
    where = stage.task_stage(lake_url, keys=[key]) if lake_url else nullcontext(None)
    with where as here:
        # the log's absolute path here (a worker's working folder is not ours), or in its stage
        mine = dataclasses.replace(seq, log=Path(key) if here is None else Path(here) / key)
        try:
            present = logs.log_versions(mine.log)
            chosen = _own_versions(mine, present, versions) if resolve else versions
            ev = None if chosen is None else evaluate_log(mine, chosen)
        except (RiotlogError, OSError) as err:
            if here is None:
                raise
            raise RiotlogError(stage.shown(one_line(err))) from None
    if ev is not None:
        ev.seq = seq  # the driver's path, not the task's folder
    return LogEval(present, chosen, ev, store.since(before), os.getpid())


def evaluate_logs(seqs: list[SequenceInfo], versions: list[list[str] | None], *,
                  lake: Path, resolve: bool = False, ray: str | None = None, jobs: int = 1,
                  lake_url: str | None = None,
                  progress: Callable[[int, int], None] | None = None) -> list[LogEval]:
    """:func:`evaluate_log` of each ``seqs[i]`` with ``versions[i]``, one task a sequence
    (see the module docstring); ``resolve``: see :func:`_eval_task`. In order; the first
    sequence that failed raises its error once all are done."""
    base = os.path.abspath(lake)
    calls = []
    for seq, vs in zip(seqs, versions):
        log = os.path.abspath(seq.log)
        try:
            key = Path(log).relative_to(base).as_posix() if lake_url else log
        except ValueError:
            raise RiotlogError(f"{seq.log}: not a log of the lake {lake_url}") from None
        calls.append((seq, key, vs, resolve, lake_url))
    got: dict[int, LogEval] = {}
    errors: dict[int, BaseException] = {}

    def finished(i: int, result: LogEval | None, error: BaseException | None) -> None:
        if error is not None:
            errors[i] = error
        else:
            assert result is not None
            if result.pid != os.getpid():  # counted in another process
                store.add_stats(result.stats)
            got[i] = result
        if progress:
            progress(len(got) + len(errors), len(calls))

    engine.run(_eval_task, calls, finished, jobs=jobs, ray=ray)
    if errors:
        raise errors[min(errors)]
    return [got[i] for i in range(len(calls))]


# --- the whole evaluation -----------------------------------------------------------------------
def weighted(ms: list[metrics.SequenceMetrics], versions: list[str]) -> dict[str, dict[str, float]]:
    return {v: {f: metrics.weighted_mean([m for m in ms if m.version == v], f)
                for f in WEIGHTED_FIELDS} for v in versions}


def weighted_by_source(ms: list[metrics.SequenceMetrics], seqs: list[SequenceInfo],
                       versions: list[str]) -> dict[str, dict[str, dict[str, float]]]:
    """Each ground-truth source's own weighted means (a Vicon room's ATE and a Tango walk's
    are not comparable); empty for sequences of one source."""
    source = {s.seq_id: s.gt_source for s in seqs}
    sources = sorted(set(source.values()))
    if len(sources) < 2:
        return {}
    return {src: weighted([m for m in ms if source[m.seq_id] == src], versions)
            for src in sources}


def reports_dir(lake: Path) -> Path:
    return Path(lake) / names.LAKE_REPORTS


def default_out(lake: Path, name: str | None, now: datetime) -> Path:
    return reports_dir(lake) / f"{names.REPORT_EVAL_PREFIX}{name or now.strftime('%Y%m%d-%H%M%S')}"


def eval_table(ms: list[metrics.SequenceMetrics], row_notes: dict[tuple[str, str], str]) -> pa.Table:
    t = metrics.metrics_table(ms)
    notes = pa.array([row_notes.get((m.seq_id, m.version), "") for m in ms], pa.string())
    return t.append_column(EVAL_SCHEMA.field("note"), notes)


#: riotlog.estimate keys that may differ between the sequences of one version (a heading
#: source chosen for each, a learned field used where a sequence agrees with it): the report
#: lists every value with its sequences
PER_SEQUENCE_INFO = ("heading", "alignment")


def evaluate(lake: Path, *, versions: list[str] | None = None, split: str | None = None,
             part: str = names.SPLIT_TEST, out: Path | None = None, name: str | None = None,
             plots: bool = True, wait: bool = True, ray: str | None = None, jobs: int = 1,
             lake_url: str | None = None,
             progress: Callable[[int, int], None] | None = None) -> EvalResult:
    """Evaluate ``versions`` (None: every version in the logs) over the lake's sequences, or
    those with windows labelled ``part`` in ``split``; write the report to ``out`` (default
    ``LAKE/reports/eval-<name or UTC time>/``). ``plots=False`` writes no PNGs. Calls
    ``progress(done, total)`` after each sequence. Holds the lake's lock, so that the logs
    do not change under it (``wait=False``: fail at once if another writer has it).
    ``ray`` or ``jobs`` > 1: one task a sequence (the module docstring); ``lake_url``: the
    ``s3://`` lake ``lake`` is the stage of."""
    spread = None if ray is None and jobs == 1 else {"ray": ray, "jobs": jobs,
                                                     "lake_url": lake_url}
    with lock.lake_locked(lake, "riotlog eval", wait=wait):
        return _evaluate(Path(lake), versions, split, part, out, name, plots, progress, spread)


def _evaluate_spread(lake: Path, seqs: list[SequenceInfo], versions: list[str] | None,
                     spread: dict, progress: Callable[[int, int], None] | None
                     ) -> tuple[list[str], list[SequenceEval]]:
    """The versions chosen and each sequence's evaluation, one task a sequence."""
    got = evaluate_logs(seqs, [versions] * len(seqs), lake=lake, resolve=True,
                        progress=progress, **spread)
    chosen, _ = resolve_versions(seqs, versions,
                                 present={s.seq_id: g.present for s, g in zip(seqs, got)})
    again = [i for i, g in enumerate(got) if g.versions != chosen]  # logs that disagree
    if again:
        redone = evaluate_logs([seqs[i] for i in again], [chosen] * len(again), lake=lake,
                               **spread)
        for i, g in zip(again, redone):
            got[i] = g
    return chosen, [g.ev for g in got]


def _evaluate(lake: Path, versions: list[str] | None, split: str | None, part: str,
              out: Path | None, name: str | None, plots: bool,
              progress: Callable[[int, int], None] | None,
              spread: dict | None = None) -> EvalResult:
    now = datetime.now(UTC)
    seqs = select_sequences(lake, split, part)
    if spread is None:
        chosen, _ = resolve_versions(seqs, versions)
        done = None
    else:
        chosen, done = _evaluate_spread(lake, seqs, versions, spread, progress)
    out = Path(out) if out is not None else default_out(lake, name, now)
    styles = report.version_styles(chosen)
    all_metrics: list[metrics.SequenceMetrics] = []
    notes: dict[str, list[str]] = {}
    row_notes: dict[tuple[str, str], str] = {}
    est_info: dict[str, dict[str, str]] = {}
    seen: dict[tuple[str, str], dict[str, list[str]]] = {}
    errors: dict[str, list[np.ndarray]] = {v: [] for v in chosen}
    plot_paths: list[Path] = []
    no_gt: list[str] = []
    evs = []  # every log is read (CRCs checked) before anything is written
    for i, seq in enumerate(seqs):
        ev = evaluate_log(seq, chosen) if done is None else done[i]
        evs.append(ev)
        all_metrics.extend(ev.metrics)
        if ev.gt is None:
            no_gt.append(seq.seq_id)
        if seq.windows_in_part is not None and seq.windows and seq.windows_in_part < seq.windows:
            ev.notes.append(f"only {seq.windows_in_part} of its {seq.windows} windows are "
                            f"labelled {part!r} in split {split!r}; the whole sequence is "
                            "evaluated")
        if ev.notes:
            notes[seq.seq_id] = ev.notes
        row_notes.update({(seq.seq_id, v): n for v, n in ev.row_notes.items()})
        for v, d in ev.estimate_info.items():
            est_info.setdefault(v, d)
            for key in PER_SEQUENCE_INFO:
                if key in d:
                    seen.setdefault((v, key), {}).setdefault(d[key], []).append(seq.seq_id)
        for v, e in ev.errors.items():
            errors[v].append(e)
        if progress and done is None:
            progress(i + 1, len(seqs))
    for (v, key), values in seen.items():
        if len(values) > 1:  # the record of one sequence would not say it of the others
            est_info[v] = {**est_info[v], key: "; ".join(
                f"{val} ({', '.join(ids) if len(ids) <= 2 else f'{len(ids)} sequences'})"
                for val, ids in values.items())}
    out.mkdir(parents=True, exist_ok=True)
    # a folder with a report.md is complete: an earlier run's goes before this one's files
    atomic.remove(out / names.REPORT_MARKDOWN)
    atomic.remove_stale(out)
    if plots:
        for ev in evs:
            plot_paths.extend(report.sequence_plots(out, ev, styles))
    result = EvalResult(lake, out, chosen, all_metrics, weighted(all_metrics, chosen), seqs,
                        notes, row_notes, est_info, split, part,
                        names.VERSION_STATIONARY in chosen, {}, plot_paths,
                        now.isoformat(timespec="seconds"), no_gt,
                        weighted_by_source(all_metrics, seqs, chosen))
    if plots:
        cdf = out / names.REPORT_CDF_PLOT
        pooled = {v: np.concatenate(e) if e else np.zeros(0) for v, e in errors.items()}
        report.cdf_figure(cdf, pooled, styles)
        result.paths["cdf"] = cdf
        plot_paths.append(cdf)
    result.paths["metrics"] = out / names.REPORT_METRICS
    atomic.write_parquet(result.paths["metrics"], eval_table(all_metrics, row_notes))
    result.paths["report"] = out / names.REPORT_MARKDOWN
    atomic.write_bytes(result.paths["report"], report.evaluation_markdown(result).encode())
    return result


def format_summary(result: EvalResult) -> list[str]:
    """Lines for the CLI: what was evaluated, the weighted means, where the report is."""
    n_seq = len(result.sequences)
    where = f"split {result.split!r}, part {result.part!r}" if result.split else "the whole lake"
    lines = [f"evaluated {len(result.versions)} versions on {n_seq} sequences ({where})"]
    lines += report.weighted_lines(result.versions, result.weighted)
    for src, means in result.weighted_by_source.items():
        n = sum(s.gt_source == src for s in result.sequences)
        lines += [f"ground truth {src} only ({n} sequence{'s' if n != 1 else ''}):"]
        lines += report.weighted_lines(result.versions, means)
    for v in truth_prior_versions(result.estimate_info):
        lines.append(f"NOT HONEST: {v} was fed the ground-truth priors after t0 (--priors truth)")
    if not result.stationary:
        lines.append(f"note: no {names.VERSION_STATIONARY!r} baseline in the logs; "
                     "the numbers have no floor to compare with")
    no_gt = result.no_ground_truth
    if no_gt:
        lines.append(f"note: {len(no_gt)} of the sequences have no ground truth: "
                     f"{', '.join(no_gt[:5])}{' ...' if len(no_gt) > 5 else ''}")
    lines.append(f"report: {result.report}")
    return lines
