"""riotlog.lake.catalog (``riotlog sql``, ``riotlog catalog``): every view against the files it
reads, laziness (a query on sequences opens no samples file), bad SQL in one line with exit
status 2, the output formats read back by their own readers, and a catalog that moves with
its lake."""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from riotlog.ingest import pipeline
from riotlog.schemas import names

from riotlog.app.cli import main
from riotlog.eval import evaluate
from riotlog.lake import catalog, splits, tables
from riotlog.odometry import baselines
from riotlog.odometry import infer as odometry_infer
from tests.helpers.raw import write_pair

SPECS = [("handheld/data1", 1, 600), ("pocket/data1", 1, 500), ("trolley/data1", 1, 450)]


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("catalog")
    root = base / "oxiod"
    for i, (rel, k, n) in enumerate(SPECS):
        write_pair(root, rel, k, n=n, seed=i)
    lake = base / "lake"
    assert not pipeline.ingest(root, lake).failed
    splits.make_split(lake, "by-sequence")
    odometry_infer.infer(baselines.BaselineEstimator(names.VERSION_STATIONARY), lake, log=None)
    evaluate.evaluate(lake, out=lake / names.LAKE_REPORTS / "eval-all", plots=False)
    run = lake / names.LAKE_RUNS / "r1"
    run.mkdir(parents=True)
    (run / names.RUN_INFO).write_text(json.dumps({
        "version": "r1", "model": "riot", "split": "by-sequence", "config": {"model": {"d_model": 8}},
        "table_hashes": {"sequences": "ab"}, "best_val_loss": 0.25, "epochs": 2, "extra": 1}))
    return lake


def _q(lake: Path, sql: str) -> list[tuple]:
    result = catalog.run_query(lake, sql)
    return [tuple(r.values()) for r in result.to_pylist()]


def test_every_view_holds_what_its_files_hold(lake):
    """Each view but ``errors`` (its own test below) against the files it reads: the tables'
    views row for row and value for value, the others by the columns they add."""
    assert set(catalog.VIEW_NAMES) == {names.TABLE_SEQUENCES, names.TABLE_SAMPLES,
                                       names.TABLE_WINDOWS, names.VIEW_SPLITS, names.VIEW_RUNS,
                                       names.TABLE_ESTIMATES, names.VIEW_METRICS,
                                       names.VIEW_ERRORS}
    seqs = tables.read_sequences(lake)
    assert _q(lake, "select count(*) from samples") == [(int(sum(seqs["n_samples"].to_pylist())),)]
    assert _q(lake, "select count(*) from windows") == [(int(sum(seqs["n_windows"].to_pylist())),)]
    for view, files, keys in (
            (names.TABLE_SEQUENCES, [tables.sequences_path(lake)], ["seq_id"]),
            (names.TABLE_SAMPLES, tables.tables_dir(lake) / names.TABLE_SAMPLES, ["seq_id", "sample"]),
            (names.TABLE_WINDOWS, tables.tables_dir(lake) / names.TABLE_WINDOWS, ["seq_id", "win"])):
        paths = files if isinstance(files, list) else sorted(files.glob("*.parquet"))
        want = pa.concat_tables([pq.read_table(p) for p in paths])
        want = want.sort_by([(k, "ascending") for k in keys])
        got = catalog.run_query(lake, f"select * from {view}").sort_by([(k, "ascending") for k in keys])
        assert got.schema.names == want.schema.names, view
        assert got.cast(want.schema).equals(want), view
    split = pq.read_table(splits.split_path(lake, "by-sequence"))
    got = _q(lake, "select name, seq_id, win, label from splits order by seq_id, win")
    assert got == [("by-sequence", s, w, lab) for s, w, lab in
                   zip(split["seq_id"].to_pylist(), split["win"].to_pylist(),
                       split["split"].to_pylist())]
    assert _q(lake, "select version, model, config->>'$.model.d_model', best_val_loss from runs") \
        == [("r1", "riot", "8", 0.25)]
    assert _q(lake, "select distinct version, honest from estimates") == [("stationary", True)]
    mets = pq.read_table(lake / names.LAKE_REPORTS / "eval-all" / names.REPORT_METRICS)
    got = _q(lake, "select report, seq_id, version, ate_m from metrics order by seq_id, version")
    want = sorted(zip(["eval-all"] * mets.num_rows, mets["seq_id"].to_pylist(),
                      mets["version"].to_pylist(), mets["ate_m"].to_pylist()))
    assert got == want


