"""What an evaluation or a diff shows a person: PNG plots and Markdown.

Plots (matplotlib's Agg canvas, no pyplot state; each PNG written atomically):

- ``traj-<seq_id>.png``: the ground truth and every version in the x-y plane, three panels as
  in the RIOT paper's appendix: the whole sequence, its first minute and its last minute;
  equal axes, the path length of each in the legend. The frame follows the ground truth:
  an estimate that wanders off far (strapdown integration does) is cut at the frame's edge
  and the panel says how far it went.
- ``error-time-<seq_id>.png``: the 2D position error of every version against time.
- ``heading-time-<seq_id>.png``: the absolute heading error (degrees) of every version
  against time.
- ``cdf.png``: the empirical CDF of the 2D position error of every version over every
  sample of every sequence.

Markdown: :func:`evaluation_markdown` (``report.md``, the layout of the paper's Table 1 with
the sequences as rows) and :func:`diff_markdown` (``diff.md``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from riotlog import __version__, atomic, stage
from riotlog.eval import metrics
from riotlog.eval.results import (COVERAGE_METRICS, DIFF_METRICS, HEADING_METRICS,
                                  TABLE_METRICS, DiffResult, EvalResult, SequenceEval, Trajectory,
                                  truth_prior_versions)
from riotlog.schemas import names

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


# --- look ------------------------------------------------------------------------------------------
DPI = 100
TRAJ_SIZE_IN = (12.0, 4.6)  #: 1200 x 460 px: three square-ish panels and a legend below
ERROR_TIME_SIZE_IN = (12.0, 4.0)
CDF_SIZE_IN = (8.0, 5.0)
SPAN_S = 60.0  #: the first and the last minute, as in the paper's appendix figures
#: an estimate whose path in a panel is shorter than this (m) is drawn as a cross: a line
#: of no length would not show (the stationary baseline)
STATIC_M = 0.05
#: an estimate may take the frame this far beyond the ground truth's extent (m, or the
#: extent itself if larger) before it is cut at the edge
FRAME_REACH_M = 2.0
GT_STYLE = {"color": "black", "linewidth": 1.8, "alpha": 0.75, "linestyle": "-"}
STATIONARY_STYLE = {"color": "0.45", "linewidth": 1.2, "linestyle": "--"}
#: errors spanning more than this ratio (99th percentile of the worst version over the
#: median of the best) are drawn on a log scale
LOG_SCALE_RATIO = 30.0
MISSING = "–"  #: a metric that could not be computed (no ground truth, version missing)


def version_styles(versions: list[str]) -> dict[str, dict]:
    """One line style a version, the same in every plot of a report."""
    from matplotlib import colormaps

    palette = colormaps["tab10"].colors
    out, k = {}, 0
    for v in versions:
        if v == names.VERSION_STATIONARY:
            out[v] = dict(STATIONARY_STYLE)
        else:
            out[v] = {"color": palette[k % len(palette)], "linewidth": 1.2, "linestyle": "-"}
            k += 1
    return out


def _figure(size: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=size, dpi=DPI, layout="constrained")


def save_figure(fig: Figure, path: Path) -> Path:
    """Render ``fig`` as a PNG at ``path`` atomically (temp file in the folder, then rename)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    with atomic.AtomicFile(path) as f:
        fig.savefig(f, format="png", dpi=DPI)
    return path


# --- trajectories ---------------------------------------------------------------------------------
def _path_length(pos: np.ndarray) -> float:
    return metrics.distance(pos) if pos.shape[0] else 0.0


def _limits(ref: np.ndarray, others: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, list[bool]]:
    """(lo (2,), hi (2,), cut per other): the frame holding ``ref`` and as much of the
    others as lies within FRAME_REACH_M (or ref's extent) of it."""
    lo, hi = ref.min(axis=0), ref.max(axis=0)
    reach = max(FRAME_REACH_M, float((hi - lo).max()))
    box_lo, box_hi = lo - reach, hi + reach
    cut = []
    for xy in others:
        if xy.shape[0] == 0:
            cut.append(False)
            continue
        a, b = xy.min(axis=0), xy.max(axis=0)
        cut.append(bool((a < box_lo).any() or (b > box_hi).any()))
        lo, hi = np.minimum(lo, np.maximum(a, box_lo)), np.maximum(hi, np.minimum(b, box_hi))
    pad = max(0.05 * float((hi - lo).max()), 0.25)
    return lo - pad, hi + pad, cut


