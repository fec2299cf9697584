"""``riotlog ingest``: every ``syn/`` pair under a root into the lake's logs and tables.

Per sequence: read both CSV files, convert units once, flag quirks, write
``tables/samples/<id>.parquet``, ``tables/windows/<id>.parquet`` and ``logs/<id>.mcap``
(each atomically), then its row of ``tables/sequences.parquet`` (rewritten atomically after
every sequence, so a killed run loses at most the sequence in progress and the next run
completes the work). Sequences whose source files and parameters are unchanged are
skipped unless ``force``.

With ``jobs=1`` the work overlaps in one process: the next sequence is read and converted
on a thread while one is written, a sequence's tables are written on a thread beside its
log, and the log encodes and compresses on two (the compiled code, polars, Parquet, zstd
and the hashes work without the GIL).
"""

from __future__ import annotations

import contextlib
import hashlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import (FIRST_COMPLETED, Future, ProcessPoolExecutor,
                                ThreadPoolExecutor, wait)
from dataclasses import dataclass, field
from pathlib import Path

from riotlog import atomic, stage
from riotlog.lake import lock, logs
from riotlog.lake import tables
from riotlog.lake.recording import Recording
from riotlog.errors import RiotlogError
from riotlog.mcap import protobulk
from riotlog.schemas import names
from riotlog.schemas import tables as ts

from . import convert, oxiod
from . import format as fmt

STATUS_INGESTED = "ingested"
STATUS_UNCHANGED = "unchanged"
STATUS_FAILED = "failed"


@dataclass
class SequenceResult:
    seq_id: str
    status: str
    row: dict | None = None
    error: str | None = None
    seconds: float = 0.0


@dataclass
class IngestReport:
    lake: Path
    results: list[SequenceResult] = field(default_factory=list)
    skipped: list[oxiod.Skipped] = field(default_factory=list)
    interrupted: bool = False

    @property
    def failed(self) -> list[SequenceResult]:
        return [r for r in self.results if r.status == STATUS_FAILED]

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.results)


def _unchanged(old: dict | None, imu_sha: str, vi_sha: str, window: int, stride: int,
               lake: Path) -> bool:
    if old is None or old.get("gt_source") is None:  # made before the ground-truth source columns
        return False
    if old["gt_source"] == names.GT_TANGO and old.get("tango_weak") is None:
        return False  # aligned before a weak fit was told from a strong one: align again
    same = (old["imu_sha256"], old["vicon_sha256"], old["window"], old["stride"]) == (
        imu_sha, vi_sha, window, stride)
    outputs = (lake / old["log_path"], tables.samples_path(lake, old["seq_id"]),
               tables.windows_path(lake, old["seq_id"]))
    return same and all(stage.exists(p) for p in outputs)  # an object-store lake's: listed


@dataclass
class _Read:
    """A sequence read and converted, its files not yet written."""

    src: oxiod.SequenceSource
    rec: Recording
    imu_raw: bytes
    vi_raw: bytes
    imu_sha: str
    vi_sha: str
    started: float


def read_sequence(src: oxiod.SequenceSource, lake: Path, window: int, stride: int,
                  old: dict | None, force: bool) -> _Read | SequenceResult:
    """Read and convert one sequence (nothing written): a :class:`SequenceResult` where it
    is unchanged or its input has a problem."""
    started = time.perf_counter()
    try:
        imu_raw = oxiod.read_bytes(src.imu_path)
        vi_raw = oxiod.read_bytes(src.vicon_path)
        imu_sha = hashlib.sha256(imu_raw).hexdigest()
        vi_sha = hashlib.sha256(vi_raw).hexdigest()
        if not force and _unchanged(old, imu_sha, vi_sha, window, stride, lake):
            return SequenceResult(src.seq_id, STATUS_UNCHANGED, old)
        imu = oxiod.read_csv(src.imu_path, src.imu_columns, imu_raw)
        vicon = oxiod.read_csv(src.vicon_path, src.gt_columns, vi_raw)
        rec = convert.to_recording(src, imu, vicon, fmt.first_time_cell(imu_raw))
    except RiotlogError as e:
        return SequenceResult(src.seq_id, STATUS_FAILED, error=str(e),
                              seconds=time.perf_counter() - started)
    return _Read(src, rec, imu_raw, vi_raw, imu_sha, vi_sha, started)


def ingest_sequence(src: oxiod.SequenceSource, lake: Path, window: int, stride: int,
                    old: dict | None, force: bool) -> SequenceResult:
    """Ingest one sequence; any input problem becomes a failed result, not an exception."""
    got = read_sequence(src, lake, window, stride, old, force)
    return got if isinstance(got, SequenceResult) else write_sequence(got, lake, window, stride)


