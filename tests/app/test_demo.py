"""riotlog demo, the README's first command, on a smaller dataset."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from riotlog.app import cli, demo
from riotlog.lake import catalog, logs, splits, tables
from riotlog.schemas import names
from riotlog.train import runs

README = Path(__file__).resolve().parents[2] / "README.md"


def test_demo_runs_every_stage_and_runs_again(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(demo, "SEQUENCES", 4)
    monkeypatch.setattr(demo, "MINUTES", 0.5)
    out = tmp_path / "demo"
    assert demo.run(out) == 0
    lake = out / "lake"
    trained = {"demo-gru", "demo-riot"}
    assert len(tables.read_sequences(lake)) == 4  # synth, ingest
    assert splits.split_path(lake, demo.SPLIT).is_file()  # split
    assert {r["version"] for r in runs.list_runs(lake)} == trained  # train
    held = [set(logs.log_versions(p)) for p in sorted((lake / names.LAKE_LOGS).glob("*.mcap"))]
    assert any(trained <= versions for versions in held)  # infer, on the test sequences
    reports = lake / names.LAKE_REPORTS
    eval_dir = reports / f"{names.REPORT_EVAL_PREFIX}{demo.REPORT_NAME}"
    assert (eval_dir / names.REPORT_MARKDOWN).is_file()  # eval
    diffs = [p for p in reports.glob(names.report_diff_dir("*", "*"))]
    assert [(p / names.DIFF_MARKDOWN).is_file() for p in diffs] == [True]  # diff
    assert (lake / "layout.json").is_file()  # and the Foxglove layout
    text = capsys.readouterr().out
    assert "open in Foxglove" in text and "riotlog info" in text
    # the query it suggests is riotlog's own (no duckdb program is installed), and answers
    suggested = next(x for x in text.splitlines() if x.startswith("query the tables:"))
    argv = shlex.split(suggested.removeprefix("query the tables:"))
    assert argv[:4] == ["riotlog", "sql", "--lake", str(lake)]
    assert cli.main(argv[1:]) == 0
    answer = capsys.readouterr().out
    assert answer.splitlines()[0].split() == ["seq_id", "attachment", "activity", "distance_m"]
    assert answer.rstrip().endswith("(4 rows)")
    # the README's questions of the demo lake run on it, and answer
    queries = re.findall(r'riotlog sql --lake riotlog-demo/lake "\n(.*?)"\n```', README.read_text(),
                         re.DOTALL)
    assert len(queries) == 5
    results = [catalog.run_query(lake, q) for q in queries]
    assert all(r is not None and r.num_rows > 0 for r in results)
    assert min(results[4].column("from_s").to_pylist()) == 0  # from each sequence's start
    assert demo.run(out) == 0  # a second demo over the first one


def test_demo_refuses_a_folder_it_did_not_make(tmp_path):
    import pytest

    from riotlog.errors import RiotlogError

    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(RiotlogError, match="not made by riotlog demo"):
        demo.run(tmp_path)
    assert (tmp_path / "mine.txt").read_text() == "keep me"
