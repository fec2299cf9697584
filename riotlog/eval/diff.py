"""Diff: two estimate versions in a lake's logs, metric by metric, with a gate for CI.

Both versions are evaluated as :func:`riotlog.eval.evaluate.evaluate` does (x-y plane, repaired
ground truth). For each sequence and each of ATE, RTE and final drift the diff gives A's
and B's values, the change ``B - A`` and the change in % of A's value. Every metric is
lower-is-better, so a change above ``+tolerance_pct`` % is *worse*. The gate
(:attr:`DiffResult.failed`) looks at the sample-weighted means over the sequences only:
it fails when any weighted metric of B is worse than A's by more than ``tolerance_pct`` %,
or when no metric could be compared at all (no ground truth anywhere), so that a CI job
never passes on nothing. Sequences worse beyond the tolerance are listed, not gated.

A change in % from A = 0 is 0 if B = 0 too and +inf (worse) if B > 0. A sequence
without ground truth has NaN metrics and is left out of the means.

Output folder, default ``LAKE/reports/diff-<A>-vs-<B>/`` (replaced on a rerun, file by
file): ``diff.parquet`` (:data:`DIFF_SCHEMA`), ``traj-<seq_id>.png`` (ground truth, A and
B) and ``diff.md``, written last (an earlier run's is removed first).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa

from riotlog import atomic
from riotlog.eval import report
from riotlog.eval import evaluate as ev
from riotlog.lake import lock
from riotlog.errors import RiotlogError
from riotlog.schemas import names
from riotlog.schemas.tables import DIFF_SCHEMA
from riotlog.eval.results import DIFF_METRICS, DiffResult, DiffRow


def change(a: float, b: float) -> tuple[float, float]:
    """(b - a, (b - a) / a in %); see the module docstring for a = 0 and NaN."""
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.nan, math.nan
    d = b - a
    if a == 0.0:
        return d, 0.0 if d == 0.0 else math.copysign(math.inf, d)
    return d, 100.0 * d / abs(a)


def default_out(lake: Path, version_a: str, version_b: str) -> Path:
    return ev.reports_dir(lake) / names.report_diff_dir(version_a, version_b)


def _gate(weighted_change: dict[str, tuple[float, float]], tol: float, a: str, b: str,
          wa: dict[str, float], wb: dict[str, float]) -> tuple[list[str], bool, str]:
    headers = dict(DIFF_METRICS)
    worse = [f for f, (_, pct) in weighted_change.items() if pct > tol]
    compared = [f for f, (_, pct) in weighted_change.items() if not math.isnan(pct)]
    if not compared:
        return worse, True, (f"no weighted metric could be compared (no ground truth in any "
                             f"sequence): nothing shows that {b} is not worse than {a}")
    if worse:
        parts = []
        for f in worse:
            pct = weighted_change[f][1]
            shown = "+inf" if math.isinf(pct) else f"{pct:+.1f}"
            parts.append(f"{headers[f]} {shown}% ({_fmt(f, wa[f])} -> {_fmt(f, wb[f])})")
        return worse, True, (f"weighted metrics of {b} worse than {a}'s beyond "
                             f"{tol:g}%: " + "; ".join(parts))
    return worse, False, (f"no weighted metric of {b} is worse than {a}'s by more "
                          f"than {tol:g}%")


def _fmt(f: str, v: float) -> str:
    return report.fmt_metric(f, v)


def diff(lake: Path, version_a: str, version_b: str, *, tolerance_pct: float = 5.0,
         split: str | None = None, part: str = names.SPLIT_TEST, out: Path | None = None,
         plots: bool = True, wait: bool = True,
         progress: Callable[[int, int], None] | None = None) -> DiffResult:
    """Compare ``version_b`` against ``version_a`` over the lake's sequences (or those with
    windows labelled ``part`` in ``split``); write ``diff.md``, ``diff.parquet`` and plots
    to ``out`` (default ``LAKE/reports/diff-A-vs-B/``). Both versions must be in every log.
    Holds the lake's lock (``wait=False``: fail at once if another writer has it)."""
    if not (math.isfinite(tolerance_pct) and tolerance_pct >= 0):
        raise RiotlogError(f"tolerance: expected a percentage >= 0, got {tolerance_pct}")
    if version_a == version_b:
        raise RiotlogError(f"diff: both versions are {version_a!r}; name two different ones")
    with lock.lake_locked(lake, f"riotlog diff {version_a} {version_b}", wait=wait):
        return _diff(Path(lake), version_a, version_b, tolerance_pct, split, part, out, plots,
                     progress)