def _panel(ax: Axes, title: str, gt: np.ndarray | None, est: dict[str, np.ndarray],
           far: dict[str, float], styles: dict[str, dict]) -> None:
    """One x-y panel: ``gt`` (m, 2) or None, ``est`` version -> (k, 2), ``far`` version ->
    its largest error in the span (m, for the note on estimates cut at the edge)."""
    ref = gt if gt is not None and gt.shape[0] else np.concatenate(
        [e for e in est.values() if e.shape[0]] or [np.zeros((1, 2))])
    lo, hi, cut = _limits(ref, list(est.values()))
    if gt is not None and gt.shape[0]:
        ax.plot(gt[:, 0], gt[:, 1], zorder=2, **GT_STYLE)
        ax.plot(gt[0, 0], gt[0, 1], "o", color=GT_STYLE["color"], markersize=6, zorder=4)
    for v, xy in est.items():
        if xy.shape[0] == 0:
            continue
        st = styles[v]
        if _path_length(xy) < STATIC_M:
            ax.plot(xy[:, 0], xy[:, 1], zorder=6, marker="X", markersize=10,
                    markeredgecolor="white", **st)
            continue
        ax.plot(xy[:, 0], xy[:, 1], zorder=3, **st)
        ax.plot(xy[0, 0], xy[0, 1], "o", color=st["color"], markersize=5, zorder=5)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    gone = [f"{v}: off the plot, up to {far[v]:.0f} m away" if v in far else f"{v}: off the plot"
            for v, c in zip(est, cut) if c]
    if gone:
        ax.text(0.02, 0.02, "\n".join(gone), transform=ax.transAxes, fontsize=8, va="bottom",
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.7"})


def _span(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a) & (t <= b)


def trajectory_figure(path: Path, title: str, gt: Trajectory | None,
                      estimates: dict[str, Trajectory], styles: dict[str, dict],
                      errors: dict[str, np.ndarray] | None = None,
                      ate: dict[str, float] | None = None) -> Path:
    """Three x-y panels (whole, first minute, last minute) of ``gt`` and ``estimates``;
    ``errors`` (version -> per-sample 2D error at the estimate's samples) say how far an
    estimate cut at the frame's edge went; ``ate`` goes into the legend."""
    from matplotlib.lines import Line2D

    errors, ate = errors or {}, ate or {}
    times = [gt.t_ns] if gt is not None else [e.t_ns for e in estimates.values() if e.t_ns.size]
    t_all = np.concatenate(times) if times else np.zeros(1, dtype=np.int64)
    t0 = int(t_all.min())
    end = (int(t_all.max()) - t0) / names.NS_PER_S
    # the first and last minute; in a sequence under two minutes, its two halves
    span = min(SPAN_S, end / 2)
    name = "minute" if span == SPAN_S else f"{span:.0f} s"
    spans = [("whole sequence", 0.0, end), (f"first {name}", 0.0, span),
             (f"last {name}", end - span, end)]
    fig = _figure(TRAJ_SIZE_IN)
    axes = fig.subplots(1, 3)
    for ax, (label, a, b) in zip(axes, spans):
        g = None
        if gt is not None:
            g = gt.pos[_span((gt.t_ns - t0) / names.NS_PER_S, a, b), :2]
        est, far = {}, {}
        for v, e in estimates.items():
            sel = _span((e.t_ns - t0) / names.NS_PER_S, a, b)
            est[v] = e.pos[sel, :2]
            if v in errors and sel.any():
                far[v] = float(np.nanmax(errors[v][sel]))
        _panel(ax, f"{label}: {a:.0f}–{b:.0f} s", g, est, far, styles)
    handles, labels = [], []
    if gt is not None:
        handles.append(Line2D([], [], **GT_STYLE))
        labels.append(f"ground truth: {_path_length(gt.pos):.1f} m")
    for v, e in estimates.items():
        static = e.pos.shape[0] > 0 and _path_length(e.pos) < STATIC_M
        handles.append(Line2D([], [], marker="X" if static else None, markersize=8,
                              **styles[v]))
        extra = f", ATE {ate[v]:.2f} m" if v in ate and math.isfinite(ate[v]) else ""
        labels.append(f"{v}: {_path_length(e.pos):.1f} m{extra}")
    handles.append(Line2D([], [], marker="o", color="0.3", linestyle="none"))
    labels.append("start of each span")
    fig.suptitle(title, fontsize=11)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 3),
               fontsize=9, frameon=False, title="path length in the x-y plane",
               title_fontsize=8)
    return save_figure(fig, path)


