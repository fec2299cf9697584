"""riotlog demo, the README's first command, on a smaller dataset."""

from __future__ import annotations

from riotlog.app import demo
from riotlog.lake import tables
from riotlog.train import runs


def test_demo_runs_every_stage_and_runs_again(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(demo, "SEQUENCES", 4)
    monkeypatch.setattr(demo, "MINUTES", 0.5)
    out = tmp_path / "demo"
    assert demo.run(out) == 0
    lake = out / "lake"
    assert len(tables.read_sequences(lake)) == 4
    assert {r["version"] for r in runs.list_runs(lake)} == {"demo-gru", "demo-riot"}
    text = capsys.readouterr().out
    assert "open in Foxglove" in text and "riotlog info" in text
    assert demo.run(out) == 0  # a second demo over the first one


def test_demo_refuses_a_folder_it_did_not_make(tmp_path):
    import pytest

    from riotlog.errors import RiotlogError

    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(RiotlogError, match="not made by riotlog demo"):
        demo.run(tmp_path)
    assert (tmp_path / "mine.txt").read_text() == "keep me"
