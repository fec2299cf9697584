"""riotlog.eval.metrics: hand-worked cases, an independent loop implementation on random
tracks, the Vicon repair on made-up outliers and on the real sample's, and the tables."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from riotlog.eval import metrics as M
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.schemas import names

RATE = names.SYN_RATE_HZ
J = names.VICON_JUMP_M


def clock(n: int) -> np.ndarray:
    return np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS


def line(n: int, speed: float = 0.8, heading: float = 0.3, z: float = 1.1) -> np.ndarray:
    """(n, 3) a straight walk from (0.5, -1) at ``speed`` m/s along ``heading`` rad."""
    s = speed * np.arange(n) / RATE
    return np.stack([0.5 + s * math.cos(heading), -1.0 + s * math.sin(heading),
                     np.full(n, z)], axis=1)


def rot2(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


# --- hand-worked cases ------------------------------------------------------------------------
def test_exact_estimate_scores_zero_everywhere() -> None:
    gt = line(1000)
    t = clock(1000)
    assert M.ate(gt, gt) == 0.0
    assert M.rte(gt, gt, t) == 0.0
    assert M.final_drift(gt, gt) == 0.0
    assert np.all(M.position_errors(gt, gt) == 0.0)
    m = M.evaluate_sequence("s", "v", t, gt.copy(), gt, np.zeros(1000, np.uint16))
    assert (m.ate_m, m.rte_m, m.drift, m.mean_error_m, m.median_error_m, m.p90_error_m) == (0,) * 6
    assert m.n_samples == 1000 and m.duration_s == pytest.approx(9.99)
    assert m.distance_m == pytest.approx(0.8 * 9.99)


def test_constant_offset() -> None:
    gt = line(1000)
    est = gt + np.array([0.3, -0.4, 7.0])  # z is not counted
    distance = 0.8 * 999 / RATE
    assert M.ate(est, gt) == pytest.approx(0.5, abs=1e-12)
    assert M.rte(est, gt, clock(1000)) == pytest.approx(0.0, abs=1e-12)
    assert M.final_drift(est, gt) == pytest.approx(0.5 / distance, rel=1e-12)
    assert M.distance(gt) == pytest.approx(distance, rel=1e-12)
    assert np.allclose(M.position_errors(est, gt), 0.5)


def test_linear_drift() -> None:
    n = 3000
    t = clock(n)
    ts = np.arange(n) / RATE  # s
    v = np.array([0.03, -0.04])  # m/s of drift, |v| = 0.05
    gt = line(n)
    est = gt.copy()
    est[:, :2] += ts[:, None] * v
    # RTE: every 1 s displacement is off by exactly v * 1 s
    assert M.rte(est, gt, t) == pytest.approx(0.05, rel=1e-9)
    assert M.rte(est, gt, t, delta_s=2.0) == pytest.approx(0.10, rel=1e-9)
    # ATE = |v| sqrt(mean t_k^2), t_k = k dt: mean k^2 = (n - 1)(2n - 1) / 6
    dt = 1.0 / RATE
    rms_t = dt * math.sqrt((n - 1) * (2 * n - 1) / 6)
    assert M.ate(est, gt) == pytest.approx(0.05 * rms_t, rel=1e-9)
    assert M.ate(est, gt) == pytest.approx(0.05 * 30.0 / math.sqrt(3.0), rel=1e-3)  # |v| T / sqrt 3
    assert M.final_drift(est, gt) == pytest.approx(0.05 * 29.99 / (0.8 * 29.99), rel=1e-9)


def test_heading_rotation_about_the_start() -> None:
    n, speed, theta = 2000, 0.9, math.radians(10.0)
    gt = line(n, speed=speed)
    est = gt.copy()
    est[:, :2] = (gt[:, :2] - gt[0, :2]) @ rot2(theta).T + gt[0, :2]
    chord = 2.0 * math.sin(theta / 2.0)  # |R d - d| / |d|
    dist_from_start = speed * np.arange(n) / RATE
    rms = math.sqrt(np.mean(dist_from_start ** 2))
    assert M.ate(est, gt) == pytest.approx(chord * rms, rel=1e-9)
    assert M.rte(est, gt, clock(n)) == pytest.approx(chord * speed * 1.0, rel=1e-9)
    assert M.final_drift(est, gt) == pytest.approx(chord, rel=1e-9)
    assert np.allclose(M.position_errors(est, gt), chord * dist_from_start)


def test_rte_is_nan_when_shorter_than_delta_and_uses_the_clock() -> None:
    gt = line(100)
    assert math.isnan(M.rte(gt + 0.1, gt, clock(100)))  # 100 samples: no pair 1 s apart
    assert M.rte(line(101) + 0.1, line(101), clock(101)) == pytest.approx(0.0, abs=1e-12)
    # a 50 Hz clock: Δ = 50 samples
    t50 = np.arange(400, dtype=np.int64) * (names.NS_PER_S // 50)
    assert M.rte_lag(t50) == 50 and M.rte_lag(clock(10)) == 100
    est = line(400, speed=0.0)
    assert M.rte(est, line(400, speed=0.5), t50) == pytest.approx(0.25)  # 0.5 m/s at 50 Hz


def test_the_paper_sign_typo_is_not_what_is_computed() -> None:
    gt = line(500)
    xy = gt[:, :2]
    typo = np.sqrt(np.mean(np.sum(((xy[100:] + xy[100:]) - (xy[:-100] + xy[:-100])) ** 2, 1)))
    assert typo > 1.0 and M.rte(gt, gt, clock(500)) == 0.0


def test_shape_errors_are_one_line() -> None:
    with pytest.raises(RiotlogError, match="same clock") as e:
        M.ate(np.zeros((5, 3)), np.zeros((6, 3)))
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match=r"\(n, 2\) or \(n, 3\)") as e:
        M.ate(np.zeros(5), np.zeros(5))
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="flags") as e:
        M.repair_jumps(np.zeros((5, 3)), np.zeros(4, np.uint16))
    assert "\n" not in str(e.value)


# --- against an independent implementation ----------------------------------------------------
def loop_metrics(est: list[list[float]], gt: list[list[float]],
                 lag: int) -> tuple[float, float, float]:
    """ATE, RTE and drift with explicit loops over samples, x-y only, no numpy."""
    n = len(gt)
    sq = 0.0
    for k in range(n):
        sq += (est[k][0] - gt[k][0]) ** 2 + (est[k][1] - gt[k][1]) ** 2
    ate = math.sqrt(sq / n)
    rel, count = 0.0, 0
    for k in range(n - lag):
        dx = (est[k + lag][0] - est[k][0]) - (gt[k + lag][0] - gt[k][0])
        dy = (est[k + lag][1] - est[k][1]) - (gt[k + lag][1] - gt[k][1])
        rel += dx * dx + dy * dy
        count += 1
    rte = math.sqrt(rel / count) if count else float("nan")
    travelled = 0.0
    for k in range(1, n):
        travelled += math.hypot(gt[k][0] - gt[k - 1][0], gt[k][1] - gt[k - 1][1])
    drift = math.hypot(est[-1][0] - gt[-1][0], est[-1][1] - gt[-1][1]) / travelled
    return ate, rte, drift


@pytest.mark.parametrize("seed", range(5))
def test_matches_a_loop_implementation_on_random_tracks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(150, 700))
    gt = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    est = gt + np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0)
    ate, rte, drift = loop_metrics(est.tolist(), gt.tolist(), 100)
    assert M.ate(est, gt) == pytest.approx(ate, rel=1e-10)
    assert M.rte(est, gt, clock(n)) == pytest.approx(rte, rel=1e-10)
    assert M.final_drift(est, gt) == pytest.approx(drift, rel=1e-10)
    errors = M.position_errors(est, gt)
    x, f = M.error_cdf(errors)
    for value, share in zip(x[::37], f[::37]):
        assert share == pytest.approx(sum(e <= value for e in errors.tolist()) / n)


def test_error_cdf() -> None:
    x, f = M.error_cdf(np.array([0.3, 0.1, np.nan, 0.2, 0.2]))
    assert x.tolist() == [0.1, 0.2, 0.2, 0.3] and f.tolist() == [0.25, 0.5, 0.75, 1.0]
    x, f = M.error_cdf(np.array([0.3, 0.1, 0.2, 0.2]), grid=np.array([0.0, 0.15, 0.2, 1.0]))
    assert x.tolist() == [0.0, 0.15, 0.2, 1.0] and f.tolist() == [0.0, 0.25, 0.75, 1.0]
    x, f = M.error_cdf(np.array([]))
    assert x.size == 0 and f.size == 0


# --- tables of metrics ------------------------------------------------------------------------
def metric(seq: str, n: int, ate: float, rte: float) -> M.SequenceMetrics:
    return M.SequenceMetrics(seq, "v1", n, n / RATE, 10.0, ate, rte, 0.01, 1.0, 0.9, 2.0, 0)


def test_weighted_mean_weights_by_samples_and_skips_nan() -> None:
    ms = [metric("a", 100, 1.0, 0.5), metric("b", 300, 3.0, float("nan")),
          metric("c", 600, 2.0, 0.2)]
    assert M.weighted_mean(ms, "ate_m") == pytest.approx((100 * 1 + 300 * 3 + 600 * 2) / 1000)
    assert M.weighted_mean(ms, "rte_m") == pytest.approx((100 * 0.5 + 600 * 0.2) / 700)
    assert math.isnan(M.weighted_mean([metric("b", 5, 1.0, float("nan"))], "rte_m"))
    assert math.isnan(M.weighted_mean([], "ate_m"))
    with pytest.raises(RiotlogError, match="seq_id"):
        M.weighted_mean(ms, "seq_id")


def test_metrics_table_has_the_schema_and_the_values() -> None:
    ms = [metric("a", 100, 1.0, 0.5), metric("b", 300, 3.0, float("nan"))]
    table = M.metrics_table(ms)
    assert table.schema.equals(M.METRICS_SCHEMA)
    assert table.column("ate_m").to_pylist() == [1.0, 3.0]
    assert math.isnan(table.column("rte_m")[1].as_py())
    assert table.schema.field("ate_m").metadata == {b"unit": b"m"}
    assert M.metrics_table([]).num_rows == 0
    assert isinstance(table, pa.Table)


# --- repairing the Vicon track ----------------------------------------------------------------
def flags_of(pos: np.ndarray) -> np.ndarray:
    """FLAG_VICON_JUMP and FLAG_VICON_REPEAT as ingest sets them."""
    f = np.zeros(pos.shape[0], np.uint16)
    step = np.r_[0.0, np.linalg.norm(np.diff(pos, axis=0), axis=1)]
    f[step > J] |= names.FLAG_VICON_JUMP
    f[1:][(pos[1:] == pos[:-1]).all(axis=1)] |= names.FLAG_VICON_REPEAT
    return f


def test_single_frame_outlier_is_interpolated_and_the_input_is_kept() -> None:
    clean = line(600)
    pos = clean.copy()
    pos[300] = [0.9, -2.0, 0.16]  # the height drops for one frame
    before = pos.copy()
    track = M.repair_jumps(pos, flags_of(pos))
    assert np.array_equal(pos, before)  # not mutated
    assert track.n_repaired == 1 and track.repaired[300] and track.kept_jumps == 0
    assert np.allclose(track.pos, clean, atol=1e-12)  # the mean of its neighbours on a line
    # flags that miss the outlier do not hide it
    assert np.allclose(M.repair_jumps(pos, np.zeros(600, np.uint16)).pos, clean, atol=1e-12)


def test_runs_frozen_markers_and_real_jumps() -> None:
    clean = line(1200)
    pos = clean.copy()
    pos[400:411] = [0.7, -2.8, 0.158]  # 11 frames lost at one wrong place
    pos[700:712] = pos[699]  # the Vicon holds its last value, then catches up
    pos[900:903] += [0.3, 0.0, 0.0]  # a 3-frame outlier
    track = M.repair_jumps(pos, flags_of(pos))
    assert np.flatnonzero(track.repaired).tolist() == [*range(400, 411), *range(700, 712),
                                                        *range(900, 903)]
    assert np.allclose(track.pos, clean, atol=1e-9) and track.kept_jumps == 0
    # a real offset between two long stretches is kept, as is a stretch longer than 2 s
    moved = clean.copy()
    moved[600:] += [0.5, 0.0, 0.0]
    moved[100:100 + M.REPAIR_MAX_ROWS + 1] += [0.0, 0.4, 0.0]
    kept = M.repair_jumps(moved, flags_of(moved))
    assert kept.n_repaired == 0 and kept.kept_jumps == 3 and np.array_equal(kept.pos, moved)


def test_outliers_at_the_ends_and_jitter_are_left_alone() -> None:
    clean = line(300)
    pos = clean.copy()
    pos[0] += [0.5, 0.0, 0.0]  # nothing before it to interpolate from
    pos[-1] += [0.0, 0.5, 0.0]
    pos[100:200:2, 1] += 0.08  # below VICON_JUMP_M
    track = M.repair_jumps(pos, flags_of(pos))
    assert track.n_repaired == 0 and track.kept_jumps == 2 and np.array_equal(track.pos, pos)


def test_outliers_anywhere_in_a_random_walk_are_repaired() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = 2000
        clean = np.cumsum(rng.normal(0, 0.004, (n, 3)), axis=0)
        pos = clean.copy()
        bad = np.zeros(n, bool)
        for start in rng.choice(np.arange(5, n - 30, 40), size=8, replace=False):
            length = int(rng.integers(1, 15))
            pos[start:start + length] += rng.choice([-1, 1], 3) * rng.uniform(0.2, 1.0, 3)
            bad[start:start + length] = True
        track = M.repair_jumps(pos, flags_of(pos))
        assert np.array_equal(track.repaired, bad)
        assert np.abs(track.pos - clean).max() < 0.1  # a random walk between the good rows
        assert np.array_equal(track.pos[~bad], clean[~bad])


def test_evaluate_sequence_repairs_the_ground_truth_first() -> None:
    clean = line(500)
    gt = clean.copy()
    gt[250] += [0.0, 1.0, -0.9]
    m = M.evaluate_sequence("s", "v", clock(500), clean, gt, flags_of(gt))
    assert m.repaired_rows == 1 and m.ate_m == pytest.approx(0.0, abs=1e-12)
    assert m.distance_m == pytest.approx(0.8 * 4.99)


# --- the real sample --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_lake(oxiod_sample: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    lake = tmp_path_factory.mktemp("metrics-lake")
    report = pipeline.ingest(oxiod_sample, lake)
    assert report.results and all(r.error is None for r in report.results)
    return lake


def test_repair_on_the_real_sample(real_lake: Path) -> None:
    seqs = pl.read_parquet(real_lake / names.LAKE_TABLES / f"{names.TABLE_SEQUENCES}.parquet")
    assert seqs.height >= 1
    for row in seqs.iter_rows(named=True):
        samples = pl.read_parquet(real_lake / names.LAKE_TABLES / names.TABLE_SAMPLES
                                  / f"{row['seq_id']}.parquet")
        pos = samples.select("pos_x", "pos_y", "pos_z").to_numpy()
        flags = samples["flags"].to_numpy()
        raw_step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        assert int((raw_step > J).sum()) == row["vicon_jumps"]
        track = M.repair_jumps(pos, flags)
        step = np.linalg.norm(np.diff(track.pos[:, :2], axis=0), axis=1)  # m per 10 ms
        where = f"{row['seq_id']}: {row['vicon_jumps']} jumps, {track.n_repaired} rows repaired"
        assert (track.n_repaired > 0) == (row["vicon_jumps"] > 0), where
        assert track.kept_jumps == 0 and step.max() <= J, where
        # walking at 100 Hz moves about 1 cm a sample; what is left above 5 cm is Vicon
        # jitter below VICON_JUMP_M (handheld-data1-3 rows 14144-14174: two solutions)
        assert np.quantile(step, 0.999) < 0.05 and (step > 0.05).mean() < 1e-3, where
        assert track.n_repaired < 100, where
        m = M.evaluate_sequence(row["seq_id"], "gt", samples["t_ns"].to_numpy(), track.pos,
                                pos, flags)
        assert m.ate_m == 0.0 and m.distance_m == pytest.approx(row["distance_m"], rel=0.05)


# --- heading error ------------------------------------------------------------------------------
def test_heading_error_is_the_turn_about_z_whatever_the_tilt() -> None:
    from riotlog import geometry

    rng = np.random.default_rng(4)
    n = 200
    psi = rng.uniform(-np.pi, np.pi, n)
    pitch = rng.choice([0.0, 0.4, np.pi / 2, 1.5], n)  # upright included: Euler yaw's gimbal lock
    truth = geometry.quat_mul(geometry.axis_angle_quat("z", psi), geometry.axis_angle_quat("x", pitch))
    off = rng.uniform(-3.1, 3.1, n)
    est = geometry.quat_mul(geometry.axis_angle_quat("z", off), truth)
    err = M.heading_errors(est, truth)
    assert err == pytest.approx(np.degrees(np.abs(off)), abs=1e-9)
    assert M.heading_errors(-est, truth) == pytest.approx(err, abs=1e-9)  # q and -q
    bad = est.copy()
    bad[3] = np.nan
    bad[5] = 0.0
    e2 = M.heading_errors(bad, truth)
    assert np.isnan(e2[[3, 5]]).all() and np.isfinite(np.delete(e2, [3, 5])).all()
    t = np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS
    pos = np.zeros((n, 3))
    m = M.evaluate_sequence("s", "v", t, pos, pos, np.zeros(n, dtype=np.int64), est, truth)
    assert m.heading_median_deg == pytest.approx(np.median(np.degrees(np.abs(off))))
    assert m.heading_p90_deg == pytest.approx(np.percentile(np.degrees(np.abs(off)), 90))
    assert math.isnan(M.evaluate_sequence("s", "v", t, pos, pos,
                                          np.zeros(n, dtype=np.int64)).heading_median_deg)


# --- how sure an estimate is: its covariance against its error -----------------------------------
def gaussian_errors(n: int, cov2: np.ndarray, seed: int) -> np.ndarray:
    """(n, 2) x-y errors drawn from N(0, cov2)."""
    return np.random.default_rng(seed).multivariate_normal(np.zeros(2), cov2, size=n)


def as3(cov2: np.ndarray, n: int, z: float = 0.04) -> np.ndarray:
    """(n, 3, 3): the x-y block ``cov2`` and a z variance ``z`` (which no x-y figure reads)."""
    c = np.zeros((n, 3, 3))
    c[:, :2, :2] = cov2
    c[:, 2, 2] = z
    return c


def test_cover_is_95_percent_for_a_right_covariance_and_near_0_shrunk_100x() -> None:
    """Errors drawn from the very covariance (a tilted 0.5 x 0.2 m ellipse): 95.45% inside,
    within what 20,000 draws allow (3 standard errors: 0.44 points); the covariance 100x too
    small (sigma 10x): P(chi2_2 <= 0.0618) = 3.0%; 100x too large: all of them."""
    r = rot2(0.7)
    cov2 = r @ np.diag([0.5 ** 2, 0.2 ** 2]) @ r.T
    n = 20_000
    gt = line(n)
    est = gt.copy()
    est[:, :2] += gaussian_errors(n, cov2, seed=1)
    assert M.cover_2sigma(est, gt, as3(cov2, n)) == pytest.approx(0.9545, abs=0.0044)
    assert M.cover_2sigma(est, gt, as3(cov2 / 100, n)) == pytest.approx(0.030, abs=0.004)
    assert M.cover_2sigma(est, gt, as3(cov2 * 100, n)) == 1.0
    # the same errors under the untilted ellipse of the same axes: too few inside
    assert M.cover_2sigma(est, gt, as3(np.diag([0.5 ** 2, 0.2 ** 2]), n)) < 0.85
    assert M.COVER_CHI2 == pytest.approx(6.18, abs=0.001)


def test_mahalanobis_by_hand_and_the_singular_rule(monkeypatch) -> None:
    gt = np.zeros((6, 3))
    est = np.array([[2.0, 0.0, 9.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1e-9, 0.0, 0.0],
                    [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    cov = np.zeros((6, 3, 3))
    cov[0, :2, :2] = np.diag([4.0, 1.0])  # (2, 0) under sigma_x 2: 1, the z error ignored
    cov[1, :2, :2] = [[2.0, 1.0], [1.0, 2.0]]  # (1, 1): (2 - 1 - 1 + 2) / 3
    cov[4, :2, :2] = [[1.0, 0.0], [0.0, 0.0]]  # a line along x, the error on it: singular
    cov[5, :2, :2] = np.eye(2)
    m2 = M.mahalanobis2_xy(est, gt, cov)
    assert m2[0] == pytest.approx(1.0) and m2[1] == pytest.approx(2.0 / 3.0)
    assert m2[2] == 0.0  # zero covariance, zero error (the first pose): inside
    assert m2[3] == math.inf and m2[4] == math.inf  # singular, an error: outside
    assert math.isnan(m2[5])
    assert M.cover_2sigma(est, gt, cov) == pytest.approx(3 / 6)
    # on the boundary: inside (a bound that 2² meets exactly)
    monkeypatch.setattr(M, "COVER_CHI2", 4.0)
    edge = np.array([[2.0, 0.0]])
    assert M.cover_2sigma(edge, np.zeros((1, 2)), np.eye(2)[None]) == 1.0
    assert M.cover_2sigma(edge * 1.0001, np.zeros((1, 2)), np.eye(2)[None]) == 0.0
    monkeypatch.undo()
    assert math.isnan(M.cover_2sigma(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3, 3))))
    with pytest.raises(RiotlogError, match=r"covariance: expected shape \(6, 3, 3\)"):
        M.mahalanobis2_xy(est, gt, cov[:5])


def test_sigma_and_ellipse_of_the_xy_block() -> None:
    from riotlog import geometry

    r = rot2(0.4)
    cov = as3(r @ np.diag([0.3 ** 2, 0.1 ** 2]) @ r.T, 2, z=5.0)
    assert geometry.xy_sigma(cov) == pytest.approx(math.sqrt((0.09 + 0.01) / 2))
    major, minor, angle = geometry.xy_ellipse(cov)
    assert major == pytest.approx(0.3) and minor == pytest.approx(0.1)
    assert angle == pytest.approx(0.4)
    flat = geometry.xy_ellipse(as3(np.diag([0.0, 4.0]), 1))  # along y: +-pi/2
    assert flat[0] == pytest.approx(2.0) and flat[1] == 0.0
    assert abs(flat[2][0]) == pytest.approx(math.pi / 2)
    assert M.sigma_xy_median(np.stack([as3(np.eye(2) * v, 1)[0] for v in (1.0, 4.0, 9.0)])) == 2.0


def test_evaluate_sequence_gives_cover_and_sigma_with_a_covariance_only() -> None:
    n = 4000
    gt = line(n)
    est = gt.copy()
    est[1:, :2] += np.random.default_rng(3).normal(0.0, 0.2, (n - 1, 2))
    cov = as3(np.eye(2) * 0.04, n)
    cov[0] = 0.0
    flags = np.zeros(n, dtype=np.uint16)
    m = M.evaluate_sequence("s", "v", clock(n), est, gt, flags, est_cov=cov)
    assert m.cover_2sigma == M.cover_2sigma(est, gt, cov)
    assert m.cover_2sigma == pytest.approx(0.9545, abs=0.01)
    assert m.sigma_xy_m == pytest.approx(0.2)
    bare = M.evaluate_sequence("s", "w", clock(n), est, gt, flags)
    assert math.isnan(bare.cover_2sigma) and math.isnan(bare.sigma_xy_m)
    table = M.metrics_table([m, bare])
    assert table.column("cover_2sigma").to_pylist() == [m.cover_2sigma, None]  # null: none
    assert table.column("sigma_xy_m").to_pylist() == [m.sigma_xy_m, None]
    assert M.weighted_mean([m, bare], "cover_2sigma") == m.cover_2sigma
    with pytest.raises(RiotlogError, match="covariance: expected shape"):
        M.evaluate_sequence("s", "v", clock(n), est, gt, flags, est_cov=cov[:, :1, :1])