# --- errors ------------------------------------------------------------------------------------------
def _log_scale(errors: Iterable[np.ndarray]) -> bool:
    hi, lo = 0.0, math.inf
    for e in errors:
        e = e[np.isfinite(e)]
        if e.size:
            hi = max(hi, float(np.percentile(e, 99)))
            lo = min(lo, float(np.median(e)))
    return hi > 0 and hi > LOG_SCALE_RATIO * max(lo, 1e-3)


def _log_floor(errors: Iterable[np.ndarray], q: float) -> float:
    """The power of ten below the lowest ``q``-th percentile of the errors (a log axis's
    lower end: where the errors of interest start, not the dips towards zero)."""
    lows = [float(np.percentile(e[np.isfinite(e)], q)) for e in errors if np.isfinite(e).any()]
    low = max(min(lows, default=1.0), 1e-3)
    return float(10.0 ** math.floor(math.log10(low)))


def error_time_figure(path: Path, title: str, estimates: dict[str, Trajectory],
                      errors: dict[str, np.ndarray], styles: dict[str, dict],
                      t0_ns: int) -> Path:
    """The 2D position error of each version (m) against time since ``t0_ns`` (s)."""
    fig = _figure(ERROR_TIME_SIZE_IN)
    ax = fig.subplots()
    log = _log_scale(errors.values())
    floor = _log_floor(errors.values(), 10) if log else 0.0
    for v, err in errors.items():
        t = (estimates[v].t_ns - t0_ns) / names.NS_PER_S
        y = np.maximum(err, floor) if log else err
        ax.plot(t, y, label=f"{v}: mean {np.mean(err):.2f} m, final {err[-1]:.2f} m"
                if err.size else v, **styles[v])
    if log:
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
    else:
        ax.set_ylim(bottom=0)
    ax.set_xlabel("time since the first sample (s)")
    ax.set_ylabel("2D position error (m, log scale)" if log else "2D position error (m)")
    ax.set_title(title, fontsize=11)
    ax.grid(True, which="both" if log else "major", alpha=0.3)
    ax.legend(fontsize=9, loc="upper left")
    return save_figure(fig, path)


def heading_time_figure(path: Path, title: str, estimates: dict[str, Trajectory],
                        errors: dict[str, np.ndarray], styles: dict[str, dict],
                        t0_ns: int) -> Path:
    """The absolute heading error of each version (degrees) against time since ``t0_ns``."""
    fig = _figure(ERROR_TIME_SIZE_IN)
    ax = fig.subplots()
    for v, err in errors.items():
        t = (estimates[v].t_ns - t0_ns) / names.NS_PER_S
        ok = np.isfinite(err)
        label = (f"{v}: median {np.median(err[ok]):.1f}°, 90% below "
                 f"{np.percentile(err[ok], 90):.1f}°") if ok.any() else f"{v}: no attitude"
        ax.plot(t, err, label=label, **styles[v])
    ax.set_ylim(0, 180)
    ax.set_yticks([0, 30, 60, 90, 120, 150, 180])
    ax.set_xlabel("time since the first sample (s)")
    ax.set_ylabel("absolute heading error (°)")
    ax.set_title(title, fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9, loc="upper left")
    return save_figure(fig, path)


def cdf_figure(path: Path, errors: dict[str, np.ndarray], styles: dict[str, dict]) -> Path:
    """CDF of the 2D position error of each version, every sample of every sequence."""
    fig = _figure(CDF_SIZE_IN)
    ax = fig.subplots()
    present = {v: e[np.isfinite(e)] for v, e in errors.items() if np.isfinite(e).any()}
    log = _log_scale(present.values())
    hi = max((float(np.percentile(e, 99.5)) for e in present.values()), default=1.0)
    hi = max(hi, 1e-2)
    grid = np.geomspace(min(_log_floor(present.values(), 2), hi / 10), hi, 1000) if log \
        else np.linspace(0.0, hi, 1000)
    for v, e in present.items():
        x, f = metrics.error_cdf(e, grid)
        ax.plot(x, f, label=f"{v}: median {np.median(e):.2f} m, 90% below "
                f"{np.percentile(e, 90):.2f} m", **styles[v])
    if log:
        ax.set_xscale("log")
    ax.set_xlim(grid[0], grid[-1])
    ax.set_ylim(0, 1.0)
    ax.set_xlabel("2D position error (m, log scale)" if log else "2D position error (m)")
    ax.set_ylabel("share of samples with a smaller error")
    n = sum(e.size for e in present.values()) // max(len(present), 1)
    ax.set_title(f"Error CDF over every sample of every sequence (~{n:,} samples a version)",
                 fontsize=11)
    ax.grid(True, which="both" if log else "major", alpha=0.3)
    if present:
        ax.legend(fontsize=9, loc="best")
    else:
        ax.text(0.5, 0.5, "no errors to show (no ground truth)", ha="center",
                transform=ax.transAxes)
    return save_figure(fig, path)


