"""Trajectory metrics of an estimate against the ground truth, in the x-y plane.

Everything here is plain numpy on arrays indexed by sample (row k at ``t_ns[k]``).
Positions are in metres in the world frame; only their first two columns (x, y) enter a
metric, so estimates and ground truth may be (n, 2) or (n, 3). As in the RIOT paper, the
height is left out: the walks are on a level floor, where z errors are far smaller and
would only blur the comparison.

- ATE (m): ``sqrt(mean_k ||p̂_k - p_k||^2)``.
- RTE (m) at Δt (1 s by default): ``sqrt(mean_k ||(p̂[k+Δ] - p̂[k]) - (p[k+Δ] - p[k])||^2)``.
- final drift: ``||p̂[-1] - p[-1]||`` over the 2D distance the ground truth travelled.
- the per-sample 2D position error and its empirical CDF.
- where the estimate gives its covariance: the share of samples whose true x-y position lies
  inside its 2-sigma ellipse (:func:`cover_2sigma`; 95.45% when the covariance is right) and
  the median width of that ellipse (:func:`sigma_xy_median`).
- the absolute heading error (degrees; median and 90th percentile over the sequence) of an
  estimate's attitude: the difference of the headings of the estimated and the true marker
  attitude, each the twist about world z of its swing-twist split
  (:func:`riotlog.geometry.heading`: no Euler yaw, so no gimbal lock with the phone upright).

The ground truth used for metrics first has its Vicon outliers repaired (:func:`repair_jumps`);
the log and the tables keep the original. Inputs are never modified.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields

import numpy as np
import pyarrow as pa

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.schemas import names
from riotlog.schemas.tables import METRICS_SCHEMA

# --- constants of the Vicon repair (see repair_jumps) ------------------------------------
#: Rows (2 s at 100 Hz): a stretch between jumps longer than this is always taken as the
#: true track, and no more rows than this are interpolated in one gap.
REPAIR_MAX_ROWS = 2 * names.SYN_RATE_HZ
#: m/s: the fastest the phone is taken to travel (OxIOD's running is about 2.4 m/s); the
#: track before and after a repaired run may be this far apart per row of the run.
REPAIR_MAX_SPEED_MPS = 3.0
#: RTE interval used throughout (the paper's Δt)
RTE_DELTA_S = 1.0


def _xy(a: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] < 2:
        raise RiotlogError(f"{what}: expected positions of shape (n, 2) or (n, 3), got {a.shape}")
    return a[:, :2]


def _pair(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e, g = _xy(est, "estimate"), _xy(gt, "ground truth")
    if e.shape[0] != g.shape[0]:
        raise RiotlogError(f"estimate has {e.shape[0]} samples but the ground truth has "
                           f"{g.shape[0]}: they must be sampled on the same clock")
    return e, g


# --- repairing the ground truth -------------------------------------------------------------
@dataclass(frozen=True)
class RepairedTrack:
    """The result of :func:`repair_jumps`."""

    pos: np.ndarray  #: (n, d) m, the repaired positions (a new array)
    repaired: np.ndarray  #: (n,) bool, rows replaced by interpolation
    kept_jumps: int  #: steps > VICON_JUMP_M left in ``pos`` (taken as real)

    @property
    def n_repaired(self) -> int:
        return int(self.repaired.sum())


def repair_jumps(pos: np.ndarray, flags: np.ndarray) -> RepairedTrack:
    """Repair the Vicon outliers of ``pos`` (n, d) m; ``flags`` (n,) holds the FLAG_* bits.

    A *jump* is a row whose step from the previous row exceeds ``VICON_JUMP_M`` (over all
    d columns, as ingest measures it) or that is flagged ``FLAG_VICON_JUMP``. The jumps cut
    the track into *segments*: runs of rows with no jump inside. A run of repeated rows
    (equal to the previous row, or flagged ``FLAG_VICON_REPEAT``) that ends at a jump is
    cut off as a segment of its own: the Vicon held its last value while it lost the
    marker (the first row of the frozen value is the last real one).

    Segments longer than ``REPAIR_MAX_ROWS`` (2 s), and the first and the last segment,
    are *anchors*: always good, never changed. Between two consecutive anchors, the short
    segments kept as good are the choice that keeps the most rows such that every two
    consecutive good segments are *consistent*: the last row ``a`` of one and the first
    row ``b`` of the next satisfy ``|p[b] - p[a]| <= max(VICON_JUMP_M,
    REPAIR_MAX_SPEED_MPS * (b - a) / SYN_RATE_HZ)`` with at most REPAIR_MAX_ROWS rows
    between them. Two segments either side of a step above VICON_JUMP_M are never
    consistent, so of an outlier and the track around it only one side can stay. The
    rows of the short segments not kept are bad. A single-frame outlier (out by more than VICON_JUMP_M and
    back at once, its two neighbours within VICON_JUMP_M of each other) is the simplest
    case: a one-row segment between two consistent ones.

    Bad rows are replaced, column by column, by linear interpolation in the row index
    between the last good row before and the first good row after them (both exist: the
    ends are anchors). Where no consistent choice exists between two anchors (a real jump,
    or a wrong stretch longer than 2 s), that stretch is left as it is; its jumps are
    counted in ``kept_jumps``. Noise and jitter below VICON_JUMP_M are never touched.
    """
    p = np.array(pos, dtype=np.float64, copy=True)
    if p.ndim != 2:
        raise RiotlogError(f"positions: expected shape (n, d), got {p.shape}")
    f = np.asarray(flags)
    n = p.shape[0]
    if f.shape != (n,) or not np.issubdtype(f.dtype, np.integer):
        raise RiotlogError(f"flags: expected integer FLAG_* bits of shape ({n},) to match the "
                           f"positions, got {f.dtype} {f.shape}")
    bad = np.zeros(n, dtype=bool)
    if n < 3:
        return RepairedTrack(p, bad, _count_jumps(p))
    step = np.zeros(n)
    step[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1)
    jump = (step > names.VICON_JUMP_M) | ((f & names.FLAG_VICON_JUMP) != 0)
    jump[0] = False
    repeat = np.zeros(n, dtype=bool)
    repeat[1:] = (p[1:] == p[:-1]).all(axis=1)
    repeat |= (f & names.FLAG_VICON_REPEAT) != 0
    repeat[0] = False

    starts = _segment_starts(jump, repeat)
    ends = np.append(starts[1:] - 1, n - 1)  # inclusive
    anchors = np.flatnonzero((ends - starts + 1) > REPAIR_MAX_ROWS)
    anchors = np.unique(np.r_[0, anchors, len(starts) - 1])

    def consistent(a: int, b: int) -> bool:
        """Rows a < b may both lie on the true track: close enough for b - a rows."""
        if b - a - 1 > REPAIR_MAX_ROWS:
            return False
        bound = max(names.VICON_JUMP_M, REPAIR_MAX_SPEED_MPS * (b - a) / names.SYN_RATE_HZ)
        return bool(np.linalg.norm(p[b] - p[a]) <= bound)

    for x, y in zip(anchors[:-1].tolist(), anchors[1:].tolist()):
        chain = _best_chain(x, y, starts, ends, consistent)
        for u, v in itertools.pairwise(chain):  # interpolate between good segments
            a, b = int(ends[u]), int(starts[v])
            if b - a > 1:
                w = (np.arange(a + 1, b) - a)[:, None] / (b - a)
                p[a + 1:b] = (1.0 - w) * p[a] + w * p[b]
                bad[a + 1:b] = True
    return RepairedTrack(p, bad, _count_jumps(p))


def _segment_starts(jump: np.ndarray, repeat: np.ndarray) -> np.ndarray:
    """First rows of the segments: row 0, every jump, and the first repeated row of a run
    of repeats that ends at a jump."""
    cuts = {0, *np.flatnonzero(jump).tolist()}
    for i in np.flatnonzero(jump).tolist():
        first = i - 1
        while first > 0 and repeat[first]:
            first -= 1
        if first < i - 1:  # rows first+1 .. i-1 repeat row first
            cuts.add(first + 1)
    return np.array(sorted(cuts), dtype=np.int64)


def _best_chain(x: int, y: int, starts: np.ndarray, ends: np.ndarray,
                consistent: Callable[[int, int], bool]) -> list[int]:
    """The segments x < ... < y to keep as good between anchors x and y: the consistent
    chain keeping the most rows (dynamic programming over the segments between them), or
    every segment, unchanged, if there is none."""
    if y == x + 1:
        return [x, y]  # nothing between; a jump between two anchors is kept
    best = {x: 0}  # best[v]: most rows of the segments after x kept by a chain x .. v
    prev: dict[int, int] = {}
    for v in range(x + 1, y + 1):
        rows = 0 if v == y else int(ends[v] - starts[v] + 1)
        for u in range(v - 1, x - 1, -1):
            if starts[v] - ends[u] - 1 > REPAIR_MAX_ROWS:
                break
            if u not in best or not consistent(int(ends[u]), int(starts[v])):
                continue
            if v not in best or best[u] + rows > best[v]:
                best[v], prev[v] = best[u] + rows, u
    if y not in best:
        return list(range(x, y + 1))
    chain = [y]
    while chain[-1] != x:
        chain.append(prev[chain[-1]])
    return chain[::-1]


def _count_jumps(p: np.ndarray) -> int:
    if p.shape[0] < 2:
        return 0
    return int((np.linalg.norm(np.diff(p, axis=0), axis=1) > names.VICON_JUMP_M).sum())


# --- the metrics -----------------------------------------------------------------------------
def position_errors(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(n,) m: the 2D position error ``||p̂_k - p_k||`` of each sample
    (:func:`riotlog.geometry.position_error`, shapes checked; give it the repaired truth)."""
    e, g = _pair(est, gt)
    return geometry.position_error(e, g)


