"""riotlog.eval.evaluate: metrics from the logs equal metrics.evaluate_sequence on the same arrays,
and the report (Markdown, Parquet, plots) is there and readable."""

from __future__ import annotations

import math
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog.eval import evaluate
from riotlog.lake import logs
from riotlog.eval import metrics
from riotlog.lake import catalog, splits
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline, synth
from riotlog.schemas import names
from riotlog.eval.results import COVERAGE_METRICS
from tests.helpers.lakes import VERSIONS, add_baseline, make_lake, samples, seq_ids, write_version

COVER_FIELDS = tuple(f for f, _ in COVERAGE_METRICS)


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_lake(tmp_path_factory.mktemp("evaluate"))


@pytest.fixture
def lake_copy(lake: Path, tmp_path: Path) -> Path:
    """A copy to change (the module's lake is shared)."""
    return Path(shutil.copytree(lake, tmp_path / "lake"))


def expected(lake: Path, seq_id: str, version: str) -> metrics.SequenceMetrics:
    s = samples(lake, seq_id)
    t, est, quat = logs.decode_poses(logs.read_all(logs.log_path(lake, seq_id))
                                     .topic(names.topic_est_pose(version)))
    return metrics.evaluate_sequence(seq_id, version, t, est, s["pos"], s["flags"], quat,
                                     s["quat"])


def same(a: metrics.SequenceMetrics, b: metrics.SequenceMetrics) -> bool:
    da, db = asdict(a), asdict(b)
    return da.keys() == db.keys() and all(
        (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        or x == y for x, y in zip(da.values(), db.values()))


def table_rows(md: str) -> list[list[str]]:
    """The cells of the first Markdown table after '## Metrics per sequence'."""
    part = md.split("## Metrics per sequence", 1)[1]
    block = []
    for line in part.splitlines():
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip("|").split("|")])
        elif block:
            break
    assert block
    return block


def loop_weighted_means(report: Path, field: str, seq_ids: list[str] | None = None
                        ) -> dict[str, float]:
    """Each version's mean of ``field`` over the report's per-sequence rows (metrics.parquet)
    weighted by their n_samples, NaN rows left out, ``seq_ids``' rows only if given: a plain
    loop over the file's rows, beside metrics.weighted_mean over the objects. (Not DuckDB:
    from pyarrow's min/max statistics, which leave NaN out, it folds isnan() to false.)"""
    sums: dict[str, list[float]] = {}
    for row in pq.read_table(report / names.REPORT_METRICS).to_pylist():
        if (row[field] is None or math.isnan(row[field])  # null: no covariance
                or (seq_ids is not None and row["seq_id"] not in seq_ids)):
            continue
        total = sums.setdefault(row["version"], [0.0, 0.0])
        total[0] += row[field] * row["n_samples"]
        total[1] += row["n_samples"]
    return {v: value / weight for v, (value, weight) in sums.items()}