def sequence_title(ev: SequenceEval) -> str:
    s = ev.seq
    parts = [f"{s.seq_id}: {s.user}, {s.attachment}, {s.activity}, {s.device}"]
    if ev.gt is not None and ev.gt.t_ns.size:
        dur = (ev.gt.t_ns[-1] - ev.gt.t_ns[0]) / names.NS_PER_S
        parts.append(f"{dur:.1f} s")
    else:
        parts.append("no ground truth")
    return " · ".join(parts)


def sequence_plots(out: Path, ev: SequenceEval, styles: dict[str, dict],
                   error_time: bool = True, heading: str = "") -> list[Path]:
    """``traj-<seq_id>.png`` and (with ground truth) ``error-time-<seq_id>.png`` in ``out``;
    ``heading`` goes before the sequence in the titles."""
    ate = {m.version: m.ate_m for m in ev.metrics}
    title = f"{heading}{sequence_title(ev)}"
    est = {v: ev.estimates[v] for v in styles if v in ev.estimates}
    paths = [trajectory_figure(out / names.report_traj_plot(ev.seq.seq_id), title, ev.gt, est,
                               styles, ev.errors, ate)]
    if error_time and ev.gt is not None and ev.errors:
        errs = {v: ev.errors[v] for v in styles if v in ev.errors}
        paths.append(error_time_figure(out / names.report_error_time_plot(ev.seq.seq_id),
                                       f"2D position error against time · {title}", est, errs,
                                       styles, int(ev.gt.t_ns[0])))
        heads = {v: ev.heading_errors[v] for v in styles if v in ev.heading_errors}
        if any(np.isfinite(h).any() for h in heads.values()):
            paths.append(heading_time_figure(
                out / names.report_heading_time_plot(ev.seq.seq_id),
                f"Heading error against time · {title}", est, heads, styles,
                int(ev.gt.t_ns[0])))
    return paths


# --- Markdown -----------------------------------------------------------------------------------------
_COVER = {f for f, _ in COVERAGE_METRICS}


def fmt_metric(field: str, value: float) -> str:
    """A metric as the tables print it: metres with 3 decimals, drift in % with 2, degrees
    with 1, the 2-sigma cover in % with 1; the covariance's figures blank where there is none."""
    if value is None or not math.isfinite(value):
        return "" if field in _COVER else MISSING
    if field == "drift":
        return f"{100.0 * value:.2f}"
    if field == "cover_2sigma":
        return f"{100.0 * value:.1f}"
    if field.endswith("_deg"):
        return f"{value:.1f}"
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:.0f}"


def _best(field: str, values: list[float]) -> set[int]:
    """Indices of the lowest value as printed (ties all count)."""
    shown = [fmt_metric(field, v) for v in values]
    nums = [float(s) for s in shown if s != MISSING]
    if len(nums) < 2:
        return set()
    low = min(nums)
    return {i for i, s in enumerate(shown) if s != MISSING and float(s) == low}


def _cells(field: str, values: list[float]) -> list[str]:
    best = set() if field in _COVER else _best(field, values)  # lowest is not best there
    return [f"**{fmt_metric(field, v)}**" if i in best else fmt_metric(field, v)
            for i, v in enumerate(values)]