def ate(est: np.ndarray, gt: np.ndarray) -> float:
    """Absolute trajectory error, m: ``sqrt(mean_k ||p̂_k - p_k||^2)`` over x-y. NaN if empty."""
    e, g = _pair(est, gt)
    if e.shape[0] == 0:
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((e - g) ** 2, axis=1))))


def rte_lag(t_ns: np.ndarray, delta_s: float = RTE_DELTA_S) -> int:
    """Δ in samples: ``delta_s`` at the sequence's sample rate (median period of ``t_ns``)."""
    t = np.asarray(t_ns, dtype=np.int64)
    if t.shape[0] < 2:
        return 0
    period_ns = float(np.median(np.diff(t)))
    if period_ns <= 0:
        raise RiotlogError(f"t_ns: timestamps must increase (median period {period_ns} ns)")
    return max(1, round(delta_s * names.NS_PER_S / period_ns))


def rte(est: np.ndarray, gt: np.ndarray, t_ns: np.ndarray, delta_s: float = RTE_DELTA_S) -> float:
    """Relative trajectory error at Δt = ``delta_s`` s, m, over x-y:

    ``sqrt(mean_k ||(p̂[k+Δ] - p̂[k]) - (p[k+Δ] - p[k])||^2)`` for k = 0 .. n-Δ-1, with Δ
    = ``delta_s`` in samples at the rate of ``t_ns`` (:func:`rte_lag`; 100 at 100 Hz).
    The RIOT paper prints this with ``+`` between estimate and truth, ``(p̂[k+Δ] + p[k+Δ])
    - (p̂[k] + p[k])``, a sign typo (that would grow with the true motion even for a
    perfect estimate); the difference form above is the standard RTE and the one used.
    NaN if the sequence is not longer than Δ.
    """
    e, g = _pair(est, gt)
    if np.shape(t_ns) != (e.shape[0],):
        raise RiotlogError(f"t_ns: expected shape ({e.shape[0]},) to match the positions, "
                           f"got {np.shape(t_ns)}")
    lag = rte_lag(t_ns, delta_s)
    if lag == 0 or e.shape[0] <= lag:
        return float("nan")
    d = (e[lag:] - e[:-lag]) - (g[lag:] - g[:-lag])
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def distance(gt: np.ndarray) -> float:
    """Length of the path in the x-y plane, m."""
    g = _xy(gt, "positions")
    if g.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(g, axis=0), axis=1).sum())