# --- the tests -----------------------------------------------------------------------------------------
def test_metrics_are_evaluate_sequence_on_the_logs_and_the_report_is_there(lake, tmp_path):
    import matplotlib.image as mpimg

    out = tmp_path / "report"
    r = evaluate.evaluate(lake, out=out)
    ids = seq_ids(lake)
    assert r.versions == list(VERSIONS) and r.stationary
    assert len(r.metrics) == len(ids) * len(VERSIONS)
    by = {(m.seq_id, m.version): m for m in r.metrics}
    for seq_id in ids:
        for v in VERSIONS:
            assert same(by[(seq_id, v)], expected(lake, seq_id, v)), (seq_id, v)
    for f in evaluate.WEIGHTED_FIELDS:
        want = loop_weighted_means(out, f)
        if f in COVER_FIELDS:  # no baseline gives a covariance: no value, a NaN mean
            assert want == {} and all(math.isnan(r.weighted[v][f]) for v in VERSIONS), f
            continue
        assert set(want) == set(VERSIONS), f
        for v in VERSIONS:
            assert r.weighted[v][f] == pytest.approx(want[v], rel=1e-12), (v, f)

    table = pq.read_table(out / names.REPORT_METRICS)
    assert table.schema.equals(evaluate.EVAL_SCHEMA)
    assert table.drop_columns(["note"]).equals(metrics.metrics_table(r.metrics))

    plots = {p.name for p in r.plots}
    for seq_id in ids:
        assert names.report_traj_plot(seq_id) in plots
        assert names.report_error_time_plot(seq_id) in plots
        assert names.report_heading_time_plot(seq_id) in plots
    assert names.REPORT_CDF_PLOT in plots
    for p in r.plots:
        img = mpimg.imread(p)
        h, w = img.shape[:2]
        assert 300 <= h <= 800 and 700 <= w <= 1600, (p.name, img.shape)
        assert img[..., :3].std() > 0.05, f"{p.name} looks blank"
    assert mpimg.imread(out / names.report_traj_plot(ids[0])).shape[:2] == (460, 1200)
    assert not list(out.glob(".*")), "temporary files left behind"

    md = (out / names.REPORT_MARKDOWN).read_text()
    assert "## Heading error per sequence" in md and "stationary heading median (°)" in md
    for v in VERSIONS:  # every baseline estimates attitude: a heading error each
        assert all(math.isfinite(m.heading_median_deg) for m in r.metrics if m.version == v)
    rows = table_rows(md)
    head, body = rows[0], rows[2:]
    assert [c for c in head if c.startswith("stationary ")] == [
        "stationary ATE (m)", "stationary RTE (m)", "stationary drift (%)"]
    assert all(len(row) == len(head) for row in rows)
    firsts = [row[0] for row in body]
    assert sorted(x for x in firsts if x in ids) == sorted(ids)  # a row a sequence
    assert firsts[-1].startswith("**Weighted mean**")
    groups = [x for x in firsts if x.startswith("**user")]
    assert groups and all(" · " in g for g in groups)  # user · attachment · activity · device
    # the best of each row and metric is bold
    ate_cols = [head.index(f"{v} ATE (m)") for v in VERSIONS]
    for row in body:
        if row[0] in ids:
            vals = [float(row[c].strip("*")) for c in ate_cols]
            bold = [row[c].startswith("**") for c in ate_cols]
            assert bold[int(np.argmin(vals))]
    assert "stationary baseline" in md and "cdf.png" in md
    lines = evaluate.format_summary(r)
    assert any(line.startswith("stationary") for line in lines)
    assert lines[-1] == f"report: {out / names.REPORT_MARKDOWN}"


def test_the_stationary_baseline_is_always_shown(lake, tmp_path):
    r = evaluate.evaluate(lake, versions=["pdr"], out=tmp_path, plots=False)
    assert r.versions == ["stationary", "pdr"]
    assert "stationary ATE (m)" in (tmp_path / names.REPORT_MARKDOWN).read_text()


def test_without_the_stationary_baseline_the_report_says_so(tmp_path):
    lake = make_lake(tmp_path, sequences=1, minutes=0.1, versions=("pdr",))
    r = evaluate.evaluate(lake, out=tmp_path / "out", plots=False)
    assert not r.stationary and r.versions == ["pdr"]
    assert "stationary baseline is not in these logs" in r.report.read_text()
    assert any("no 'stationary' baseline" in line for line in evaluate.format_summary(r))


def test_a_missing_version_is_a_one_line_error(lake, tmp_path):
    with pytest.raises(RiotlogError) as e:
        evaluate.evaluate(lake, versions=["pdr", "riot-7"], out=tmp_path, plots=False)
    msg = str(e.value)
    assert "\n" not in msg
    assert names.LOG_SUFFIX in msg and "'riot-7'" in msg
    assert "the log has versions: pdr, stationary" in msg


def test_a_log_without_ground_truth_has_nan_rows_and_a_note(lake_copy, tmp_path):
    ids = seq_ids(lake_copy)
    bare = ids[0]
    contents = logs.read_all(logs.log_path(lake_copy, bare))
    logs.rewrite(contents, keep_channel=lambda topic: topic not in (names.TOPIC_GT_POSE,
                                                                     names.TOPIC_GT_TRAIL))
    out = tmp_path / "out"
    r = evaluate.evaluate(lake_copy, out=out)
    rows = [m for m in r.metrics if m.seq_id == bare]
    assert len(rows) == len(VERSIONS)
    assert all(math.isnan(m.ate_m) and math.isnan(m.rte_m) and math.isnan(m.drift) for m in rows)
    assert any("no ground truth" in n for n in r.notes[bare])
    want = loop_weighted_means(out, "ate_m")  # the NaN rows of ``bare`` left out
    assert want == loop_weighted_means(out, "ate_m", [s for s in ids if s != bare])
    for v in VERSIONS:
        assert r.weighted[v]["ate_m"] == pytest.approx(want[v], rel=1e-12)
    notes = pq.read_table(out / names.REPORT_METRICS).to_pylist()
    assert {row["note"] for row in notes if row["seq_id"] == bare} == {"no ground truth"}
    md = r.report.read_text()
    assert "no ground truth" in md
    bare_row = next(row for row in table_rows(md) if row[0] == bare)
    assert bare_row.count("–") >= 3 * len(VERSIONS)
    assert (out / names.report_traj_plot(bare)).exists()  # the estimates alone
    assert not (out / names.report_error_time_plot(bare)).exists()


