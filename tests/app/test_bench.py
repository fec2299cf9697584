"""riotlog bench: each stage against its floor, measured in the same run.

No figure is asserted against a time (benchmarks are not timed unit tests): the tests check
what each bench measured (its data, its counts, against what the test derives itself), that
every figure it reports is there and positive, that the targets it prints are the module's,
and that the table prints the figures of the JSON.
"""

from __future__ import annotations

import pytest


def _positive(r: dict, *keys: str) -> None:
    for k in keys:
        assert r[k] > 0, k


def test_bench_train_reports_loader_and_floor() -> None:
    from riotlog.app.bench import bench_train
    from riotlog.train.bench import TARGET_LOADER_RATIO, format_result

    r = bench_train("gru", steps=2, warmup=1, batch_size=4, device="cpu", minutes=0.5)
    assert r["model"] == "gru" and r["batch_size"] == 4 and r["target_ratio"] == TARGET_LOADER_RATIO
    assert r["steps"] == 2 and r["warmup"] == 1 and r["cycle"] == 1
    _positive(r, "samples_per_s", "floor_samples_per_s", "ratio", "pair_ratio_median",
              "floor_ms_per_step", "loader_alone_ms_per_batch", "train_windows")
    assert r["config"]["model"]["gru_hidden"] == 200  # the paper configuration
    lines = format_result(r)
    assert len(lines) == 5
    assert f"ratio floor/loader {r['ratio']:.3f}" in lines[3]
    assert f"the target <= {TARGET_LOADER_RATIO:.2f}" in lines[3]
    assert f"{r['train_windows']} train windows" in lines[4]


def test_bench_infer_times_the_estimator_and_the_models_floor() -> None:
    from riotlog.app.bench import synthetic_inputs
    from riotlog.train.bench import TARGET_INFER_SHARE, bench_infer, format_infer
    from riotlog.train.config import builtin_config

    seqs = synthetic_inputs(3, 0.1)  # 600 samples each: windows of 100 every 50, 11 a sequence
    assert [s.n for s in seqs] == [600] * 3
    r = bench_infer(seqs, "gru", passes=1, repeats=2)
    assert r["sequences"] == 3 and r["repeats"] == 2 and r["passes"] == 1
    assert r["windows"] == 3 * 11
    assert r["input_frame"] == builtin_config("gru-small").train.input_frame
    assert r["target_share"] == TARGET_INFER_SHARE
    _positive(r, "windows_per_s", "floor_windows_per_s", "model_windows_per_s",
              "model_floor_windows_per_s", "speedup", "model_speedup", "share", "estimator_over_model",
              "pair_speedup_median")
    assert min(r["batched_spread"], r["floor_spread"], r["model_spread"]) >= 0
    _positive(r, "ekf_windows_per_s", "ekf_over_single")
    assert r["ekf_spread"] >= 0
    _positive(r, "ensemble_windows_per_s", "ensemble_over_single")
    assert r["ensemble_members"] == 3 and r["ensemble_spread"] >= 0
    lines = format_infer(r)
    assert len(lines) == 9
    assert f"{r['windows']} windows" in lines[0] and "level frame" in lines[0]
    assert f"speed-up {r['speedup']:.2f}" in lines[3]
    assert f"speed-up {r['model_speedup']:.2f}" in lines[4]
    assert f"takes {r['estimator_over_model']:.2f}x its model's" in lines[5]
    assert f"share of the model's speed-up {r['share']:.2f}" in lines[6]
    assert f"the target >= {TARGET_INFER_SHARE:g}" in lines[6]
    assert ("meets" in lines[6]) == (r["share"] >= TARGET_INFER_SHARE)
    assert f"RUN-ekf (the recursion, then the filter)  {r['ekf_windows_per_s']:.1f}" in lines[7]
    assert f"{r['ekf_over_single']:.2f}x the single model's rate" in lines[7]
    assert f"ensemble of 3, batched {r['ensemble_windows_per_s']:10.1f} windows/s" in lines[8]


def test_interleaved_alternates_the_order_and_summarises_medians() -> None:
    from riotlog.timing import interleaved, summarise

    calls = []
    times = interleaved({"a": lambda: calls.append("a") or 2.0,
                         "b": lambda: calls.append("b") or 1.0}, repeats=4)
    assert calls == ["a", "b", "b", "a", "a", "b", "b", "a"]
    s = summarise({"a": [2.0, 4.0, 3.0], "b": [1.0, 1.0, 2.0]}, "a", "b")
    assert s["a_s"] == 3.0 and s["b_s"] == 1.0 and s["a_spread"] == pytest.approx(2 / 3, abs=1e-3)
    assert s["pair_ratio_median"] == 2.0 and times == {"a": [2.0] * 4, "b": [1.0] * 4}


def test_median_of_takes_a_sides_own_times_or_its_wall_time(monkeypatch) -> None:
    from riotlog import timing

    own = iter([3.0, 1.0, 2.0])
    assert timing.median_of(3, lambda: next(own)) == 2.0
    clock = iter([0.0, 5.0, 10.0, 11.0, 20.0, 23.0])  # three calls: 5, 1 and 3 s of wall time
    monkeypatch.setattr(timing.time, "perf_counter", lambda: next(clock))
    assert timing.median_of(3, lambda: None) == 3.0


