"""A cross-validation's pooled evaluation: every sequence estimated once, by the model of the
fold that held it out, and the folds' figures beside the pool.

A :class:`Fold` names its test sequences and, for each *pooled version* (a label such as
``riot-small``, ``riot-small-ekf``), the version in the logs that estimated them
(``riot-small-fold2``, ``riot-small-fold2-ekf``). Each sequence's log is evaluated as
``riotlog eval`` evaluates it (:func:`riotlog.eval.evaluate.evaluate_log`: x-y plane, the
ground truth repaired first) for the baselines and its own fold's versions only; the metrics
of a fold's version are then carried under the pooled label, so that one column of the pooled
table holds, per sequence, the figures of the model that never saw it.

Weighted means (:func:`riotlog.eval.evaluate.weighted`: by samples, NaN left out) are taken
per scope (the pool, and each fold's test sequences alone) and per ground-truth source (a
Vicon room's ATE and a Tango walk's are not comparable), with the ratio of each version's
ATE and RTE to standing still's over the same sequences: the figure a model is judged on.

The report folder gets ``metrics.parquet`` (the eval table, :data:`EVAL_SCHEMA`, under the
versions as the logs name them: the lake's ``metrics`` view reads it), ``pooled.parquet``
(:func:`pooled_table`), ``weighted.parquet`` (:func:`weighted_table`), plots as ``eval``'s
under the pooled labels, and ``report.md`` last (removed first: a folder with a report.md
is complete).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa

from riotlog import __version__, atomic, stage
from riotlog.errors import RiotlogError
from riotlog.eval import evaluate, metrics, report, results
from riotlog.eval.metrics import SequenceMetrics
from riotlog.eval.results import SequenceEval, SequenceInfo
from riotlog.lake import lock
from riotlog.schemas import names

#: the pooled scope's key in :attr:`CrossvalResult.weighted`; a fold's is ``fold<I>``
POOLED = "pooled"
#: the ground-truth "source" of the means over every sequence, whatever its source
ALL_SOURCES = "all"
#: the metrics of the pooled tables: ATE, RTE, drift, the heading error's median, and the
#: 2-sigma coverage where the evaluation has one (``results.COVERAGE_METRICS``, a tuple of
#: (SequenceMetrics field, header) pairs: the hook for the covariance's coverage)
SUMMARY_METRICS = (*results.TABLE_METRICS, results.HEADING_METRICS[0],
                   *getattr(results, "COVERAGE_METRICS", ()))
#: the metrics whose ratio to standing still's is given (the quality bar's)
RATIO_METRICS = (("ate_m", "ATE ÷ still"), ("rte_m", "RTE ÷ still"))


def scope_key(fold: int) -> str:
    return f"fold{fold}"


@dataclass(frozen=True)
class Fold:
    """Fold ``index`` (1..K) of a cross-validation: its test sequences and its versions."""

    index: int
    seq_ids: tuple[str, ...]  #: the sequences it holds out (its split's test part)
    versions: dict[str, str]  #: pooled label -> the version in the logs that estimated them
    split: str = ""  #: its split's name
    counts: dict[str, int] = field(default_factory=dict)  #: its split's windows per label


@dataclass
class CrossvalResult:
    lake: Path
    out: Path
    name: str
    labels: list[str]  #: pooled versions in report order: baselines first, then the models
    baselines: list[str]
    folds: list[Fold]
    sequences: list[SequenceInfo]  #: every sequence of the folds, in table order
    fold_of: dict[str, int]  #: seq_id -> the fold that held it out
    #: one a (sequence, label): the metrics under the pooled label
    metrics: list[SequenceMetrics]
    #: (seq_id, label) -> the version in the log that made the estimate
    estimated_by: dict[tuple[str, str], str]
    #: scope (POOLED, fold<I>) -> source (vicon, tango, ALL_SOURCES) -> label -> field -> mean
    weighted: dict[str, dict[str, dict[str, dict[str, float]]]]
    #: scope -> source -> label -> RATIO_METRICS field -> the version's mean over standing still's
    ratios: dict[str, dict[str, dict[str, dict[str, float]]]]
    notes: dict[str, list[str]] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)
    plots: list[Path] = field(default_factory=list)
    created: str = ""

    @property
    def report(self) -> Path:
        return self.paths["report"]

    def sources(self, scope: str = POOLED) -> list[str]:
        """The ground-truth sources of ``scope``, ALL_SOURCES last where there are several."""
        return list(self.weighted[scope])


# --- pooling (plain computation over per-sequence metrics) --------------------------------------
def _means(ms: list[SequenceMetrics], labels: list[str]) -> dict[str, dict[str, float]]:
    return evaluate.weighted(ms, labels)


def _ratios(means: dict[str, dict[str, float]], labels: list[str]) -> dict[str, dict[str, float]]:
    still = means.get(names.VERSION_STATIONARY)
    out: dict[str, dict[str, float]] = {}
    for v in labels:
        out[v] = {}
        for f, _ in RATIO_METRICS:
            base = still[f] if still is not None else math.nan
            value = means[v][f]
            out[v][f] = value / base if math.isfinite(base) and base > 0 else math.nan
    return out


def _source_order(source: str) -> tuple[int, str]:
    """The Vicon room first, then the Tango walks, then any other source."""
    known = (names.GT_VICON, names.GT_TANGO)
    return (known.index(source) if source in known else len(known), source)


def pool(folds: list[Fold], sequences: list[SequenceInfo], labels: list[str],
         ms: list[SequenceMetrics]) -> tuple[dict, dict]:
    """(weighted, ratios) of :class:`CrossvalResult` from ``ms``, the per-sequence metrics
    under the pooled labels: per scope (the pool, each fold's test sequences) and per
    ground-truth source, with ALL_SOURCES over every source where there are several."""
    source = {s.seq_id: s.gt_source for s in sequences}
    scopes = {POOLED: {s for f in folds for s in f.seq_ids}}
    scopes.update({scope_key(f.index): set(f.seq_ids) for f in folds})
    weighted: dict = {}
    ratios: dict = {}
    for scope, ids in scopes.items():
        mine = [m for m in ms if m.seq_id in ids]
        srcs = sorted({source[i] for i in ids}, key=_source_order)
        groups = {src: [m for m in mine if source[m.seq_id] == src] for src in srcs}
        if len(srcs) > 1:
            groups[ALL_SOURCES] = mine
        weighted[scope] = {src: _means(g, labels) for src, g in groups.items()}
        ratios[scope] = {src: _ratios(w, labels) for src, w in weighted[scope].items()}
    return weighted, ratios


def relabel(ev: SequenceEval, versions: dict[str, str]) -> SequenceEval:
    """``ev`` with the versions of the logs renamed to their pooled labels (``versions``:
    label -> version; others keep their names): metrics, estimates, errors, notes."""
    back = {v: label for label, v in versions.items()}

    def name(v: str) -> str:
        return back.get(v, v)

    return dataclasses.replace(
        ev, estimates={name(v): t for v, t in ev.estimates.items()},
        errors={name(v): e for v, e in ev.errors.items()},
        metrics=[dataclasses.replace(m, version=name(m.version)) for m in ev.metrics],
        row_notes={name(v): n for v, n in ev.row_notes.items()},
        estimate_info={name(v): i for v, i in ev.estimate_info.items()},
        heading_errors={name(v): h for v, h in ev.heading_errors.items()})


# --- the evaluation -----------------------------------------------------------------------------
def default_out(lake: Path, name: str) -> Path:
    return evaluate.reports_dir(lake) / f"{names.REPORT_CROSSVAL_PREFIX}{name}"


def evaluate_folds(lake: Path, name: str, folds: list[Fold], baselines: list[str], *,
                   out: Path | None = None, plots: bool = True, wait: bool = True,
                   ray: str | None = None, jobs: int = 1, lake_url: str | None = None,
                   progress: Callable[[int, int], None] | None = None) -> CrossvalResult:
    """Evaluate every fold's test sequences with the baselines and that fold's versions, pool
    them (:func:`pool`) and write the report to ``out`` (default
    ``LAKE/reports/crossval-NAME/``). Holds the lake's lock, as ``riotlog eval`` does.
    ``ray``, ``jobs``, ``lake_url``: one task a sequence, as
    :func:`riotlog.eval.evaluate.evaluate` spreads them."""
    spread = None if ray is None and jobs == 1 else {"ray": ray, "jobs": jobs,
                                                     "lake_url": lake_url}
    with lock.lake_locked(lake, "riotlog crossval (eval)", wait=wait):
        return _evaluate_folds(Path(lake), name, folds, baselines, out, plots, progress, spread)


def _evaluate_folds(lake: Path, name: str, folds: list[Fold], baselines: list[str],
                    out: Path | None, plots: bool,
                    progress: Callable[[int, int], None] | None,
                    spread: dict | None = None) -> CrossvalResult:
    now = datetime.now(UTC)
    fold_of: dict[str, int] = {}
    for f in folds:
        for s in f.seq_ids:
            if s in fold_of:
                raise RiotlogError(f"sequence {s!r} is held out by folds {fold_of[s]} and "
                                   f"{f.index}: a cross-validation's folds must not overlap")
            fold_of[s] = f.index
    by_id = {s.seq_id: s for s in evaluate.select_sequences(lake)}
    missing = sorted(set(fold_of) - set(by_id))
    if missing:
        raise RiotlogError(f"{lake}: fold {fold_of[missing[0]]} holds out {missing[0]!r}, which "
                           "is not in the lake's sequences table")
    seqs = report.table_order([by_id[s] for s in fold_of])
    model_labels = list(dict.fromkeys(label for f in folds for label in f.versions))
    labels = [*baselines, *(v for v in model_labels if v not in baselines)]
    out = Path(out) if out is not None else default_out(lake, name)
    fold = {f.index: f for f in folds}
    raw: list[SequenceMetrics] = []
    pooled: list[SequenceMetrics] = []
    estimated_by: dict[tuple[str, str], str] = {}
    row_notes: dict[tuple[str, str], str] = {}
    notes: dict[str, list[str]] = {}
    evs: list[SequenceEval] = []
    asked = [[*baselines, *fold[fold_of[s.seq_id]].versions.values()] for s in seqs]
    done = None if spread is None else [
        g.ev for g in evaluate.evaluate_logs(seqs, asked, lake=lake, progress=progress, **spread)]
    for i, seq in enumerate(seqs):
        f = fold[fold_of[seq.seq_id]]
        ev = evaluate.evaluate_log(seq, asked[i]) if done is None else done[i]
        raw.extend(ev.metrics)
        row_notes.update({(seq.seq_id, v): n for v, n in ev.row_notes.items()})
        ev = relabel(ev, f.versions)
        evs.append(ev)
        pooled.extend(ev.metrics)
        for label in labels:
            estimated_by[(seq.seq_id, label)] = f.versions.get(label, label)
        if ev.notes:
            notes[seq.seq_id] = ev.notes
        if progress and done is None:
            progress(i + 1, len(seqs))
    weighted, ratios = pool(folds, seqs, labels, pooled)
    result = CrossvalResult(lake, out, name, labels, list(baselines), list(folds), seqs, fold_of,
                            pooled, estimated_by, weighted, ratios, notes,
                            created=now.isoformat(timespec="seconds"))
    out.mkdir(parents=True, exist_ok=True)
    atomic.remove(out / names.REPORT_MARKDOWN)  # a folder with a report.md is complete
    atomic.remove_stale(out)
    if plots:
        styles = report.version_styles(labels)
        for ev in evs:
            result.plots.extend(report.sequence_plots(out, ev, styles))
        cdf = out / names.REPORT_CDF_PLOT
        errors = {v: np.concatenate([ev.errors[v] for ev in evs if v in ev.errors] or
                                    [np.zeros(0)]) for v in labels}
        report.cdf_figure(cdf, errors, styles)
        result.paths["cdf"] = cdf
        result.plots.append(cdf)
    result.paths["metrics"] = out / names.REPORT_METRICS
    atomic.write_parquet(result.paths["metrics"], evaluate.eval_table(raw, row_notes))
    result.paths["pooled"] = out / names.REPORT_CROSSVAL_POOLED
    atomic.write_parquet(result.paths["pooled"], pooled_table(result))
    result.paths["weighted"] = out / names.REPORT_CROSSVAL_WEIGHTED
    atomic.write_parquet(result.paths["weighted"], weighted_table(result))
    result.paths["report"] = out / names.REPORT_MARKDOWN
    atomic.write_bytes(result.paths["report"], crossval_markdown(result).encode())
    return result


# --- the tables ---------------------------------------------------------------------------------
def pooled_table(result: CrossvalResult) -> pa.Table:
    """One row a (sequence, pooled version): :data:`riotlog.schemas.tables.METRICS_SCHEMA`
    under the pooled label, then ``fold`` (the fold that held the sequence out),
    ``gt_source`` and ``estimated_by`` (the version in the log whose figures these are)."""
    t = metrics.metrics_table(result.metrics)
    src = {s.seq_id: s.gt_source for s in result.sequences}
    ids = [m.seq_id for m in result.metrics]
    t = t.append_column(pa.field("fold", pa.int64(), nullable=False,
                                 metadata={"doc": "the fold that held the sequence out"}),
                        pa.array([result.fold_of[i] for i in ids], pa.int64()))
    t = t.append_column(pa.field("gt_source", pa.string(), nullable=False),
                        pa.array([src[i] for i in ids], pa.string()))
    return t.append_column(
        pa.field("estimated_by", pa.string(), nullable=False,
                 metadata={"doc": "the version in the log that made the estimate"}),
        pa.array([result.estimated_by[(m.seq_id, m.version)] for m in result.metrics],
                 pa.string()))


def weighted_table(result: CrossvalResult) -> pa.Table:
    """One row a (scope, ground-truth source, pooled version): ``scope`` (``pooled`` or
    ``fold<I>``), ``gt_source`` (or ``all``), ``version``, ``n_sequences``, ``n_samples``,
    the weighted mean of every :data:`riotlog.eval.results.WEIGHTED_FIELDS` field, and
    ``ate_ratio`` / ``rte_ratio``: the version's over standing still's (NaN without it)."""
    src = {s.seq_id: s.gt_source for s in result.sequences}
    scope_ids = {POOLED: set(result.fold_of)}
    scope_ids.update({scope_key(f.index): set(f.seq_ids) for f in result.folds})
    rows = []
    for scope, by_src in result.weighted.items():
        for source, means in by_src.items():
            ids = {i for i in scope_ids[scope] if source in (ALL_SOURCES, src[i])}
            for v in result.labels:
                ms = [m for m in result.metrics if m.version == v and m.seq_id in ids]
                row = {"scope": scope, "gt_source": source, "version": v,
                       "n_sequences": len(ids), "n_samples": sum(m.n_samples for m in ms)}
                row.update({f: means[v][f] for f in results.WEIGHTED_FIELDS})
                row["ate_ratio"] = result.ratios[scope][source][v]["ate_m"]
                row["rte_ratio"] = result.ratios[scope][source][v]["rte_m"]
                rows.append(row)
    schema = pa.schema([
        pa.field("scope", pa.string(), nullable=False,
                 metadata={"doc": "pooled: every sequence; fold<I>: fold I's test sequences"}),
        pa.field("gt_source", pa.string(), nullable=False,
                 metadata={"doc": "vicon, tango, or all: every source"}),
        pa.field("version", pa.string(), nullable=False,
                 metadata={"doc": "the pooled version (a baseline, or <name>[-variant])"}),
        pa.field("n_sequences", pa.int64(), nullable=False),
        pa.field("n_samples", pa.int64(), nullable=False),
        *(pa.field(f, pa.float64(), nullable=False) for f in results.WEIGHTED_FIELDS),
        pa.field("ate_ratio", pa.float64(), nullable=False,
                 metadata={"doc": "ate_m over the stationary baseline's, same sequences"}),
        pa.field("rte_ratio", pa.float64(), nullable=False,
                 metadata={"doc": "rte_m over the stationary baseline's, same sequences"}),
    ])
    return pa.Table.from_pylist(rows, schema=schema)


# --- what a person reads ------------------------------------------------------------------------
def _ratio(value: float) -> str:
    return f"{value:.2f}" if math.isfinite(value) else report.MISSING


def _fold_label(result: CrossvalResult, scope: str) -> str:
    return "pooled" if scope == POOLED else f"fold {scope[len('fold'):]}"


def weighted_rows(result: CrossvalResult, scope: str, source: str) -> list[list[str]]:
    """Cells of a version a row: version, SUMMARY_METRICS, then RATIO_METRICS."""
    means = result.weighted[scope][source]
    ratio = result.ratios[scope][source]
    rows = []
    for v in result.labels:
        rows.append([v, *(report.fmt_metric(f, means[v][f]) for f, _ in SUMMARY_METRICS),
                     *(_ratio(ratio[v][f]) for f, _ in RATIO_METRICS)])
    return rows


def _source_title(source: str) -> str:
    return "every ground-truth source" if source == ALL_SOURCES else f"ground truth {source}"


def crossval_markdown(result: CrossvalResult) -> str:
    esc = report._esc  # noqa: SLF001 - the Markdown helpers of the eval reports
    row = report._row  # noqa: SLF001
    n = len(result.sequences)
    k = len(result.folds)
    out = [f"# Cross-validation {esc(result.name)}: {k} folds, {n} sequences", "",
           f"Lake `{stage.shown(str(result.lake))}`. Written {result.created} by riotlog {__version__}.", "",
           (f"Every sequence is estimated once, by the model of the fold that held it out "
            f"(split `{esc(result.name)}{names.CROSSVAL_FOLD_INFIX}I`: built-in `kfold`, whole "
            "sequences stratified by placement group, val taken from the training folds "
            "only); the column of a model holds, per sequence, the figures of the version "
            "named in *estimated by*. Metrics as `riotlog eval`'s: x-y plane, the ground "
            "truth repaired first, ATE and RTE in metres, RTE over "
            f"Δt = {metrics.RTE_DELTA_S:g} s, drift in %, heading error's median in degrees. "
            "Weighted means weigh each sequence by its samples; a Vicon room's and a Tango "
            "walk's figures are never mixed but in the rows marked *every source*. "
            "**÷ still**: the version's weighted mean over standing still's, same sequences."),
           ""]
    out += ["## Pooled, and per fold", ""]
    head = ["Scope", "Version", *(h for _, h in SUMMARY_METRICS), *(h for _, h in RATIO_METRICS)]
    for source in result.sources(POOLED):
        out += [f"### {_source_title(source)}", ""]
        out += [row(head), row(["---", "---", *(["--:"] * (len(head) - 2))])]
        for scope in result.weighted:
            if source not in result.weighted[scope]:
                continue
            label = _fold_label(result, scope)
            if scope == POOLED:
                label = f"**{label}**"
            for cells in weighted_rows(result, scope, source):
                out.append(row([label, f"`{esc(cells[0])}`", *cells[1:]]))
        out.append("")
    out += ["## Folds", "", row(["Fold", "Split", "Test sequences", "Windows (train / val / test)",
                                 "Versions"]),
            row(["--:", "---", "--:", "--:", "---"])]
    for f in result.folds:
        c = f.counts
        wins = " / ".join(str(c.get(p, 0)) for p in (names.SPLIT_TRAIN, names.SPLIT_VAL,
                                                       names.SPLIT_TEST))
        out.append(row([str(f.index), f"`{esc(f.split)}`", str(len(f.seq_ids)), wins,
                        ", ".join(f"`{esc(v)}`" for v in f.versions.values())]))
    out += ["", "## Per sequence", ""]
    head = ["Sequence", "Fold", "Estimated by",
            *(f"{esc(v)} {h}" for v in result.labels for _, h in SUMMARY_METRICS)]
    out += [row(head), row(["---", "--:", "---", *(["--:"] * (len(head) - 3))])]
    by = {(m.seq_id, m.version): m for m in result.metrics}
    source = None
    for s in result.sequences:
        if s.gt_source != source:
            source = s.gt_source
            out.append(row([f"**ground truth: {esc(source)}**", *[""] * (len(head) - 1)]))
        models = [result.estimated_by[(s.seq_id, v)] for v in result.labels
                  if v not in result.baselines]
        cells = [esc(s.seq_id), str(result.fold_of[s.seq_id]),
                 ", ".join(f"`{esc(v)}`" for v in models)]
        for v in result.labels:
            m = by[(s.seq_id, v)]
            cells += [report.fmt_metric(f, getattr(m, f)) for f, _ in SUMMARY_METRICS]
        out.append(row(cells))
    out += ["", (f"The same figures: [`{names.REPORT_CROSSVAL_POOLED}`]"
                 f"({names.REPORT_CROSSVAL_POOLED}) (per sequence, under the pooled versions), "
                 f"[`{names.REPORT_CROSSVAL_WEIGHTED}`]({names.REPORT_CROSSVAL_WEIGHTED}) (the "
                 f"weighted means and ratios), [`{names.REPORT_METRICS}`]({names.REPORT_METRICS}) "
                 "(under the versions the logs name, as `riotlog eval` writes it; the lake's "
                 "`metrics` view reads it).")]
    if result.notes:
        out += ["", "## Notes", ""]
        out += [f"- `{s}`: " + "; ".join(ns) for s, ns in result.notes.items()]
    if result.plots:
        out += ["", "## Plots", ""]
        if "cdf" in result.paths:
            out += [f"![error CDF]({result.paths['cdf'].name})", ""]
        for p in result.plots:
            if p != result.paths.get("cdf"):
                out += [f"![{p.stem}]({p.name})"]
    return "\n".join(out).rstrip() + "\n"


def format_summary(result: CrossvalResult) -> list[str]:
    """Lines for the CLI: the pooled table per ground-truth source, each fold's ratios to
    standing still, where the report is."""
    lines = [f"crossval {result.name}: {len(result.folds)} folds, {len(result.sequences)} "
             "sequences, each estimated by the fold model that never saw it"]
    head = ["version", *(h for _, h in SUMMARY_METRICS), *(h for _, h in RATIO_METRICS)]
    for source in result.sources(POOLED):
        n = sum(1 for s in result.sequences if source in (ALL_SOURCES, s.gt_source))
        lines.append(f"pooled, {_source_title(source)} ({n} sequences):")
        rows = [head, *weighted_rows(result, POOLED, source)]
        width = [max(len(r[i]) for r in rows) for i in range(len(head))]
        for r in rows:
            lines.append("  " + "  ".join(c.ljust(width[0]) if i == 0 else c.rjust(width[i])
                                          for i, c in enumerate(r)))
    models = [v for v in result.labels if v not in result.baselines]
    for f in result.folds:
        parts = []
        for source, ratio in result.ratios[scope_key(f.index)].items():
            if source == ALL_SOURCES:
                continue
            parts.append(f"{source}: " + ", ".join(
                f"{v} ATE {_ratio(ratio[v]['ate_m'])} RTE {_ratio(ratio[v]['rte_m'])}"
                for v in models))
        lines.append(f"fold {f.index} ({len(f.seq_ids)} sequences), of standing still: "
                     + "; ".join(parts))
    lines.append(f"report: {result.report}")
    return lines