def test_estimates_over_part_of_a_sequence_and_off_its_clock(lake_copy, tmp_path):
    k = 100  # as if from the end of a first window
    ids = seq_ids(lake_copy)
    for seq_id in ids:
        s = samples(lake_copy, seq_id)
        write_version(lake_copy, seq_id, "late", s["t_ns"][k:], s["pos"][k:] + 0.5)
    r = evaluate.evaluate(lake_copy, versions=["late"], out=tmp_path / "a", plots=False)
    for seq_id in ids:
        s = samples(lake_copy, seq_id)
        got = next(m for m in r.metrics if m.seq_id == seq_id and m.version == "late")
        identity = np.tile([1.0, 0.0, 0.0, 0.0], (s["t_ns"].shape[0] - k, 1))
        want = metrics.evaluate_sequence(seq_id, "late", s["t_ns"][k:], s["pos"][k:] + 0.5,
                                         s["pos"][k:], s["flags"][k:], identity, s["quat"][k:])
        assert same(got, want)
        assert any("estimates for" in n for n in r.notes[seq_id])
    s = samples(lake_copy, ids[0])
    write_version(lake_copy, ids[0], "late", s["t_ns"][k:] + 3, s["pos"][k:])
    with pytest.raises(RiotlogError, match="not ground-truth sample times"):
        evaluate.evaluate(lake_copy, versions=["late"], out=tmp_path / "b", plots=False)


def test_every_version_found_when_none_is_asked_for(lake_copy, tmp_path):
    ids = seq_ids(lake_copy)
    s = samples(lake_copy, ids[0])
    perfect = metrics.repair_jumps(s["pos"], s["flags"]).pos  # what the metrics compare with
    write_version(lake_copy, ids[0], "extra", s["t_ns"], perfect)
    r = evaluate.evaluate(lake_copy, out=tmp_path, plots=False)
    assert r.versions == ["stationary", "extra", "pdr"]
    extra = {m.seq_id: m for m in r.metrics if m.version == "extra"}
    assert extra[ids[0]].ate_m == 0.0
    assert all(math.isnan(extra[i].ate_m) and extra[i].n_samples == 0 for i in ids[1:])
    assert r.weighted["extra"]["ate_m"] == 0.0


def test_a_split_selects_the_sequences_of_its_part(lake_copy, tmp_path):
    ids = seq_ids(lake_copy)
    splits.make_split(lake_copy, "one-test", sql=(
        f"SELECT seq_id, CASE WHEN seq_id = '{ids[1]}' THEN 'test' ELSE 'train' END AS split "
        "FROM sequences"))
    r = evaluate.evaluate(lake_copy, split="one-test", out=tmp_path / "a", plots=False)
    assert [s.seq_id for s in r.sequences] == [ids[1]]
    assert "split `one-test`" in r.report.read_text()
    with pytest.raises(RiotlogError, match=r"no windows labelled 'val' \(its labels: test, train\)"):
        evaluate.evaluate(lake_copy, split="one-test", part="val", out=tmp_path / "b")


def test_the_stationary_baseline_on_the_real_sample(oxiod_sample, tmp_path):
    """OXIOD.md: standing still scores an ATE of about 3 m, a drift near 0% and an RTE at
    1 s of the walking speed (about 0.75 m)."""
    lake = tmp_path / "lake"
    pipeline.ingest(oxiod_sample, lake)
    for seq_id in seq_ids(lake):
        add_baseline(lake, seq_id, names.VERSION_STATIONARY)
    r = evaluate.evaluate(lake, out=tmp_path / "out", plots=False)
    assert r.versions == [names.VERSION_STATIONARY] and len(r.metrics) == len(seq_ids(lake))
    for m in r.metrics:
        assert 2.0 < m.ate_m < 4.5 and 0.5 < m.rte_m < 1.0 and m.drift < 0.03, m
    for m in r.metrics:
        assert same(m, expected(lake, m.seq_id, m.version))