def final_drift(est: np.ndarray, gt: np.ndarray) -> float:
    """Final 2D position error as a share of the 2D distance the ground truth travelled
    (0.05 = 5%). NaN if empty or the ground truth never moves."""
    e, g = _pair(est, gt)
    travelled = distance(g)
    if e.shape[0] == 0 or travelled <= 0.0:
        return float("nan")
    return float(position_errors(e[-1:], g[-1:])[0] / travelled)


def error_cdf(errors: np.ndarray, grid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Empirical CDF of errors (m), NaNs ignored: ``(x, F)`` with F(x) = share of errors <= x.

    Without ``grid``, x is the sorted errors and F = 1/m .. 1 (m errors, one step each);
    with it, x = ``grid`` and F the share at each grid value.
    """
    err = np.asarray(errors, dtype=np.float64).ravel()
    err = np.sort(err[~np.isnan(err)])
    m = err.shape[0]
    if grid is None:
        return err, np.arange(1, m + 1, dtype=np.float64) / max(m, 1)
    x = np.asarray(grid, dtype=np.float64)
    if m == 0:
        return x, np.full(x.shape, np.nan)
    return x, np.searchsorted(err, x, side="right") / m


def heading_errors(est_quat: np.ndarray, gt_quat: np.ndarray) -> np.ndarray:
    """(n,) degrees in [0, 180]: the absolute heading error of each sample, ``|wrap(heading(q̂)
    - heading(q))|`` with :func:`riotlog.geometry.heading` (the twist about world z; q and -q
    give the same). NaN where either attitude is not a finite, non-zero quaternion."""
    e = np.asarray(est_quat, dtype=np.float64)
    g = np.asarray(gt_quat, dtype=np.float64)
    if e.ndim != 2 or e.shape[1] != 4 or e.shape != g.shape:
        raise RiotlogError(f"attitudes: expected two (n, 4) quaternion arrays of the same "
                           f"shape, got {e.shape} and {g.shape}")
    ok = (np.isfinite(e).all(axis=1) & np.isfinite(g).all(axis=1)
          & (np.linalg.norm(e, axis=1) > 0) & (np.linalg.norm(g, axis=1) > 0))
    out = np.full(e.shape[0], np.nan)
    d = geometry.wrap_angle(geometry.heading(e[ok]) - geometry.heading(g[ok]))
    out[ok] = np.degrees(np.abs(d))
    return out


# --- how sure the estimate is: its covariance against its error -----------------------------
#: The Mahalanobis² bound of the x-y 2-sigma ellipse: the chi-square quantile with 2 degrees
#: of freedom at 95.45% (the share of a Gaussian within 2 sigma in one dimension),
#: ``-2 ln(1 - 0.9545) = 6.18``. An estimate whose covariance is right has this share of its
#: samples' true positions inside.
COVER_CHI2 = -2.0 * math.log(math.erfc(math.sqrt(2.0)))


def _cov_xy(cov: np.ndarray, n: int) -> np.ndarray:
    c = np.asarray(cov, dtype=np.float64)
    if c.ndim != 3 or c.shape[0] != n or c.shape[1] < 2 or c.shape[1] != c.shape[2]:
        raise RiotlogError(f"covariance: expected shape ({n}, 3, 3) or ({n}, 2, 2) to match "
                           f"the positions, got {c.shape}")
    return c[:, :2, :2]


def mahalanobis2_xy(est: np.ndarray, gt: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(n,): the squared Mahalanobis distance ``dᵀ Σ⁻¹ d`` of each sample's x-y error
    ``d = p̂ - p`` under the x-y block Σ of its covariance ``cov`` (n, 3, 3) m².

    A singular Σ (determinant not above 0: the first pose's zero, a degenerate ellipse) gives
    0 where the error is exactly 0 and infinity elsewhere: a point (or a line) covers only
    what lies on it, and the truth lies on a line with probability 0. NaN where the error is
    NaN."""
    e, g = _pair(est, gt)
    c = _cov_xy(cov, e.shape[0])
    d = e - g
    a, b, cc = c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]
    det = a * cc - b * b
    ok = np.isfinite(det) & (det > 0)
    dx, dy = d[:, 0], d[:, 1]
    out = np.full(e.shape[0], np.inf)
    out[ok] = (cc[ok] * dx[ok] ** 2 - 2.0 * b[ok] * dx[ok] * dy[ok]
               + a[ok] * dy[ok] ** 2) / det[ok]
    out[~ok & (dx == 0) & (dy == 0)] = 0.0
    out[np.isnan(dx) | np.isnan(dy)] = np.nan
    return out


