"""riotlog bench scale: ingest and infer on Ray and a local S3 lake against --jobs 2 on a folder.

A small run (two synthetic sequences, one repeat): every figure the bench reports is there,
a number, and what the test can derive itself (the sequences, their minutes, the bytes every
object-store side must have moved); the targets printed are the module's; the CLI prints the
JSON and the table of one result. No figure is asserted against a time. Without Ray or moto
these tests fail: the bench is part of the product.
"""

from __future__ import annotations

import json
import numbers
from pathlib import Path

import pytest

SEQUENCES, MINUTES = 2, 0.2


@pytest.fixture(scope="module")
def scale(tmp_path_factory) -> dict:  # type: ignore[no-untyped-def]
    import moto  # noqa: F401 - a missing server fails here, never skips
    import ray  # noqa: F401

    from riotlog.app import benchscale
    from riotlog.ingest import synth

    root = tmp_path_factory.mktemp("scale") / "oxiod"
    synth.synthesize(root, seed=3, sequences=SEQUENCES, minutes=MINUTES)
    return benchscale.bench_scale(root, repeats=1)


def _number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def test_bench_scale_reports_every_figure(scale: dict) -> None:
    from riotlog.app.benchscale import JOBS, OVERHEAD_TASKS, TARGET_RATIO

    r = scale
    assert r["sequences"] == SEQUENCES and r["repeats"] == 1 and r["jobs"] == JOBS == 2
    assert r["sequence_minutes"] == pytest.approx(SEQUENCES * MINUTES, rel=0.05)
    assert r["target_ratio"] == TARGET_RATIO == 1.5 and r["overhead_tasks"] == OVERHEAD_TASKS
    for k in ("ingest_ratio", "infer_ratio", "ray_task_overhead_ms", "ray_start_s",
              "lake_bytes_per_sequence", "log_bytes_per_sequence"):
        assert _number(r[k]) and r[k] > 0, k
    for what in ("ingest", "infer"):
        s = r[what]
        assert s["ray_s3_s"] > 0 and s["jobs_folder_s"] > 0
        assert r[f"{what}_ratio"] == pytest.approx(s["ray_s3_s"] / s["jobs_folder_s"], rel=1e-2)
        assert all(_number(s[k]) for k in ("ray_s3_spread", "jobs_folder_spread",
                                           "pair_ratio_median", "pair_ratio_spread"))
        assert [len(v) for v in r["rounds"][what].values()] == [1, 1]
        assert r["requests_per_sequence"][what] > 0
        cpu = r["cpu_s_per_sequence_minute"][what]
        assert cpu["ray_s3"] == pytest.approx(s["ray_s3_s"] * JOBS / r["sequence_minutes"],
                                              rel=1e-2)
    # the workers' requests are counted with the driver's: each sequence's objects went up
    # (its log, its samples and windows tables) from the Ray tasks, not from the driver
    assert r["requests_per_sequence"]["ingest"] >= 3
    assert r["bytes_up_per_sequence"]["ingest"] >= r["lake_bytes_per_sequence"]
    # infer: each log read by its task and written again with one more version
    assert r["bytes_down_per_sequence"]["infer"] >= r["log_bytes_per_sequence"]
    assert r["bytes_up_per_sequence"]["infer"] >= r["log_bytes_per_sequence"]
    # ... by its task: the driver of infer --ray pulls the small tables, not the logs (nor
    # the samples tables) a second time
    assert r["bytes_down_per_sequence"]["infer"] < 1.5 * r["log_bytes_per_sequence"]


def test_bench_scale_prints_the_figures_and_the_targets(scale: dict) -> None:
    from riotlog.app.benchscale import format_scale

    r = scale
    text = "\n".join(format_scale(r))
    for what in ("ingest", "infer"):
        ratio = r[f"{what}_ratio"]
        line = next(x for x in text.splitlines() if f"{what}_ratio {ratio:.3f}" in x)
        assert "the target <= 1.5" in line
        assert ("meets" in line) == (ratio <= 1.5) and ("MISSES" in line) == (ratio > 1.5)
        assert f"{r[what]['ray_s3_s']:8.2f} s" in text and f"{r[what]['jobs_folder_s']:8.2f} s" in text
        assert (f"requests_per_sequence {what}: {r['requests_per_sequence'][what]:.1f} requests"
                in text)
    assert f"ray_task_overhead_ms {r['ray_task_overhead_ms']:.2f}" in text
    assert f"{r['sequences']} sequences of {r['root']}" in text


def test_cli_bench_scale_prints_one_result(scale: dict, monkeypatch, capsys, tmp_path: Path) -> None:
    """``riotlog bench scale --root R --repeats N [--json]`` hands R and N to the bench and
    prints its result (the result is the module's run above, not run again)."""
    from riotlog.app import benchscale, cli

    got: list[tuple] = []

    def bench(root, repeats):  # type: ignore[no-untyped-def]
        got.append((root, repeats))
        return scale

    monkeypatch.setattr(benchscale, "bench_scale", bench)
    assert cli.main(["bench", "scale", "--root", str(tmp_path), "--repeats", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == scale
    assert cli.main(["bench", "scale"]) == 0
    assert capsys.readouterr().out.strip() == "\n".join(benchscale.format_scale(scale))
    assert got == [(tmp_path, 2), (None, 5)]


def test_bench_scale_root_defaults_and_refusals(monkeypatch, tmp_path: Path) -> None:
    from riotlog.app import benchscale
    from riotlog.errors import RiotlogError

    monkeypatch.setenv("RIOTLOG_OXIOD_ROOT", str(tmp_path / "there"))
    assert benchscale.default_root() == tmp_path / "there"
    monkeypatch.delenv("RIOTLOG_OXIOD_ROOT")
    assert benchscale.default_root() == Path("../shared/oxiod")
    with pytest.raises(RiotlogError, match="no OxIOD tree here"):
        benchscale.bench_scale(tmp_path / "missing", repeats=1)
    with pytest.raises(RiotlogError, match="no syn/imuK.csv"):
        benchscale.bench_scale(tmp_path, repeats=1)