def _row(cells: Iterable[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _esc(text: str) -> str:
    return text.replace("|", "\\|")


def _short(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _group_label(group: tuple[str, str, str, str]) -> str:
    return " · ".join(group)


TRUTH_PRIORS_NOTE = (
    "**Not honest: {v}** was fed the ground-truth position priors of every window after t0 "
    "(`riotlog infer RUN --priors truth`, the RIOT paper's test-time protocol as its figures "
    "suggest); it shows what the priors give, not what the model does alone, and is not "
    "comparable with the honest versions.")
STATIONARY_NOTE = (
    "**The stationary baseline** ({v}) never moves from the first pose. In the Vicon room "
    "(about 3 × 5.5 m, loops) it scores an ATE of a few metres and a final drift near 0% "
    "by construction; its RTE at 1 s is the walking speed. A model is only useful where it "
    "beats it, and RTE separates methods better than ATE here.")
NO_STATIONARY_NOTE = (
    "**The stationary baseline is not in these logs** (no {topic}): the numbers below "
    "have no floor to compare with. In this room standing still scores an ATE of about 3 m "
    "and a drift near 0%; write it into the logs (riotlog.odometry.baselines.stationary) and "
    "evaluate again.")


MIXED_GT_NOTE = (
    "**Two ground-truth sources** (vicon, tango): the small Vicon room (about 3 × 5.5 m, "
    "loops) and the large-scale Tango walks (tens of metres) give ATEs that are not "
    "comparable, so the table groups them apart and gives each its own weighted mean; the "
    "last row mixes them.")


def table_order(sequences: list) -> list:
    """Sequences as the tables list them: by ground-truth source, user, attachment, activity,
    device, then id."""
    return sorted(sequences, key=lambda s: (s.gt_source, s.group, s.seq_id))


def metrics_table_lines(result: EvalResult) -> list[str]:
    """The paper's Table 1 turned so that a row is a sequence: rows grouped under
    user · attachment · activity · device, columns version x (ATE, RTE, drift)."""

    vs = result.versions
    head = ["Sequence", "Time (s)", "GT distance (m)"]
    head += [f"{_esc(v)} {h}" for v in vs for _, h in TABLE_METRICS]
    lines = [_row(head), _row(["---"] + ["--:"] * (len(head) - 1))]
    by = {(m.seq_id, m.version): m for m in result.metrics}
    blank = [""] * (len(head) - 1)
    group = None
    source = None
    mixed = len({s.gt_source for s in result.sequences}) > 1
    for s in table_order(result.sequences):
        if mixed and s.gt_source != source:
            source, group = s.gt_source, None
            lines.append(_row([f"**ground truth: {_esc(source)}**", *blank]))
        if s.group != group:
            group = s.group
            lines.append(_row([f"**{_esc(_group_label(group))}**", *blank]))
        ms = [by[(s.seq_id, v)] for v in vs]
        dur = max(m.duration_s for m in ms)
        dist = next((m.distance_m for m in ms if math.isfinite(m.distance_m)), math.nan)
        no_gt = s.seq_id in result.no_ground_truth
        cells = [_esc(s.seq_id), f"{dur:.1f}", "no ground truth" if no_gt else
                 f"{dist:.1f}" if math.isfinite(dist) else MISSING]
        per = {f: _cells(f, [getattr(m, f) for m in ms]) for f, _ in TABLE_METRICS}
        cells += [per[f][i] for i in range(len(vs)) for f, _ in TABLE_METRICS]
        lines.append(_row(cells))
    def weighted_row(label: str, ms: list, means: dict[str, dict[str, float]]) -> str:
        t, d = _totals(ms)
        per = {f: _cells(f, [means[v][f] for v in vs]) for f, _ in TABLE_METRICS}
        return _row([label, f"{t:.1f}", f"{d:.1f}",
                     *(per[f][i] for i in range(len(vs)) for f, _ in TABLE_METRICS)])

    for src, means in result.weighted_by_source.items():
        ids = {s.seq_id for s in result.sequences if s.gt_source == src}
        lines.append(weighted_row(f"**Weighted mean, {_esc(src)}**",
                                  [m for m in result.metrics if m.seq_id in ids], means))
    lines.append(weighted_row("**Weighted mean** (time, distance: totals)", result.metrics,
                              result.weighted))
    return lines


def _totals(ms: list) -> tuple[float, float]:
    """Time and ground-truth distance of the sequences of ``ms`` (each counted once)."""
    dur: dict[str, float] = {}
    dist: dict[str, float] = {}
    for m in ms:
        dur[m.seq_id] = max(dur.get(m.seq_id, 0.0), m.duration_s)
        if math.isfinite(m.distance_m):
            dist.setdefault(m.seq_id, m.distance_m)
    return sum(dur.values()), sum(dist.values())


def _weighted_table(vs: list[str], means: dict[str, dict[str, float]],
                    fields: list[tuple[str, str]]) -> list[str]:
    """A row a version, its weighted ``means`` of ``fields`` (name, header)."""
    lines = [_row(["Version", *(h for _, h in fields)]), _row(["---", *(["--:"] * len(fields))])]
    cols = {f: _cells(f, [means[v][f] for v in vs]) for f, _ in fields}
    lines += [_row([f"`{_esc(v)}`", *(cols[f][i] for f, _ in fields)]) for i, v in enumerate(vs)]
    return lines


def heading_table_lines(result: EvalResult) -> list[str]:
    """A row a sequence, columns version x (heading median, heading p90), degrees; then the
    weighted mean. A version without attitude (or a log without ground truth) shows –."""
    vs = result.versions
    head = ["Sequence", *(f"{_esc(v)} {h}" for v in vs for _, h in HEADING_METRICS)]
    lines = [_row(head), _row(["---"] + ["--:"] * (len(head) - 1))]
    by = {(m.seq_id, m.version): m for m in result.metrics}
    for s in table_order(result.sequences):
        ms = [by[(s.seq_id, v)] for v in vs]
        per = {f: _cells(f, [getattr(m, f) for m in ms]) for f, _ in HEADING_METRICS}
        lines.append(_row([_esc(s.seq_id),
                           *(per[f][i] for i in range(len(vs)) for f, _ in HEADING_METRICS)]))
    per = {f: _cells(f, [result.weighted[v][f] for v in vs]) for f, _ in HEADING_METRICS}
    lines.append(_row(["**Weighted mean**",
                       *(per[f][i] for i in range(len(vs)) for f, _ in HEADING_METRICS)]))
    return lines


def has_covariance(result: EvalResult) -> bool:
    """Whether any version of the evaluation gives a covariance (a finite 2-sigma cover)."""
    return any(math.isfinite(m.cover_2sigma) for m in result.metrics)


def cover_table_lines(result: EvalResult) -> list[str]:
    """A row a sequence, columns version x (2-sigma cover, x-y sigma), blank for versions
    without a covariance; then the weighted means, each ground-truth source's first."""
    vs = result.versions
    head = ["Sequence", *(f"{_esc(v)} {h}" for v in vs for _, h in COVERAGE_METRICS)]
    lines = [_row(head), _row(["---"] + ["--:"] * (len(head) - 1))]
    by = {(m.seq_id, m.version): m for m in result.metrics}

    def cells(values: dict[str, dict[str, float]]) -> list[str]:
        return [fmt_metric(f, values[v][f]) for v in vs for f, _ in COVERAGE_METRICS]

    for s in table_order(result.sequences):
        lines.append(_row([_esc(s.seq_id), *cells(
            {v: {f: getattr(by[(s.seq_id, v)], f) for f, _ in COVERAGE_METRICS} for v in vs})]))
    for src, means in result.weighted_by_source.items():
        lines.append(_row([f"**Weighted mean, {_esc(src)}**", *cells(means)]))
    lines.append(_row(["**Weighted mean**", *cells(result.weighted)]))
    return lines


COVER_NOTE = (
    "**2σ cover**: the share of samples whose true x-y position lies inside the estimate's "
    "2-sigma ellipse, the x-y block Σ of its covariance (`/est/V/covariance`): the squared "
    "Mahalanobis distance dᵀ Σ⁻¹ d of the x-y error d at most {chi2:.2f} (chi-square, 2 "
    "degrees of freedom, 95.45%). A covariance that is right covers 95.45%; less: the estimate is "
    "surer than it should be; more: too careful. A singular Σ (the first pose's zero) covers "
    "a sample only where its error is 0. **σ x-y**: the median over the samples of "
    "sqrt((Σxx + Σyy) / 2), how wide the ellipse is: one that covers everything by being huge "
    "says nothing. Blank: the version gives no covariance. The weighted cover is the share "
    "over every sample of those sequences.")


HEADING_NOTE = (
    "**Heading error**: the absolute difference, in degrees, between the heading of each "
    "version's attitude and the ground truth's (Vicon marker), each the twist about world z "
    "of its swing-twist split (`riotlog.geometry.heading`: no Euler yaw, no gimbal lock with "
    "the phone upright); median and 90th percentile over the sequence's samples. The "
    "stationary baseline holds the first attitude. Where the heading came from (CoreMotion, "
    "gyro, magnetometer-aided filter) is in each version's record below.")


def _rel(path: Path, base: Path) -> str:
    try:
        return path.relative_to(base).as_posix()
    except ValueError:
        return path.as_posix()


def evaluation_markdown(result: EvalResult) -> str:

    vs = result.versions
    per_seq: dict[str, int] = {}
    for m in result.metrics:
        per_seq[m.seq_id] = max(per_seq.get(m.seq_id, 0), m.repaired_rows)
    repaired = sum(per_seq.values())
    where = (f"the sequences with windows labelled `{result.part}` in split `{result.split}`"
             if result.split else "every sequence of the lake")
    out = [f"# Evaluation: {len(vs)} versions on {len(result.sequences)} sequences", "",
           f"Lake `{stage.shown(str(result.lake))}`, {where}. Written {result.created} by riotlog {__version__}.",
           "",
           (f"Metrics in the x-y plane (as the RIOT paper's Table 1), against the ground truth "
           f"after `riotlog.eval.metrics.repair_jumps` (Vicon outliers interpolated: {repaired} rows "
           f"over all sequences; the logs keep the original). ATE and RTE in metres, RTE over "
           f"Δt = {metrics.RTE_DELTA_S:g} s; drift is the final 2D error over the distance the ground "
           f"truth travelled, in %. **Bold**: the lowest of the row. The weighted mean weighs "
           f"each sequence by its number of samples; a sequence without a value is left out "
           f"of its mean."), ""]
    for v in truth_prior_versions(result.estimate_info):
        out += [TRUTH_PRIORS_NOTE.format(v=f"`{_esc(v)}`"), ""]
    if result.stationary:
        out += [STATIONARY_NOTE.format(v=f"`{names.VERSION_STATIONARY}`"), ""]
    else:
        out += [NO_STATIONARY_NOTE.format(topic=f"`{names.topic_est_pose(names.VERSION_STATIONARY)}`"),
                ""]
    out += ["## Metrics per sequence", ""]
    if len({s.gt_source for s in result.sequences}) > 1:
        out += [MIXED_GT_NOTE, ""]
    out += metrics_table_lines(result)
    out += ["", (f"The same numbers, and more (mean, median and 90th-percentile error), are "
                 f"in [`{names.REPORT_METRICS}`]({names.REPORT_METRICS})."), ""]
    out += ["## Heading error per sequence", "", HEADING_NOTE, ""]
    out += heading_table_lines(result)
    out += [""]
    cover = has_covariance(result)
    if cover:
        out += ["## How sure the estimates are", "", COVER_NOTE.format(chi2=metrics.COVER_CHI2),
                ""]
        out += cover_table_lines(result)
        out += [""]
    out += ["## Weighted means", ""]
    fields = [("ate_m", "ATE (m)"), ("rte_m", "RTE (m)"), ("drift", "drift (%)"),
              ("mean_error_m", "mean error (m)"), ("median_error_m", "median error (m)"),
              ("p90_error_m", "90% error (m)"), *HEADING_METRICS,
              *(COVERAGE_METRICS if cover else ())]
    out += _weighted_table(vs, result.weighted, fields)
    for src, means in result.weighted_by_source.items():
        out += ["", f"Ground truth {_esc(src)} only:", ""]
        out += _weighted_table(vs, means, fields)
    out += ["", "## Versions", ""]
    for v in vs:
        info = result.estimate_info.get(v)
        desc = ", ".join(f"{k}={_short(val)}" for k, val in sorted(info.items())) if info \
            else "no riotlog.estimate record"
        out.append(f"- `{v}`: {_esc(desc)}")
    if result.notes:
        out += ["", "## Notes", ""]
        for seq_id, ns in result.notes.items():
            out.append(f"- `{seq_id}`: " + "; ".join(ns))
    if result.plots:
        out += ["", "## Plots", ""]
        if "cdf" in result.paths:
            out += ["CDF of the 2D position error, every sample of every sequence:", "",
                    f"![error CDF]({_rel(result.paths['cdf'], result.out)})", ""]
        out += [("Per sequence: the ground truth and every version, the whole path and its "
                 "first and last minute (dots: where each span starts), then the error "
                 "and the heading error against time."), ""]
        for s in table_order(result.sequences):
            traj = result.out / names.report_traj_plot(s.seq_id)
            et = result.out / names.report_error_time_plot(s.seq_id)
            ht = result.out / names.report_heading_time_plot(s.seq_id)
            out.append(f"### {s.seq_id}")
            out.append("")
            if traj in result.plots:
                out.append(f"![trajectories of {s.seq_id}]({_rel(traj, result.out)})")
            if et in result.plots:
                out.append(f"![error against time of {s.seq_id}]({_rel(et, result.out)})")
            if ht in result.plots:
                out.append(f"![heading error against time of {s.seq_id}]({_rel(ht, result.out)})")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


COVER_HEADER = "2σ cover (%) / σ x-y (m)"


def weighted_lines(versions: list[str], weighted: dict[str, dict[str, float]]) -> list[str]:
    """Plain-text lines of the weighted means, for the CLI; where any version gives a
    covariance, its 2-sigma cover and x-y sigma too (blank for the versions without)."""
    w = max([len(v) for v in versions] + [len("version")])
    cover = any(math.isfinite(weighted[v].get("cover_2sigma", math.nan)) for v in versions)
    lines = [f"{'version':<{w}}  {'ATE (m)':>9}  {'RTE (m)':>9}  {'drift (%)':>9}  "
             f"{'heading med/p90 (°)':>19}" + (f"  {COVER_HEADER}" if cover else "")]
    for v in versions:
        m = weighted[v]
        head = (f"{fmt_metric('heading_median_deg', m['heading_median_deg'])} / "
                f"{fmt_metric('heading_p90_deg', m['heading_p90_deg'])}")
        line = (f"{v:<{w}}  {fmt_metric('ate_m', m['ate_m']):>9}  "
                f"{fmt_metric('rte_m', m['rte_m']):>9}  {fmt_metric('drift', m['drift']):>9}  "
                f"{head:>19}")
        if cover and math.isfinite(m["cover_2sigma"]):
            sure = (f"{fmt_metric('cover_2sigma', m['cover_2sigma'])} / "
                    f"{fmt_metric('sigma_xy_m', m['sigma_xy_m'])}")
            line += f"  {sure:>{len(COVER_HEADER)}}"
        lines.append(line)
    return lines


# --- diff -----------------------------------------------------------------------------------------
def fmt_change(field: str, change: float, pct: float) -> tuple[str, str]:
    """(absolute change, % change) as diff.md prints them."""
    if not math.isfinite(change):
        return MISSING, MISSING
    a = (f"{100 * change:+.2f}" if field == "drift" else
         f"{change:+.1f}" if field.endswith("_deg") else f"{change:+.3f}")
    p = MISSING if not math.isfinite(pct) and not math.isinf(pct) else (
        "+inf" if pct == math.inf else f"{pct:+.1f}")
    return a, p


def diff_markdown(result: DiffResult) -> str:

    a, b = result.version_a, result.version_b
    verdict = "FAILED" if result.failed else "passed"
    out = [f"# Diff: `{b}` against `{a}`", "",
           f"Lake `{stage.shown(str(result.lake))}`, {len(result.sequences)} sequences"
           + (f" (windows labelled `{result.part}` in split `{result.split}`)" if result.split
              else "") + f". Written {result.created} by riotlog {__version__}.", "",
           f"**Gate {verdict}**: {result.reason}", "",
           (f"A change is worse when `{b}` is higher than `{a}` by more than "
           f"{result.tolerance_pct:g}% of `{a}`'s value (every metric is lower-is-better). "
           "Metrics as in `riotlog evaluate`: x-y plane, repaired ground truth, drift in %, "
           "heading error in degrees (median and 90th percentile over the sequence)."),
           "", "## Weighted means", "",
           _row(["Metric", f"`{_esc(a)}`", f"`{_esc(b)}`", "change", "change (%)", "verdict"]),
           _row(["---", "--:", "--:", "--:", "--:", ":-:"])]
    for f, h in DIFF_METRICS:
        wa, wb = result.weighted[a][f], result.weighted[b][f]
        ch, pct = fmt_change(f, *result.weighted_change[f])
        flag = "**worse**" if f in result.worse_weighted else (
            "" if math.isnan(result.weighted_change[f][1]) else "ok")
        out.append(_row([h, fmt_metric(f, wa), fmt_metric(f, wb), ch, pct, flag]))
    out += ["", "## Per sequence", "",
            (f"Each cell: `{_esc(a)}` → `{_esc(b)}` (change %); **bold**: worse beyond the "
             "tolerance."), ""]
    head = ["Sequence", *(h for _, h in DIFF_METRICS)]
    out += [_row(head), _row(["---", *(["--:"] * len(DIFF_METRICS))])]
    by = {(r.seq_id, r.metric): r for r in result.rows}
    for s in table_order(result.sequences):
        cells = [_esc(s.seq_id)]
        for f, _ in DIFF_METRICS:
            r = by[(s.seq_id, f)]
            _, pct = fmt_change(f, r.change, r.change_pct)
            text = f"{fmt_metric(f, r.a)} → {fmt_metric(f, r.b)} ({pct})"
            cells.append(f"**{text}**" if r.worse else text)
        out.append(_row(cells))
    out.append("")
    if result.worse_sequences:
        out.append(f"Worse beyond {result.tolerance_pct:g}% in at least one metric: "
                   + ", ".join(f"`{s}`" for s in result.worse_sequences) + ".")
    else:
        out.append(f"No sequence is worse beyond {result.tolerance_pct:g}% in any metric.")
    if result.notes:
        out += ["", "## Notes", ""]
        out += [f"- `{s}`: " + "; ".join(ns) for s, ns in result.notes.items()]
    if result.plots:
        out += ["", "## Plots", "",
                (f"Per sequence: the ground truth, `{_esc(a)}` and `{_esc(b)}`, the whole "
                 "path and its first and last minute."), ""]
        for p in result.plots:
            out += [f"![{p.stem}]({_rel(p, result.out)})", ""]
    return "\n".join(out).rstrip() + "\n"