def cover_2sigma(est: np.ndarray, gt: np.ndarray, cov: np.ndarray) -> float:
    """The share of samples whose true x-y position lies inside the estimate's 2-sigma
    ellipse: :func:`mahalanobis2_xy` ``<= COVER_CHI2`` (95.45% for a covariance that is
    right; a NaN error counts as outside). NaN if there are no samples."""
    m2 = mahalanobis2_xy(est, gt, cov)
    return float(np.mean(m2 <= COVER_CHI2)) if m2.size else float("nan")


def sigma_xy_median(cov: np.ndarray) -> float:
    """m: the median over the samples of :func:`riotlog.geometry.xy_sigma` (how wide the
    ellipse is: a huge one covers everything and says nothing). NaN if empty."""
    c = np.asarray(cov, dtype=np.float64)
    return float(np.median(geometry.xy_sigma(c))) if c.shape[0] else float("nan")


# --- per sequence, and over sequences --------------------------------------------------------
@dataclass(frozen=True)
class SequenceMetrics:
    """One estimate of one sequence against its repaired ground truth (x-y plane)."""

    seq_id: str
    version: str  #: the model version (or baseline name) that made the estimate
    n_samples: int
    duration_s: float  #: s
    distance_m: float  #: m, 2D length of the repaired ground-truth path
    ate_m: float  #: m
    rte_m: float  #: m, at Δt = RTE_DELTA_S
    drift: float  #: final error over distance_m (0.05 = 5%)
    mean_error_m: float  #: m
    median_error_m: float  #: m
    p90_error_m: float  #: m, 90th percentile of the 2D position error
    repaired_rows: int  #: ground-truth rows replaced by repair_jumps
    #: degrees, median of the absolute heading error (:func:`heading_errors`); NaN: no attitude
    heading_median_deg: float = float("nan")
    heading_p90_deg: float = float("nan")  #: degrees, its 90th percentile
    #: share of samples inside the 2-sigma x-y ellipse (:func:`cover_2sigma`); NaN: no covariance
    cover_2sigma: float = float("nan")
    sigma_xy_m: float = float("nan")  #: m, :func:`sigma_xy_median`; NaN: no covariance


