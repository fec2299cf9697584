"""The results of an evaluation and of a diff: what :mod:`riotlog.eval.evaluate` and
:mod:`riotlog.eval.diff` compute and :mod:`riotlog.eval.report` renders.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from riotlog.schemas import names

from riotlog.eval.metrics import SequenceMetrics

#: the metrics the report tables show, in order, with their headers
TABLE_METRICS = (("ate_m", "ATE (m)"), ("rte_m", "RTE (m)"), ("drift", "drift (%)"))
#: the heading error's metrics, with their headers (a table of their own in the report)
HEADING_METRICS = (("heading_median_deg", "heading median (°)"),
                   ("heading_p90_deg", "heading p90 (°)"))
#: how sure the estimates are, where they give a covariance (metrics.COVER_FIELDS, with their
#: headers; blank for versions without)
COVERAGE_METRICS = (("cover_2sigma", "2σ cover (%)"), ("sigma_xy_m", "σ x-y (m)"))
#: the fields of SequenceMetrics averaged over sequences (weighted by n_samples: the
#: weighted cover_2sigma is the share of all their samples)
WEIGHTED_FIELDS = ("ate_m", "rte_m", "drift", "mean_error_m", "median_error_m", "p90_error_m",
                   "heading_median_deg", "heading_p90_deg", "cover_2sigma", "sigma_xy_m")
#: the metrics compared and gated, with their headers
DIFF_METRICS = TABLE_METRICS + HEADING_METRICS


# --- an evaluation ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SequenceInfo:
    """A sequence of the lake as the report groups it (the variables of the paper's Table 1)."""

    seq_id: str
    user: str
    attachment: str
    activity: str
    device: str
    log: Path  #: the sequence's MCAP log (absolute, or relative to the working folder)
    windows: int = 0  #: windows of the sequence in the lake
    windows_in_part: int | None = None  #: of them labelled ``part`` in the split; None: no split
    gt_source: str = names.GT_VICON  #: vicon (small room) or tango (large scale)

    @property
    def group(self) -> tuple[str, str, str, str]:
        return (self.user, self.attachment, self.activity, self.device)


@dataclass
class Trajectory:
    t_ns: np.ndarray  #: (n,) int64 ns
    pos: np.ndarray  #: (n, 3) m, world frame


@dataclass
class SequenceEval:
    """One sequence's metrics and the arrays its plots need."""

    seq: SequenceInfo
    gt: Trajectory | None  #: the repaired ground truth; None: the log has none
    estimates: dict[str, Trajectory]  #: version -> its estimate (the versions the log has)
    errors: dict[str, np.ndarray]  #: version -> (m,) m 2D error at the estimate's samples
    metrics: list[SequenceMetrics]  #: one a version asked for, NaN where none
    notes: list[str] = field(default_factory=list)  #: what a reader should know
    row_notes: dict[str, str] = field(default_factory=dict)  #: version -> why its row is NaN
    estimate_info: dict[str, dict[str, str]] = field(default_factory=dict)  #: riotlog.estimate records
    #: version -> (m,) degrees, absolute heading error at the estimate's samples
    heading_errors: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class EvalResult:
    lake: Path
    out: Path
    versions: list[str]  #: in report order: the stationary baseline first when present
    metrics: list[SequenceMetrics]  #: one a (sequence, version), sequences in table order
    weighted: dict[str, dict[str, float]]  #: version -> WEIGHTED_FIELDS name -> mean
    sequences: list[SequenceInfo]
    notes: dict[str, list[str]]  #: seq_id -> notes (no ground truth, missing version, ...)
    row_notes: dict[tuple[str, str], str]  #: (seq_id, version) -> why the row is NaN
    estimate_info: dict[str, dict[str, str]]  #: version -> its riotlog.estimate record (first seen)
    split: str | None
    part: str
    stationary: bool  #: whether the stationary baseline is among the versions
    paths: dict[str, Path]  #: "metrics", "report", "cdf" (when plotted) -> file
    plots: list[Path]  #: every PNG written
    created: str  #: UTC time of the run, ISO 8601
    no_ground_truth: list[str] = field(default_factory=list)  #: seq_ids whose log has none
    #: ground-truth source -> version -> WEIGHTED_FIELDS name -> mean, over that source's
    #: sequences; empty unless the sequences have more than one source
    weighted_by_source: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        return self.paths["report"]


# --- a diff -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class DiffRow:
    seq_id: str
    metric: str  #: a DIFF_METRICS field: ate_m, rte_m, drift, heading_median_deg, heading_p90_deg
    a: float
    b: float
    change: float  #: b - a, in the metric's unit (drift: a share, 0.01 = 1 point of %)
    change_pct: float  #: (b - a) / a * 100; NaN where either is NaN
    worse: bool  #: change_pct > tolerance_pct


@dataclass
class DiffResult:
    lake: Path
    out: Path
    version_a: str
    version_b: str
    tolerance_pct: float
    split: str | None
    part: str
    sequences: list[SequenceInfo]
    metrics: list[SequenceMetrics]  #: A's and B's rows, sequence by sequence
    rows: list[DiffRow]  #: one a (sequence, metric)
    weighted: dict[str, dict[str, float]]  #: version -> metric -> weighted mean
    weighted_change: dict[str, tuple[float, float]]  #: metric -> (change, change %)
    worse_weighted: list[str]  #: weighted metrics of B worse beyond the tolerance
    worse_sequences: list[str]  #: sequences with any metric worse beyond the tolerance
    failed: bool  #: the gate: the CLI exits 1
    reason: str  #: one line saying why the gate failed or passed
    notes: dict[str, list[str]] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)  #: "table", "report" -> file
    plots: list[Path] = field(default_factory=list)
    created: str = ""


def truth_prior_versions(estimate_info: dict[str, dict[str, str]]) -> list[str]:
    """The versions whose ``riotlog.estimate`` record says they used the ground truth after
    t0 (``riotlog infer RUN --priors truth``): not honest, marked in every report."""
    return sorted(v for v, info in estimate_info.items() if info.get("priors") == "truth")
