"""riotlog demo, the README's first command, on a smaller dataset."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pyarrow.compute as pc

from riotlog.app import cli, demo
from riotlog.ingest import oxiod, synth
from riotlog.lake import catalog, logs, splits, tables
from riotlog.schemas import names
from riotlog.train import runs

README = Path(__file__).resolve().parents[2] / "README.md"


def test_demo_runs_every_stage_and_runs_again(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(demo, "MINUTES", 0.15)  # its own sequences and scenes, shorter
    out = tmp_path / "demo"
    assert demo.run(out) == 0
    lake = out / "lake"
    trained = {"demo-gru", "demo-riot"}
    assert len(tables.read_sequences(lake)) == demo.SEQUENCES  # synth, ingest
    # split: one test sequence a placement, each on a placement and mount family training holds
    split, _ = splits.load_split(lake, demo.SPLIT)

    def seqs(part: str) -> set[str]:
        return set(split.filter(pc.equal(split["split"], part))["seq_id"].to_pylist())

    made = synth.synthesize(tmp_path / "again", sequences=demo.SEQUENCES, minutes=0.1,
                            scenes=demo.SCENES)  # the same seed: the same placements and mounts
    carried = {oxiod.sequence_id(s.folder, s.index): (s.attachment, s.mount) for s in made}
    tested = [carried[i] for i in sorted(seqs("test"))]
    trains = {carried[i] for i in seqs("train")}
    assert sorted(a for a, _ in tested) == ["handbag", "handheld", "pocket", "trolley"]
    assert all(t in trains for t in tested), (tested, trains)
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
    assert answer.rstrip().endswith(f"({demo.SEQUENCES} rows)")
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


def test_the_demo_tests_each_placement_on_a_mount_family_its_training_holds(tmp_path):
    """held_out: one sequence of each placement of the demo's scenes, each of a placement
    and mount family another (training) sequence has; none where no family repeats."""
    made = synth.synthesize(tmp_path / "a", sequences=demo.SEQUENCES, minutes=0.1,
                            scenes=demo.SCENES)
    held = demo.held_out(made)
    assert sorted(s.attachment for s in held) == ["handbag", "handheld", "pocket", "trolley"]
    trains = [s for s in made if s not in held]
    assert all(any((t.attachment, t.mount) == (s.attachment, s.mount) for t in trains)
               for s in held)
    sql = demo.split_sql(made)
    assert all(f"'{oxiod.sequence_id(s.folder, s.index)}'" in sql for s in held)
    few = synth.synthesize(tmp_path / "b", sequences=4, minutes=0.1, scenes=demo.SCENES[4:])
    assert demo.held_out(few) == []  # two pockets, two bags: four families, no repeat