def write_sequence(got: _Read, lake: Path, window: int, stride: int) -> SequenceResult:
    """Write a sequence read by :func:`read_sequence`: its tables, its log, its row."""
    src, rec, started = got.src, got.rec, got.started
    imu_sha, vi_sha = got.imu_sha, got.vi_sha
    try:
        # tables and log in two threads: parquet, numpy and zstd work without the GIL
        with ThreadPoolExecutor(max_workers=1) as pool:
            n_windows_f = pool.submit(tables.write_sequence_tables, lake, rec, window, stride)
            path = logs.log_path(lake, rec.seq_id)
            size = logs.write_log(
                path, rec, [(src.imu_path.name, got.imu_raw), (src.vicon_path.name, got.vi_raw)],
                {"imu_sha256": imu_sha, "vicon_sha256": vi_sha, "window": str(window),
                 "stride": str(stride)})
            n_windows = n_windows_f.result()
    except RiotlogError as e:
        return SequenceResult(src.seq_id, STATUS_FAILED, error=str(e),
                              seconds=time.perf_counter() - started)
    q = rec.quality
    row = {
        # every column of the table, null unless set: the figures of another ground truth's
        # sequences (the Tango alignment's and attitude fit's) stay null here
        **{f.name: None for f in ts.SEQUENCES},
        **{k: v for k, v in src.metadata().items() if k not in ("index",)},
        "n_samples": rec.n, "duration_s": rec.duration_s(), "distance_m": rec.distance_m(),
        "imu_duplicates": q.imu_duplicates, "vicon_repeats": q.vicon_repeats,
        "vicon_jumps": q.vicon_jumps, "quat_flips": q.quat_flips,
        "window": window, "stride": stride, "n_windows": n_windows,
        "imu_sha256": imu_sha, "vicon_sha256": vi_sha,
        "log_path": str(path.relative_to(lake)), "log_bytes": size,
        "imu_fields": ",".join(rec.imu_fields), "has_attitude": rec.attitude is not None,
        "attitude_source": (names.ATTITUDE_COREMOTION if rec.attitude is not None
                            else names.ATTITUDE_DERIVED),
        "gt_source": rec.gt_source, "official_part": src.official_part,
        "gt_samples": int(rec.has_gt.sum()), "imu_reordered": q.imu_reordered,
        "imu_zero_rows": q.imu_zero_rows, "gt_stale": q.gt_stale, **rec.figures,
    }
    return SequenceResult(src.seq_id, STATUS_INGESTED, row, seconds=time.perf_counter() - started)


def ingest(root: Path, lake: Path, *, jobs: int = 1, window: int = names.DEFAULT_WINDOW,
           stride: int = names.DEFAULT_STRIDE, force: bool = False, wait: bool = True,
           on_progress: Callable[[SequenceResult, int, int], None] | None = None) -> IngestReport:
    """Ingest every sequence under ``root`` into ``lake``; see the module docstring.
    Holds the lake's lock while it writes (``wait=False``: fail at once if another writer
    has it)."""
    if window < 1 or stride < 1:
        raise RiotlogError(f"--window and --stride must be positive (got {window}, {stride})")
    if jobs < 1:
        raise RiotlogError(f"--jobs must be at least 1 (got {jobs})")
    root, lake = Path(root), Path(lake)
    found = oxiod.discover(root)
    if not found.sequences:
        raise RiotlogError(f"{root}: no syn/imuK.csv + viK.csv (or tangoK.csv) pairs found "
                           "under this folder")
    lake.mkdir(parents=True, exist_ok=True)
    with lock.lake_locked(lake, "riotlog ingest", wait=wait):
        return _ingest(found, lake, jobs, window, stride, force, on_progress)


def _ingest(found: oxiod.Discovery, lake: Path, jobs: int, window: int, stride: int, force: bool,
            on_progress: Callable[[SequenceResult, int, int], None] | None) -> IngestReport:
    atomic.remove_stale(lake)
    rows = {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}
    report = IngestReport(lake, skipped=found.skipped)
    total = len(found.sequences)

    def done(result: SequenceResult) -> None:
        report.results.append(result)
        if result.status == STATUS_INGESTED:
            rows[result.seq_id] = result.row  # type: ignore[assignment]
            tables.write_sequences(lake, list(rows.values()))
        if on_progress:
            on_progress(result, len(report.results), total)

    args = [(s, lake, window, stride, rows.get(s.seq_id), force) for s in found.sequences]
    # the log encoder's compiled kernel loads while the first CSV files are read
    warm = threading.Thread(target=_warm_up, daemon=True)
    try:
        if jobs == 1:
            warm.start()
            _run_serial(args, lake, window, stride, done)
        else:
            _run_parallel(args, jobs, done)
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        if warm.is_alive():
            warm.join()
    report.results.sort(key=lambda r: r.seq_id)
    return report


def _run_serial(args: list[tuple], lake: Path, window: int, stride: int,
                done: Callable[[SequenceResult], None]) -> None:
    """One sequence after another, the next one read (on a thread) while one is written."""
    reader = ThreadPoolExecutor(max_workers=1)
    try:
        ahead = reader.submit(read_sequence, *args[0]) if args else None
        for i in range(len(args)):
            got = ahead.result()
            if i + 1 < len(args):
                ahead = reader.submit(read_sequence, *args[i + 1])
            done(got if isinstance(got, SequenceResult) else write_sequence(got, lake, window,
                                                                            stride))
    finally:
        reader.shutdown(wait=True, cancel_futures=True)


def prepare() -> None:
    """Load what an ingest otherwise loads on first use: polars, the pandas that pyarrow
    imports on its first array from numpy, and the log encoder's compiled kernel. A fixed
    cost of a process, the same for one sequence as for a thousand; ``riotlog bench
    ingest`` times it apart from the ingest."""
    import numpy as np
    import polars  # noqa: F401
    import pyarrow as pa

    pa.array(np.zeros(1))
    protobulk.warm_up()


def _warm_up() -> None:
    with contextlib.suppress(Exception):  # the first log written meets it again, in one line
        protobulk.warm_up()


def _ignore_interrupts() -> None:
    """A worker's start: a terminal's Ctrl-C reaches the whole process group, and the
    interrupt is the parent's to handle (it cancels what has not started and says so in one
    line); a worker that took it too printed its traceback, dozens of lines."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_parallel(args: list[tuple], jobs: int, done: Callable[[SequenceResult], None]) -> None:
    # spawn, not fork: a fork of a process running polars' or zstd's threads can deadlock
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(args), os.cpu_count() or 1),
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_interrupts)
    try:
        pending: set[Future] = {pool.submit(ingest_sequence, *a) for a in args}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                done(f.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