def test_errors_are_the_distance_to_the_truth_sample_by_sample(lake):
    seq_id = tables.read_sequences(lake)["seq_id"][0].as_py()
    s = pq.read_table(tables.samples_path(lake, seq_id)).to_pydict()
    from riotlog.lake import estimates

    e = pq.read_table(estimates.estimates_path(lake, names.VERSION_STATIONARY, seq_id)).to_pydict()
    want = np.hypot(np.array(e["pos_x"]) - np.array(s["pos_x"]),
                    np.array(e["pos_y"]) - np.array(s["pos_y"]))
    got = _q(lake, f"select error_m from errors where seq_id = '{seq_id}' order by t_ns")
    assert np.allclose([g for (g,) in got], want)
    assert want.max() > 0.5  # the stationary estimate stays behind a walk: the errors grow


def _corrupt_samples(lake: Path) -> None:
    for p in (tables.tables_dir(lake) / names.TABLE_SAMPLES).glob("*.parquet"):
        p.write_bytes(b"not parquet at all")


def test_a_query_on_sequences_opens_no_samples_file(lake, tmp_path, capsys):
    moved = tmp_path / "lake"
    shutil.copytree(lake, moved)
    assert main(["catalog", "--lake", str(moved)]) == 0
    capsys.readouterr()
    _corrupt_samples(moved)
    assert main(["sql", "--lake", str(moved), "select count(*) as n from sequences"]) == 0
    assert capsys.readouterr().out.split()[:3] == ["n", "-", str(len(SPECS))]
    # the same query through the catalog file, from the lake folder
    code = ("import duckdb; c = duckdb.connect('lake.duckdb', read_only=True); "
            "print(c.sql('select count(*) from sequences').fetchall()[0][0])")
    r = subprocess.run([sys.executable, "-c", code], cwd=moved, capture_output=True, text=True)
    assert r.stdout.strip() == str(len(SPECS)), r.stderr
    # and samples really are unreadable now: one line, naming the files
    assert main(["sql", "--lake", str(moved), "select count(*) from samples"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "samples" in err and err.startswith("riotlog: error:")


@pytest.mark.parametrize("sql", ["selec 1", "select nope from sequences", "select * from nowhere"])
def test_bad_sql_is_one_line_and_exit_2(lake, capsys, sql):
    assert main(["sql", "--lake", str(lake), sql]) == 2
    err = capsys.readouterr().err
    assert err.startswith("riotlog: error: ") and err.count("\n") == 1


def test_bad_input_is_one_line_and_exit_2(lake, tmp_path, capsys):
    def one_line() -> str:
        err = capsys.readouterr().err
        assert err.startswith("riotlog: error: ") and err.count("\n") == 1, err
        return err

    assert main(["sql", "--lake", str(tmp_path), "select 1"]) == 2
    err = one_line()
    assert str(tmp_path) in err and "not a lake" in err
    assert main(["sql", "--lake", str(lake), "-f", str(tmp_path / "none.sql")]) == 2
    assert f"{tmp_path / 'none.sql'}: cannot read" in one_line()
    assert main(["sql", "--lake", str(lake), "select 1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "x.csv" in one_line()
    assert not (tmp_path / "x.csv").exists()


def test_formats_read_back(lake, tmp_path, capsys):
    sql = ("select seq_id, attachment, distance_m, n_windows from sequences order by seq_id")
    want = _q(lake, sql)
    assert main(["sql", "--lake", str(lake), sql, "--format", "csv"]) == 0
    rows = list(csv.reader(io.StringIO(capsys.readouterr().out)))
    assert rows[0] == ["seq_id", "attachment", "distance_m", "n_windows"]
    assert [(a, b, float(c), int(d)) for a, b, c, d in rows[1:]] == want
    assert main(["sql", "--lake", str(lake), sql, "--format", "json"]) == 0
    assert [tuple(r.values()) for r in json.loads(capsys.readouterr().out)] == want
    f = tmp_path / "q.sql"
    f.write_text(sql)
    out = tmp_path / "r.parquet"
    assert main(["sql", "--lake", str(lake), "-f", str(f), "--out", str(out)]) == 0
    assert [tuple(r.values()) for r in pq.read_table(out).to_pylist()] == want


def test_table_format_cuts_long_results_and_says_so(lake, capsys):
    assert main(["sql", "--lake", str(lake), "select * from range(250) t(i)"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 + catalog.TABLE_MAX_ROWS + 1
    assert lines[-1].startswith("(250 rows; 150 not shown")


def test_catalog_moves_with_its_lake(lake, tmp_path):
    first = tmp_path / "a"
    shutil.copytree(lake, first)
    c = catalog.write_catalog(first)
    assert set(c.views) == set(catalog.VIEW_NAMES) and c.empty == []
    moved = tmp_path / "elsewhere" / "b"
    moved.parent.mkdir()
    first.rename(moved)
    cwd = os.getcwd()
    try:
        os.chdir(moved)
        con = duckdb.connect(names.CATALOG_FILE, read_only=True)
        got = {v: con.sql(f"select count(*) from {v}").fetchall()[0][0] for v in catalog.VIEW_NAMES}
        con.close()
    finally:
        os.chdir(cwd)
    want = {v: _q(lake, f"select count(*) from {v}")[0][0] for v in catalog.VIEW_NAMES}
    assert got == want and all(want.values())


def test_views_of_a_fresh_lake_are_empty_with_their_columns(lake, tmp_path):
    fresh = tmp_path / "fresh"
    shutil.copytree(lake, fresh, ignore=shutil.ignore_patterns(
        names.LAKE_RUNS, names.LAKE_REPORTS, names.LAKE_SPLITS, names.TABLE_ESTIMATES))
    assert _q(fresh, "select count(*), count(ate_m) from metrics") == [(0, 0)]
    assert _q(fresh, "select count(version) from errors") == [(0,)]
    assert set(catalog.write_catalog(fresh).empty) == {
        names.VIEW_RUNS, names.VIEW_METRICS, names.VIEW_SPLITS, names.TABLE_ESTIMATES}


def test_a_nan_in_a_table_is_nan_to_every_query(lake, tmp_path):
    """pyarrow's statistics leave NaN out of a column's min and max, as Parquet asks: the
    views still find every NaN (isnan, isfinite), and the errors view is NULL where the
    truth has none."""
    import shutil

    copy = tmp_path / "lake"
    shutil.copytree(lake, copy)
    mets = copy / names.LAKE_REPORTS / "eval-all" / names.REPORT_METRICS
    t = pq.read_table(mets)
    ate = np.array(t["ate_m"].to_pylist(), dtype=float)
    ate[:2] = np.nan
    pq.write_table(t.set_column(t.schema.get_field_index("ate_m"), "ate_m", pa.array(ate)), mets)
    assert _q(copy, "select count(*) from metrics where isnan(ate_m)") == [(2,)]
    assert _q(copy, "select count(*) from metrics where isfinite(ate_m)") == [(t.num_rows - 2,)]

    seq_id = tables.read_sequences(copy)["seq_id"][0].as_py()
    path = tables.samples_path(copy, seq_id)
    s = pq.read_table(path)
    x = np.array(s["pos_x"].to_pylist(), dtype=float)
    x[100:130] = np.nan  # the truth lost for 0.3 s
    pq.write_table(s.set_column(s.schema.get_field_index("pos_x"), "pos_x", pa.array(x)), path)
    assert _q(copy, f"select count(*) from samples where seq_id = '{seq_id}' and isnan(pos_x)") \
        == [(30,)]
    assert _q(copy, f"select count(*) from errors where seq_id = '{seq_id}' "
                    "and error_m is null") == [(30,)]
