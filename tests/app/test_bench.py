"""riotlog bench: each stage against its floor, measured in the same run."""

from __future__ import annotations

import pytest


def test_bench_train_reports_loader_and_floor() -> None:
    from riotlog.app.bench import bench_train
    from riotlog.train.bench import TARGET_LOADER_RATIO, format_result

    r = bench_train("gru", steps=2, warmup=1, batch_size=4, device="cpu", minutes=0.5)
    assert r["model"] == "gru" and r["batch_size"] == 4 and r["target_ratio"] == TARGET_LOADER_RATIO
    assert r["samples_per_s"] > 0 and r["floor_samples_per_s"] > 0
    assert r["ratio"] == pytest.approx(r["floor_samples_per_s"] / r["samples_per_s"], rel=1e-3)
    assert r["config"]["model"]["gru_hidden"] == 200  # the paper configuration
    assert len(format_result(r)) == 5