def test_a_killed_eval_leaves_no_report_that_disagrees_and_changes_no_log(lake_copy, tmp_path):
    """``riotlog eval`` killed (SIGKILL) at its first or second write (metrics.parquet, then
    report.md) into the folder of an earlier report: no report.md is left beside tables it
    does not describe, the logs are untouched, and the next run writes a consistent folder."""
    import hashlib
    import os
    import subprocess
    import sys

    from riotlog import atomic

    out = tmp_path / "report"
    evaluate.evaluate(lake_copy, versions=["stationary"], out=out, plots=False)
    digest = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (lake_copy / "logs").iterdir()}
    for at in (1, 2):
        r = subprocess.run([sys.executable, "-m", "riotlog", "eval", "--lake", str(lake_copy),
                            "--out", str(out), "--no-plots"], capture_output=True, text=True,
                           timeout=120, env={**os.environ, atomic.KILL_AT_ENV: str(at)})
        assert r.returncode == -9, r.stderr
        assert not (out / names.REPORT_MARKDOWN).exists()
        versions = set(pq.read_table(out / names.REPORT_METRICS).column("version").to_pylist())
        assert versions == ({"stationary"} if at == 1 else set(VERSIONS))  # old, or new
        assert digest == {p: hashlib.sha256(p.read_bytes()).hexdigest()
                          for p in (lake_copy / "logs").iterdir()}
    r = evaluate.evaluate(lake_copy, out=out, plots=False)
    assert set(pq.read_table(out / names.REPORT_METRICS).column("version").to_pylist()) == set(
        r.versions) == set(VERSIONS)
    text = (out / names.REPORT_MARKDOWN).read_text()
    assert all(v in text for v in VERSIONS)
    assert not list(out.glob(f"*{atomic.TMP_MARK}*"))


def test_each_ground_truth_source_gets_its_own_weighted_means(tmp_path):
    """A Vicon room's ATE and a Tango walk's are not comparable: with both in the lake the
    CLI and the report give each source's weighted means beside the mixed one."""
    synth.synthesize(tmp_path / "src", seed=3, sequences=2, minutes=0.5, large_scale=1)
    lake = tmp_path / "lake"
    report = pipeline.ingest(tmp_path / "src", lake)
    assert not report.failed, [r.error for r in report.failed]
    for seq_id in seq_ids(lake):
        for v in VERSIONS:
            add_baseline(lake, seq_id, v)
    result = evaluate.evaluate(lake, out=tmp_path / "report", plots=False)
    source = {s.seq_id: s.gt_source for s in result.sequences}
    assert sorted(set(source.values())) == [names.GT_TANGO, names.GT_VICON]
    assert set(result.weighted_by_source) == {names.GT_TANGO, names.GT_VICON}
    for src, means in result.weighted_by_source.items():
        want = loop_weighted_means(tmp_path / "report", "ate_m",
                                  [s for s, of in source.items() if of == src])
        for v in VERSIONS:
            assert means[v]["ate_m"] == pytest.approx(want[v], rel=1e-12), (src, v)
    assert result.weighted_by_source[names.GT_VICON]["stationary"]["ate_m"] != \
        pytest.approx(result.weighted["stationary"]["ate_m"])
    md = result.report.read_text()
    rows = [r[0] for r in table_rows(md)]
    assert "**Weighted mean, vicon**" in rows and "**Weighted mean, tango**" in rows
    assert "Ground truth vicon only:" in md
    lines = evaluate.format_summary(result)
    assert any(line.startswith("ground truth vicon only (2 sequences)") for line in lines)
    assert any(line.startswith("ground truth tango only (1 sequence)") for line in lines)


