"""``riotlog bench``: a stage timed against a floor measured in the same run.

``train`` and ``infer``: see :mod:`riotlog.train.bench`; this module makes their synthetic
data (``synthesize`` -> ``ingest`` -> a split) and hands it over.

``ingest``: a synthetic corpus of at least ``rows`` IMU rows is ingested with ``--jobs 1``
in a fresh process (its peak RSS is that process's); the floor is ``polars.read_csv`` of
the same CSV files. Both are timed in a process that has loaded its libraries: the floor's
has polars imported, and the ingest's process runs :func:`riotlog.ingest.pipeline.prepare`
(polars, pyarrow's pandas, the compiled encoder) before its clock starts. That startup is
reported apart (``startup_s``, and ``ratio_with_startup`` counting it in): it is the same
for one sequence as for a thousand. Each round ingests into a new, empty lake (the last
round's removed before the clock starts): replacing a lake's files would add the kernel's
work of freeing the old ones (16 ms a 20 MB log here) to what is timed. Ingest and floor
are repeated, interleaved (the order alternating from round to round); the medians, their
spreads and the ratio of the medians are reported. The floor takes half a second against
ingest's several, so one read of it swings with whatever else the machine does in that half
second: each round's floor is the median of :data:`FLOOR_READS` reads.

``logs`` and ``replay``: see :mod:`riotlog.app.benchlogs`; ``scale`` (Ray and the object
store): :mod:`riotlog.app.benchscale`.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from riotlog.app import console
from riotlog.timing import DEFAULT_REPEATS

TARGET_INGEST_RATIO = 4.0
TARGET_INGEST_RSS_MB = 1500.0
ROWS_PER_SEQUENCE = 50_000
FLOOR_READS = 5  #: reads of the floor a round, their median its time


def _ingest_child(root: str, lake: str, conn) -> None:
    t0 = time.perf_counter()
    from riotlog.ingest import pipeline

    pipeline.prepare()
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = pipeline.ingest(Path(root), Path(lake), jobs=1, force=True)
    seconds = time.perf_counter() - t0
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    conn.send((seconds, startup, rss_kb, [r.error for r in report.failed]))


def _floor(files: list[Path]) -> float:
    """polars.read_csv of every file, all columns as Float64 (what ingest needs)."""
    import polars as pl

    schemas = {}
    for f in files:
        with open(f) as fh:
            n = fh.readline().count(",") + 1
        schemas[f] = {f"c{i}": pl.Float64 for i in range(n)}
    t0 = time.perf_counter()
    for f in files:
        pl.read_csv(f, has_header=False, schema=schemas[f])
    return time.perf_counter() - t0


def _ingest_once(root: Path, lake: Path) -> tuple[float, float, int]:
    """One ingest with ``--jobs 1`` in a fresh process: (seconds, the process's startup
    seconds before it, its peak RSS in kB)."""
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_ingest_child, args=(str(root), str(lake), child))
    proc.start()
    seconds, startup, rss_kb, errors = parent.recv()
    proc.join()
    if errors:
        raise RuntimeError(f"ingest failed during the benchmark: {errors[0]}")
    return seconds, startup, rss_kb


def bench_ingest(rows: int, repeats: int = DEFAULT_REPEATS) -> dict:
    from riotlog.timing import interleaved, median_of, summarise
    from riotlog.ingest import synth

    sequences = max(1, math.ceil(rows / ROWS_PER_SEQUENCE))
    minutes = rows / sequences / 6000.0
    with tempfile.TemporaryDirectory(prefix="riotlog-bench-") as tmp:
        root, lake = Path(tmp) / "oxiod", Path(tmp) / "lake"
        made = synth.synthesize(root, seed=1, sequences=sequences, minutes=minutes)
        n_rows = sum(s.n_rows for s in made)
        files = sorted(root.rglob("*.csv"))
        files = [f for f in files if f.name.startswith(("imu", "vi"))]
        rss: list[int] = []
        startups: list[float] = []

        def ingest() -> float:
            shutil.rmtree(lake, ignore_errors=True)  # each round makes a new lake
            seconds, startup, rss_kb = _ingest_once(root, lake)
            rss.append(rss_kb)
            startups.append(startup)
            return seconds

        def floor() -> float:
            return median_of(FLOOR_READS, lambda: _floor(files))

        times = interleaved({"ingest": ingest, "floor": floor}, repeats)
        log_bytes = sum(p.stat().st_size for p in (lake / "logs").glob("*.mcap"))
        csv_bytes = sum(f.stat().st_size for f in files)
    s = summarise(times, "ingest", "floor")
    seconds, floor = s["ingest_s"], s["floor_s"]
    startup = statistics.median(startups)
    return {
        "rows": n_rows,
        "sequences": sequences,
        "repeats": repeats,
        "seconds": round(seconds, 3),
        "floor_seconds": round(floor, 3),
        "rows_per_s": round(n_rows / seconds),
        "floor_rows_per_s": round(n_rows / floor),
        "ratio": round(seconds / floor, 3),
        "target_ratio": TARGET_INGEST_RATIO,
        "startup_s": round(startup, 3),
        "ratio_with_startup": round((seconds + startup) / floor, 3),
        **s,
        "mcap_bytes_per_sample": round(log_bytes / n_rows, 1),
        "attachment_bytes_per_sample": round(csv_bytes / n_rows, 1),
        "peak_rss_mb": round(max(rss) / 1024.0, 1),
        "target_peak_rss_mb": TARGET_INGEST_RSS_MB,
    }


BENCH_SPLIT = "bench"
TRAIN_SEQUENCES, TRAIN_MINUTES = 4, 2.0
INFER_SEQUENCES, INFER_MINUTES = 8, 1.0


def bench_train(model: str, steps: int = 10, device: str = "auto", *, seed: int = 0,
                sequences: int = TRAIN_SEQUENCES, minutes: float = TRAIN_MINUTES, **options) -> dict:
    """A synthetic lake, ingested with the paper configuration's window, and its
    ``by-sequence`` split, timed by :func:`riotlog.train.bench.bench_train` (``options``:
    its warmup, batch_size and cycle)."""
    from riotlog.ingest import pipeline, synth
    from riotlog.lake import splits
    from riotlog.schemas import names
    from riotlog.train import bench
    from riotlog.train.config import builtin_config

    window = builtin_config(f"{model}-paper").model.window
    with tempfile.TemporaryDirectory(prefix="riotlog-bench-train-") as tmp:
        root, lake = Path(tmp) / "oxiod", Path(tmp) / "lake"
        synth.synthesize(root, seed=seed, sequences=sequences, minutes=minutes)
        pipeline.ingest(root, lake, window=window, stride=names.DEFAULT_STRIDE)
        splits.make_split(lake, BENCH_SPLIT, builtin="by-sequence")
        return bench.bench_train(lake, BENCH_SPLIT, model, steps=steps, device=device, seed=seed,
                                 **options)


def synthetic_inputs(sequences: int, minutes: float, seed: int = 0) -> list:
    """Synthetic sequences read as ingest reads them, given as an estimator is given them
    (:class:`~riotlog.odometry.estimator.SequenceInput`: the IMU stream and the first pose)."""
    import numpy as np

    from riotlog.ingest import convert, oxiod, synth
    from riotlog.odometry.estimator import SequenceInput

    with tempfile.TemporaryDirectory(prefix="riotlog-bench-infer-") as tmp:
        synth.synthesize(Path(tmp), seed=seed, sequences=sequences, minutes=minutes)
        seqs = []
        for src in oxiod.discover(Path(tmp)).sequences:
            rec = convert.to_recording(src, oxiod.read_csv(src.imu_path, oxiod.IMU_COLUMNS),
                                       oxiod.read_csv(src.vicon_path, oxiod.VICON_COLUMNS))
            seqs.append(SequenceInput(rec.seq_id, src.imu_path, rec.t_ns, rec.gyro, rec.accel,
                                      rec.mag, rec.attitude.astype(np.float64), rec.pos[0],
                                      rec.quat[0], None))
    return seqs


def bench_infer(model: str, seed: int = 0, repeats: int = DEFAULT_REPEATS) -> dict:
    """:func:`synthetic_inputs` timed by :func:`riotlog.train.bench.bench_infer`."""
    from riotlog.train import bench

    seqs = synthetic_inputs(INFER_SEQUENCES, INFER_MINUTES, seed)
    return bench.bench_infer(seqs, model, seed=seed, repeats=repeats)


def run(what: str, rows: int = 1_000_000, model: str = "riot", steps: int = 10,
        device: str = "auto", as_json: bool = False, root: Path | None = None,
        sequences: int = 8, repeats: int = DEFAULT_REPEATS) -> int:
    from riotlog.app import benchlogs
    from riotlog.errors import RiotlogError
    from riotlog.train.bench import format_infer, format_result

    if repeats < 1 or sequences < 1:
        raise RiotlogError(f"--repeats and --sequences must be at least 1 "
                           f"(got {repeats}, {sequences})")
    if what in ("logs", "replay"):
        if what == "logs":
            result = benchlogs.bench_logs(root, sequences, repeats)
            lines = benchlogs.format_logs(result)
        else:
            result = benchlogs.bench_replay(root, repeats)
            lines = benchlogs.format_replay(result)
        console.out(json.dumps(result) if as_json else "\n".join(lines))
        return 0
    if what == "scale":
        from riotlog.app import benchscale

        result = benchscale.bench_scale(root, repeats)
        console.out(json.dumps(result) if as_json else "\n".join(benchscale.format_scale(result)))
        return 0

    if what == "infer":
        result = bench_infer(model, repeats=repeats)
        console.out(json.dumps(result) if as_json else "\n".join(format_infer(result)))
        return 0
    if what == "train":
        result = bench_train(model, steps=steps, device=device)
        if as_json:
            console.out(json.dumps({k: v for k, v in result.items() if k != "config"}))
        else:
            for line in format_result(result):
                console.out(line)
        return 0
    result = bench_ingest(rows, repeats)
    if as_json:
        console.out(json.dumps(result))
        return 0
    r = result
    console.out(f"ingest of {r['rows']:,} IMU rows in {r['sequences']} sequences, --jobs 1; "
                f"{r['repeats']} interleaved repeats, medians (spread = (max - min) / median)")
    console.out(f"  ingest  {r['seconds']:8.2f} s  {r['rows_per_s']:>12,} rows/s  "
                f"(spread {r['ingest_spread']:.2f}; after {r['startup_s']:.2f} s of the "
                "process's startup: imports, the compiled encoder)")
    console.out(f"  floor   {r['floor_seconds']:8.2f} s  {r['floor_rows_per_s']:>12,} rows/s  "
                f"(spread {r['floor_spread']:.2f}; polars.read_csv of the same files)")
    ok = "meets" if r["ratio"] <= TARGET_INGEST_RATIO else "MISSES"
    console.out(f"  ratio ingest/floor {r['ratio']:.2f}  (per round: median "
                f"{r['pair_ratio_median']:.2f}, spread {r['pair_ratio_spread']:.2f}; {ok} the "
                f"target <= {TARGET_INGEST_RATIO:g}); with the startup "
                f"{r['ratio_with_startup']:.2f}")
    ok = "meets" if r["peak_rss_mb"] <= TARGET_INGEST_RSS_MB else "MISSES"
    console.out(f"  peak RSS {r['peak_rss_mb']:.0f} MB  ({ok} the target < {TARGET_INGEST_RSS_MB:g} MB)")
    console.out(f"  MCAP {r['mcap_bytes_per_sample']:.0f} bytes/sample, of which the source CSV "
                f"attachments are {r['attachment_bytes_per_sample']:.0f}")
    return 0