def _diff(lake: Path, version_a: str, version_b: str, tolerance_pct: float, split: str | None,
          part: str, out: Path | None, plots: bool,
          progress: Callable[[int, int], None] | None) -> DiffResult:
    lake = Path(lake)
    now = datetime.now(UTC)
    seqs = ev.select_sequences(lake, split, part)
    pair, _ = ev.resolve_versions(seqs, [version_a, version_b], add_stationary=False)
    out = Path(out) if out is not None else default_out(lake, version_a, version_b)
    pair = [version_a, version_b]  # A then B, whatever resolve_versions' order
    styles = report.version_styles(pair)
    result = DiffResult(lake, out, version_a, version_b, float(tolerance_pct), split, part,
                        seqs, [], [], {}, {}, [], [], False, "", created=now.isoformat(
                            timespec="seconds"))
    evs = []  # every log is read (CRCs checked) before anything is written
    for i, seq in enumerate(seqs):
        e = ev.evaluate_log(seq, pair)
        evs.append(e)
        result.metrics.extend(e.metrics)
        if e.notes:
            result.notes[seq.seq_id] = e.notes
        ma, mb = e.metrics
        bad = False
        for f, _ in DIFF_METRICS:
            va, vb = float(getattr(ma, f)), float(getattr(mb, f))
            d, pct = change(va, vb)
            worse = pct > tolerance_pct
            bad |= worse
            result.rows.append(DiffRow(seq.seq_id, f, va, vb, d, pct, worse))
        if bad:
            result.worse_sequences.append(seq.seq_id)
        if progress:
            progress(i + 1, len(seqs))
    out.mkdir(parents=True, exist_ok=True)
    atomic.remove(out / names.DIFF_MARKDOWN)  # written last: there, it is complete
    atomic.remove_stale(out)
    if plots:
        for e in evs:
            result.plots.extend(report.sequence_plots(
                out, e, styles, error_time=False, heading=f"{version_b} against {version_a} · "))
    result.weighted = ev.weighted(result.metrics, pair)
    wa, wb = result.weighted[version_a], result.weighted[version_b]
    result.weighted_change = {f: change(wa[f], wb[f]) for f, _ in DIFF_METRICS}
    result.worse_weighted, result.failed, result.reason = _gate(
        result.weighted_change, tolerance_pct, version_a, version_b, wa, wb)
    result.paths["table"] = out / names.DIFF_TABLE
    atomic.write_parquet(result.paths["table"], diff_table(result))
    result.paths["report"] = out / names.DIFF_MARKDOWN
    atomic.write_bytes(result.paths["report"], report.diff_markdown(result).encode())
    return result


def diff_table(result: DiffResult) -> pa.Table:
    rows = [{"seq_id": r.seq_id, "weighted": False, "metric": r.metric, "a": r.a, "b": r.b,
             "change": r.change, "change_pct": r.change_pct, "worse": r.worse}
            for r in result.rows]
    for f, _ in DIFF_METRICS:
        d, pct = result.weighted_change[f]
        rows.append({"seq_id": "", "weighted": True, "metric": f,
                     "a": result.weighted[result.version_a][f],
                     "b": result.weighted[result.version_b][f], "change": d, "change_pct": pct,
                     "worse": f in result.worse_weighted})
    return pa.Table.from_pylist(rows, schema=DIFF_SCHEMA)


def format_summary(result: DiffResult) -> list[str]:
    """Lines for the CLI: the weighted means side by side, the verdict, the report."""
    a, b = result.version_a, result.version_b
    w = max(len(h) for _, h in DIFF_METRICS)
    ca, cb = max(len(a), 9), max(len(b), 9)
    lines = [(f"{b} against {a} on {len(result.sequences)} sequences "
              f"(tolerance {result.tolerance_pct:g}%)"),
             f"{'metric':<{w}}  {a:>{ca}}  {b:>{cb}}  {'change':>8}"]
    for f, h in DIFF_METRICS:
        pct = result.weighted_change[f][1]
        shown = "–" if math.isnan(pct) else ("+inf" if math.isinf(pct) else f"{pct:+.1f}%")
        mark = "  worse" if f in result.worse_weighted else ""
        lines.append(f"{h:<{w}}  {_fmt(f, result.weighted[a][f]):>{ca}}  "
                     f"{_fmt(f, result.weighted[b][f]):>{cb}}  {shown:>8}{mark}")
    if result.worse_sequences:
        shown = ", ".join(result.worse_sequences[:5])
        more = f" and {len(result.worse_sequences) - 5} more" if len(result.worse_sequences) > 5 else ""
        lines.append(f"{len(result.worse_sequences)} sequences worse beyond "
                     f"{result.tolerance_pct:g}% in some metric: {shown}{more}")
    lines.append(("FAILED: " if result.failed else "passed: ") + result.reason)
    lines.append(f"report: {result.paths['report']}")
    return lines