def test_cover_of_a_known_covariance_per_sequence_and_source(tmp_path):
    """The stand-in of known sigma (0.3 m) and that sigma as its covariance covers 95.45% of
    its samples, the same shrunk 100x 3.0% (P(chi2_2 <= 6.18 / 100)); per sequence, and
    weighted per ground-truth source as the share of all their samples; blank for the
    baselines, which give no covariance, in report.md, metrics.parquet and the console."""
    from riotlog.odometry import infer
    from tests.helpers.uncertain import NoisyTruth

    synth.synthesize(tmp_path / "src", seed=3, sequences=2, minutes=0.5, large_scale=1)
    lake = tmp_path / "lake"
    assert not pipeline.ingest(tmp_path / "src", lake).failed
    for seq_id in seq_ids(lake):
        add_baseline(lake, seq_id, "stationary")
    infer.infer(NoisyTruth("noisy"), lake, log=None)
    infer.infer(NoisyTruth("tight", shrink=0.01), lake, log=None)
    out = lake / names.LAKE_REPORTS / "eval-cover"  # where the catalog's metrics view reads
    r = evaluate.evaluate(lake, out=out, plots=False)
    assert r.versions == ["stationary", "noisy", "tight"]
    source = {s.seq_id: s.gt_source for s in r.sequences}
    for m in r.metrics:
        if m.version == "stationary":
            assert math.isnan(m.cover_2sigma) and math.isnan(m.sigma_xy_m)
            continue
        # 3000 samples a sequence (fewer with Tango drop-outs): 3 standard errors, 1.2 points
        want = 0.9545 if m.version == "noisy" else 0.030
        assert m.cover_2sigma == pytest.approx(want, abs=0.012), (m.seq_id, m.version)
        assert m.sigma_xy_m == pytest.approx(0.3 if m.version == "noisy" else 0.03)
    assert set(r.weighted_by_source) == {names.GT_TANGO, names.GT_VICON}
    for src, means in r.weighted_by_source.items():
        ids = [s for s, of in source.items() if of == src]
        for f in COVER_FIELDS:
            want = loop_weighted_means(out, f, ids)
            assert set(want) == {"noisy", "tight"}, (src, f)
            for v in ("noisy", "tight"):
                assert means[v][f] == pytest.approx(want[v], rel=1e-12), (src, v, f)
            assert math.isnan(means["stationary"][f])
    # the weighted cover is the share over every sample of the sequences
    ms = [m for m in r.metrics if m.version == "noisy"]
    inside = sum(round(m.cover_2sigma * m.n_samples) for m in ms)
    assert r.weighted["noisy"]["cover_2sigma"] == pytest.approx(
        inside / sum(m.n_samples for m in ms), rel=1e-12)

    table = pq.read_table(out / names.REPORT_METRICS)
    by = {(row["seq_id"], row["version"]): row for row in table.to_pylist()}
    assert all(row["cover_2sigma"] is None and row["sigma_xy_m"] is None
               for (_, v), row in by.items() if v == "stationary")
    assert all(0.9 < row["cover_2sigma"] < 1.0 for (_, v), row in by.items() if v == "noisy")
    got = catalog.run_query(lake, "SELECT version, count(cover_2sigma) AS n FROM metrics "
                            "GROUP BY version ORDER BY version").to_pylist()
    assert got == [{"version": "noisy", "n": 3}, {"version": "stationary", "n": 0},
                   {"version": "tight", "n": 3}]

    md = r.report.read_text()
    part = md.split("## How sure the estimates are", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in part.splitlines() if line.startswith("|")]
    head = rows[0]
    cols = {v: head.index(f"{v} 2σ cover (%)") for v in r.versions}
    for row in rows[2:]:
        assert row[cols["stationary"]] == "" and row[cols["stationary"] + 1] == ""  # blank
        assert 90 < float(row[cols["noisy"]]) < 100 and float(row[cols["tight"]]) < 6
        assert float(row[cols["noisy"] + 1]) == 0.3
    assert [row[0] for row in rows[2:]][-3:] == [
        "**Weighted mean, tango**", "**Weighted mean, vicon**", "**Weighted mean**"]
    lines = evaluate.format_summary(r)
    assert lines[1].endswith("2σ cover (%) / σ x-y (m)")
    noisy = [line for line in lines if line.startswith("noisy ")]
    assert len(noisy) == 3  # all, vicon, tango
    assert all(line.endswith(" / 0.300") and 90 < float(line.split()[-3]) < 100 for line in noisy)
    assert all(len(line) < len(lines[1]) for line in lines if line.startswith("stationary "))


def test_one_ground_truth_source_one_weighted_mean(lake, tmp_path):
    result = evaluate.evaluate(lake, out=tmp_path / "report", plots=False)
    assert result.weighted_by_source == {}
    assert not any("only (" in line for line in evaluate.format_summary(result))
    assert "Weighted mean," not in result.report.read_text()
