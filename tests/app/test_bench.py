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
    assert r["loader_step_spread"] >= 0 and r["floor_step_spread"] >= 0 and r["pair_ratio_median"] > 0


def test_bench_infer_times_both_sides_interleaved_and_reports_medians() -> None:
    import numpy as np

    from riotlog.train.bench import bench_infer, format_infer

    rng = np.random.default_rng(0)
    feats = [rng.normal(size=(n, 9)).astype(np.float32) for n in (250, 320, 400)]
    r = bench_infer(feats, "gru", passes=1, repeats=2)
    assert r["sequences"] == 3 and r["repeats"] == 2 and r["windows"] > 3
    assert r["windows_per_s"] > 0 and r["floor_windows_per_s"] > 0
    assert r["speedup"] == pytest.approx(r["windows_per_s"] / r["floor_windows_per_s"], rel=0.02)
    assert r["batched_spread"] >= 0 and r["pair_speedup_median"] > 0
    assert len(format_infer(r)) == 4


def test_interleaved_alternates_the_order_and_summarises_medians() -> None:
    from riotlog.timing import interleaved, summarise

    calls = []
    times = interleaved({"a": lambda: calls.append("a") or 2.0,
                         "b": lambda: calls.append("b") or 1.0}, repeats=4)
    assert calls == ["a", "b", "b", "a", "a", "b", "b", "a"]
    s = summarise({"a": [2.0, 4.0, 3.0], "b": [1.0, 1.0, 2.0]}, "a", "b")
    assert s["a_s"] == 3.0 and s["b_s"] == 1.0 and s["a_spread"] == pytest.approx(2 / 3, abs=1e-3)
    assert s["pair_ratio_median"] == 2.0 and times == {"a": [2.0] * 4, "b": [1.0] * 4}


def test_median_of_takes_a_sides_own_times_or_its_wall_time() -> None:
    import time

    from riotlog.timing import median_of

    own = iter([3.0, 1.0, 2.0])
    assert median_of(3, lambda: next(own)) == 2.0
    assert median_of(3, lambda: time.sleep(0.01)) >= 0.01


def test_bench_logs_reads_the_same_messages_both_ways_and_times_both_sides() -> None:
    from riotlog.app.benchlogs import bench_logs, format_logs

    r = bench_logs(sequences=2, repeats=1, minutes=0.2)
    assert r["sequences"] == 2 and r["samples"] == 2 * 1200 and r["held_versions"] == 3
    assert r["read_messages"] == 2 * r["samples"]  # /imu and /gt/pose, a message a sample each
    assert r["read"]["bulk_s"] > 0 and r["read"]["mcap_s"] > 0 and r["write"]["ingest_s"] > 0
    assert r["read_speedup"] == pytest.approx(r["read"]["mcap_s"] / r["read"]["bulk_s"], rel=0.01)
    assert r["infer"]["infer_s"] > 0 and r["infer"]["ingest_s"] == r["write"]["ingest_s"]
    assert r["infer_ratio"] == pytest.approx(r["infer"]["infer_s"] / r["infer"]["ingest_s"],
                                             rel=0.01)
    assert len(format_logs(r)) == 12


def test_bench_replay_gets_every_message_of_a_log_with_four_versions() -> None:
    from riotlog.app.benchlogs import bench_replay, format_replay
    from riotlog.schemas import names

    r = bench_replay(repeats=1, minutes=0.2)
    assert r["versions"] == 4 and r["channels"] == 4 + 4 * 4
    per_s = names.SYN_RATE_HZ
    assert r["messages"] > 1200 * 2 + 4 * 1200 * 2 and r["log_seconds"] == pytest.approx(12, abs=0.1)
    assert r["realtime_factor"] == pytest.approx(r["log_seconds"] / r["replay_s"], rel=0.02)
    assert r["messages_per_s"] > per_s and len(format_replay(r)) == 4


def test_bench_ingest_reports_medians_of_ingest_and_floor() -> None:
    from riotlog.app.bench import bench_ingest

    r = bench_ingest(3000, repeats=1)  # the interleaving itself: the test above
    assert r["rows"] >= 3000 and r["repeats"] == 1
    assert r["seconds"] == pytest.approx(r["ingest_s"], abs=1e-3) and r["floor_seconds"] > 0
    # the ratio is of the unrounded medians; floor_seconds is rounded to 1 ms, floor_s to 0.1 ms
    assert r["ratio"] == pytest.approx(r["ingest_s"] / r["floor_s"], rel=0.02)
    assert r["ingest_spread"] >= 0 and r["peak_rss_mb"] > 0
    # the process's startup is timed apart, and counted in by the second ratio
    assert r["startup_s"] > 0
    assert r["ratio_with_startup"] == pytest.approx(
        (r["ingest_s"] + r["startup_s"]) / r["floor_s"], rel=0.02)
