"""riotlog.eval.diff: the gate fails on a worse version, passes an equal one, and respects the
tolerance."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog.eval import diff
from riotlog.eval import metrics
from riotlog.eval.results import HEADING_METRICS, TABLE_METRICS
from riotlog.errors import RiotlogError
from riotlog.schemas import names
from tests.helpers.lakes import make_lake, samples, seq_ids, write_version


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Stationary, and made-up versions built from it and the repaired ground truth g:

    - ``offset``: stationary + 1 m, pointed away from the track (so its ATE must grow);
    - ``same``: stationary again;
    - ``worse3``: ``g + 1.03 (p0 - g)``: every error of stationary 3% larger.

    All hold stationary's attitude (the first pose's), so their heading errors are its own.
    """
    lake = make_lake(tmp_path_factory.mktemp("diff"), sequences=3, minutes=0.5,
                     versions=("stationary",))
    for seq_id in seq_ids(lake):
        s = samples(lake, seq_id)
        g = metrics.repair_jumps(s["pos"], s["flags"]).pos
        p0 = np.broadcast_to(s["pos"][0], g.shape)
        away = (p0 - g)[:, :2].mean(axis=0)
        offset = np.zeros(3)
        offset[:2] = away / np.linalg.norm(away)
        q0 = np.tile(s["quat"][0], (g.shape[0], 1))
        write_version(lake, seq_id, "offset", s["t_ns"], p0 + offset, q0)
        write_version(lake, seq_id, "same", s["t_ns"], np.array(p0), q0)
        write_version(lake, seq_id, "worse3", s["t_ns"], g + 1.03 * (p0 - g), q0)
    return lake


def test_a_worse_version_fails_the_gate(lake, tmp_path):
    out = tmp_path / "out"
    r = diff.diff(lake, "stationary", "offset", out=out)
    assert r.failed and "ate_m" in r.worse_weighted
    assert r.weighted_change["rte_m"][0] == pytest.approx(0.0, abs=1e-9)  # a constant offset
    ids = seq_ids(lake)
    assert sorted(r.worse_sequences) == sorted(ids)
    for row in r.rows:
        assert row.change == pytest.approx(row.b - row.a)
        if row.metric == "ate_m":
            assert row.worse and row.change_pct == pytest.approx(100 * (row.b - row.a) / row.a)
    table = pq.read_table(out / names.DIFF_TABLE)
    assert table.schema.equals(diff.DIFF_SCHEMA)
    assert table.num_rows == (len(ids) + 1) * len(diff.DIFF_METRICS)
    w = [row for row in table.to_pylist() if row["weighted"] and row["metric"] == "ate_m"]
    assert len(w) == 1 and w[0]["worse"] and w[0]["b"] > w[0]["a"]
    md = (out / names.DIFF_MARKDOWN).read_text()
    assert "**Gate FAILED**" in md
    assert all(f"traj-{s}.png" in md for s in ids)
    for p in r.plots:
        assert p.exists() and p.parent == out
    lines = diff.format_summary(r)
    assert any(line.startswith("FAILED: ") for line in lines)
    assert lines[-1] == f"report: {out / names.DIFF_MARKDOWN}"


def test_an_equal_version_passes(lake, tmp_path):
    r = diff.diff(lake, "stationary", "same", out=tmp_path, plots=False)
    assert not r.failed and not r.worse_weighted and not r.worse_sequences
    assert all(row.change == 0.0 and row.change_pct == 0.0 for row in r.rows)
    assert "**Gate passed**" in (tmp_path / names.DIFF_MARKDOWN).read_text()
    assert diff.format_summary(r)[-2].startswith("passed: ")


@pytest.mark.parametrize("tolerance, fails", [(5.0, False), (3.5, False), (2.0, True)],
                         ids=["5%", "3.5%", "2%"])
def test_the_tolerance_is_respected(lake, tmp_path, tolerance, fails):
    r = diff.diff(lake, "stationary", "worse3", tolerance_pct=tolerance, out=tmp_path,
                  plots=False)
    for f, _ in TABLE_METRICS:
        assert r.weighted_change[f][1] == pytest.approx(3.0, abs=1e-6)
    for f, _ in HEADING_METRICS:  # the same attitude as stationary's: no change
        assert r.weighted_change[f] == (0.0, 0.0)
    assert r.failed is fails
    assert sorted(r.worse_weighted) == (sorted(f for f, _ in TABLE_METRICS) if fails else [])


def test_the_default_folder_and_a_missing_version(lake):
    r = diff.diff(lake, "stationary", "same", plots=False)
    assert r.out == lake / names.LAKE_REPORTS / "diff-stationary-vs-same"
    assert (r.out / names.DIFF_MARKDOWN).exists()
    with pytest.raises(RiotlogError, match=r"no estimate version 'riot'.*has versions: "
                       r"offset, same, stationary, worse3"):
        diff.diff(lake, "stationary", "riot")
    with pytest.raises(RiotlogError, match="tolerance"):
        diff.diff(lake, "stationary", "same", tolerance_pct=-1)


def test_change_in_percent() -> None:
    assert diff.change(2.0, 3.0) == (1.0, 50.0)
    assert diff.change(0.0, 0.0) == (0.0, 0.0)
    assert diff.change(0.0, 1.0) == (1.0, math.inf)
    assert all(math.isnan(x) for x in diff.change(math.nan, 1.0))


def test_the_cli_gate_tells_a_regression_from_an_error(lake, tmp_path, capsys):
    """Exit status 0: passed; 1: B is worse; 2: the diff could not be made (a missing
    version, no lake there, a bad tolerance)."""
    from riotlog.app import cli

    def run(*args: str) -> int:
        return cli.main(["diff", *args, "--no-plots", "--out", str(tmp_path / "out")])

    assert run("stationary", "same", "--lake", str(lake)) == 0
    assert run("stationary", "offset", "--lake", str(lake)) == 1
    assert "FAILED: " in capsys.readouterr().out
    for args in (("stationary", "riot", "--lake", str(lake)),
                 ("stationary", "same", "--lake", str(tmp_path / "nowhere")),
                 ("stationary", "same", "--lake", str(lake), "--tolerance", "-3")):
        assert run(*args) == 2
        err = capsys.readouterr().err
        assert err.startswith("riotlog: error: ") and err.count("\n") == 1, err