def test_bench_logs_reads_the_same_messages_both_ways_and_times_both_sides(tmp_path) -> None:
    from riotlog.app.benchlogs import (TARGET_INFER_RATIO, TARGET_READ_SPEEDUP,
                                       TARGET_WRITE_RATIO, bench_logs, format_logs)
    from riotlog.ingest import synth

    r = bench_logs(sequences=2, repeats=1, minutes=0.2)
    assert r["sequences"] == 2 and r["samples"] == 2 * 1200 and r["held_versions"] == 3
    assert r["data"] == "synthetic Vicon-room sequences of 0.2 min"
    assert r["read_messages"] == 2 * r["samples"]  # /imu and /gt/pose, a message a sample each
    # the CSV bytes of the same synthetic sequences, made here
    made = synth.synthesize(tmp_path, seed=1, sequences=2, minutes=0.2)
    csv = sum(p.stat().st_size for s in made for p in (s.imu_path, s.vi_path))
    assert r["source_bytes_per_sample"] == pytest.approx(csv / r["samples"], abs=0.05)
    assert r["infer"]["ingest_s"] == r["write"]["ingest_s"]  # one floor, the same rounds
    _positive(r, "read_speedup", "write_ratio", "infer_ratio", "log_mb_with_versions")
    _positive(r["read"], "bulk_s", "mcap_s")
    _positive(r["write"], "write_s", "ingest_s")
    _positive(r["infer"], "infer_s")
    assert (r["target_read_speedup"], r["target_write_ratio"], r["target_infer_ratio"]) == (
        TARGET_READ_SPEEDUP, TARGET_WRITE_RATIO, TARGET_INFER_RATIO)
    lines = format_logs(r)
    assert len(lines) == 12
    assert lines[0].startswith("logs: 2 synthetic Vicon-room sequences of 0.2 min, 2,400 samples")
    assert f"speedup {r['read_speedup']:.1f}x" in lines[4]
    assert f"the target >= {TARGET_READ_SPEEDUP:g}x" in lines[4]
    assert "the floor, ingesting the same sequences" in lines[5]
    assert f"ratio {r['write_ratio']:.3f}" in lines[8]
    assert f"the target <= {TARGET_WRITE_RATIO:g})" in lines[8]
    assert f"ratio {r['infer_ratio']:.3f}" in lines[11]
    assert f"the target <= {TARGET_INFER_RATIO:g})" in lines[11]


def test_bench_logs_takes_the_vicon_room_sequences_of_a_tree(tmp_path) -> None:
    """A large-scale sequence's ingest aligns its Tango ground truth (about three times a
    Vicon sequence's ingest a sample): the floor would flatter the ratios, so it is passed over."""
    from riotlog.app.benchlogs import _sources
    from riotlog.errors import RiotlogError
    from riotlog.ingest import oxiod, synth

    root = tmp_path / "tree"
    synth.synthesize(root, seed=0, sequences=1, minutes=0.2, large_scale=2)
    assert len(oxiod.discover(root).sequences) == 3
    out, data = _sources(root, 1, tmp_path / "a")
    got = oxiod.discover(out).sequences
    assert [s.gt_source for s in got] == ["vicon"] and data.startswith("Vicon-room sequences of")
    with pytest.raises(RiotlogError, match="1 Vicon-room sequences, the benchmark wants 2"):
        _sources(root, 2, tmp_path / "b")


def test_bench_replay_gets_every_message_of_a_log_with_four_versions() -> None:
    from riotlog.app.benchlogs import TARGET_REALTIME_FACTOR, bench_replay, format_replay

    r = bench_replay(repeats=1, minutes=0.2)
    # /imu, /gt/pose, /gt/travel, /gt/trail, /gt/path, /tf; each version's pose, travel,
    # trail, path, tf and error: 1200 messages a sample channel (imu, poses, error), 240 a
    # transform channel and a travel channel (TF_RATE_HZ), and the trails and paths besides
    assert r["versions"] == 4 and r["channels"] == 6 + 4 * 6
    per_trajectory = 1200 * 2 + 240 * 2
    assert r["messages"] > 5 * per_trajectory and r["log_seconds"] == pytest.approx(12, abs=0.1)
    assert r["target_realtime_factor"] == TARGET_REALTIME_FACTOR
    _positive(r, "replay_s", "sdk_floor_s", "realtime_factor", "floor_realtime_factor", "ratio")
    lines = format_replay(r)
    assert len(lines) == 4
    assert f"{r['messages']:,} messages" in lines[0] and f"{r['realtime_factor']:6.1f}x" in lines[1]
    assert f"the target >= {TARGET_REALTIME_FACTOR:g}x" in lines[3]


def test_bench_ingest_reports_medians_of_ingest_and_floor() -> None:
    from riotlog.app.bench import TARGET_INGEST_RATIO, TARGET_INGEST_RSS_MB, bench_ingest

    r = bench_ingest(3000, repeats=1)  # the interleaving itself: the test above
    assert r["rows"] >= 3000 and r["sequences"] == 1 and r["repeats"] == 1
    assert (r["target_ratio"], r["target_peak_rss_mb"]) == (TARGET_INGEST_RATIO,
                                                            TARGET_INGEST_RSS_MB)
    _positive(r, "seconds", "floor_seconds", "ratio", "ingest_s", "floor_s", "peak_rss_mb",
              "mcap_bytes_per_sample", "attachment_bytes_per_sample")
    assert r["ingest_spread"] >= 0
    # the process's startup is timed apart, and counted in by the second ratio
    assert r["startup_s"] > 0 and r["ratio_with_startup"] > r["ratio"]