def evaluate_sequence(seq_id: str, version: str, t_ns: np.ndarray, est: np.ndarray,
                      gt: np.ndarray, flags: np.ndarray, est_quat: np.ndarray | None = None,
                      gt_quat: np.ndarray | None = None,
                      est_cov: np.ndarray | None = None) -> SequenceMetrics:
    """All metrics of ``est`` (n, 2|3) m against ``gt`` (n, 3) m after :func:`repair_jumps`
    with ``flags`` (n,); ``t_ns`` (n,) int64 ns. With both attitudes ``est_quat`` and
    ``gt_quat`` (n, 4), the heading error too (the attitudes are not repaired); with the
    estimate's covariance ``est_cov`` (n, 3, 3) m², its 2-sigma coverage and x-y sigma."""
    t = np.asarray(t_ns, dtype=np.int64)
    track = repair_jumps(gt, flags)
    e, g = _pair(est, track.pos)
    if t.shape[0] != e.shape[0]:
        raise RiotlogError(f"{seq_id}: t_ns has {t.shape[0]} samples but the positions "
                           f"{e.shape[0]}")
    err = position_errors(e, g)
    stats = (np.mean(err), np.median(err), np.percentile(err, 90)) if err.size else (np.nan,) * 3
    head = (np.nan, np.nan)
    if est_quat is not None and gt_quat is not None:
        h = heading_errors(est_quat, gt_quat)
        h = h[np.isfinite(h)]
        if h.size:
            head = (float(np.median(h)), float(np.percentile(h, 90)))
    cover = (float("nan"), float("nan"))
    if est_cov is not None:
        _cov_xy(est_cov, e.shape[0])
        cover = (cover_2sigma(e, g, est_cov), sigma_xy_median(est_cov))
    return SequenceMetrics(
        seq_id=seq_id, version=version, n_samples=int(e.shape[0]),
        duration_s=float(t[-1] - t[0]) / names.NS_PER_S if t.size else 0.0,
        distance_m=distance(g), ate_m=ate(e, g), rte_m=rte(e, g, t), drift=final_drift(e, g),
        mean_error_m=float(stats[0]), median_error_m=float(stats[1]),
        p90_error_m=float(stats[2]), repaired_rows=track.n_repaired,
        heading_median_deg=head[0], heading_p90_deg=head[1], cover_2sigma=cover[0],
        sigma_xy_m=cover[1])


#: the fields of SequenceMetrics a covariance gives: NaN in Python, null in the tables, without one
COVER_FIELDS = ("cover_2sigma", "sigma_xy_m")
_NUMERIC = tuple(f.name for f in fields(SequenceMetrics) if f.name not in ("seq_id", "version"))


def weighted_mean(metrics: list[SequenceMetrics], field: str) -> float:
    """Mean of ``field`` over sequences weighted by their n_samples, sequences whose value
    is NaN left out; NaN if none is left."""
    if field not in _NUMERIC:
        raise RiotlogError(f"weighted_mean: {field!r} is not a numeric field of "
                           f"SequenceMetrics (one of {', '.join(_NUMERIC)})")
    values = np.array([float(getattr(m, field)) for m in metrics], dtype=np.float64)
    weights = np.array([m.n_samples for m in metrics], dtype=np.float64)
    ok = ~np.isnan(values) & (weights > 0)
    if not ok.any():
        return float("nan")
    return float(np.sum(values[ok] * weights[ok]) / np.sum(weights[ok]))


def metrics_table(metrics: list[SequenceMetrics]) -> pa.Table:
    """One row a :class:`SequenceMetrics`, schema :data:`METRICS_SCHEMA`; the covariance's
    figures null (not NaN) where the estimate gives none, so that SQL's aggregates skip them."""
    rows = [asdict(m) for m in metrics]
    for r in rows:
        for f in COVER_FIELDS:
            if math.isnan(r[f]):
                r[f] = None
    return pa.Table.from_pylist(rows, schema=METRICS_SCHEMA)
