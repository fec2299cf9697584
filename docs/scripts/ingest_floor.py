"""What an ingest cannot leave out, timed piece by piece: a lower bound on `riotlog bench
ingest`'s ratio.

    .venv/bin/python docs/scripts/ingest_floor.py [--rows 1000000]

Makes the bench's synthetic corpus (50,000 rows a sequence), ingests it once with
``--jobs 1`` into a new lake (after ``pipeline.prepare()``, as the bench does), then times
the CPU (all threads: ``time.process_time``) of each piece of work whose result the lake
holds, on the same data and files:

- ``parse``: ``polars.read_csv`` of every CSV file, the bench's floor;
- ``sha256``: the source hashes the sequences table keeps;
- ``zstd``: compressing the logs' chunk records at the writer's level;
- ``crc32``: the checksums of the chunks and attachments;
- ``write``: the kernel's copy of every byte of the lake's logs and tables into new files
  (on a virtual machine that hands freed memory back to its host, most of it is the first
  touch of each new page-cache page: docs/performance.md);
- ``samples``: Parquet-encoding the samples tables (read back from the files just written;
  each written over the last, its page-cache cost is in ``write``).

Their sum, split perfectly over the machine's cores, against the floor's wall time is the
ratio an ingest would reach if converting, encoding the messages and all orchestration cost
nothing. It prints that bound next to the measured ingest.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from riotlog.app.bench import ROWS_PER_SEQUENCE, _floor
from riotlog.ingest import pipeline, synth
from riotlog.lake import tables
from riotlog.mcap import writer
from riotlog.mcap.crc import crc32
from riotlog.timing import median_of


def _write_all(outputs: list[bytes], folder: Path) -> float:
    """CPU seconds of writing ``outputs`` as new files into ``folder`` (the kernel's copy
    into new page-cache pages; the bytes are in memory already)."""
    folder.mkdir()
    c = time.process_time()
    for i, data in enumerate(outputs):
        with open(folder / str(i), "wb") as f:
            f.write(data)
    return time.process_time() - c


def _each(fn, items) -> None:
    """``fn`` of each item, each result dropped at once (held, the results would take new
    memory, whose first touch costs more than the work on such a machine: see ``write``)."""
    for x in items:
        fn(x)


def cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    rows = ap.parse_args().rows
    pipeline.prepare()
    with tempfile.TemporaryDirectory(prefix="riotlog-floor-") as tmp:
        tmp = Path(tmp)
        root, lake = tmp / "oxiod", tmp / "lake"
        sequences = max(1, math.ceil(rows / ROWS_PER_SEQUENCE))
        synth.synthesize(root, seed=1, sequences=sequences, minutes=rows / sequences / 6000.0)
        files = sorted(f for f in root.rglob("*.csv") if f.name.startswith(("imu", "vi")))
        floor = median_of(5, lambda: _floor(files))
        t0, c0 = time.perf_counter(), time.process_time()
        pipeline.ingest(root, lake, jobs=1)
        ingest_s, ingest_cpu = time.perf_counter() - t0, time.process_time() - c0

        raw = [f.read_bytes() for f in files]
        logs = sorted((lake / "logs").glob("*.mcap"))
        chunks = []
        for p in logs:
            with open(p, "rb") as f:
                for r in StreamReader(f, emit_chunks=True).records:
                    if isinstance(r, Chunk):
                        chunks.append(zstandard.ZstdDecompressor().decompress(
                            r.data, max_output_size=r.uncompressed_size))
        samples = [pq.read_table(p) for p in (lake / "tables" / "samples").glob("*.parquet")]
        outputs = [p.read_bytes() for p in lake.rglob("*") if p.is_file()]
        write = _write_all(outputs, tmp / "copy")
        level = writer.ZSTD_LEVEL
        parts = {
            "parse": cpu(lambda: _floor(files)),
            "sha256": cpu(lambda: _each(lambda b: hashlib.sha256(b).digest(), raw)),
            "zstd": cpu(lambda: _each(zstandard.ZstdCompressor(level=level).compress, chunks)),
            "crc32": cpu(lambda: [crc32(c) for c in chunks] + [crc32(b) for b in raw]),
            "write": write,
            "samples": cpu(lambda: [tables._write_table(tmp / "s.parquet", t, "lz4")
                                    for t in samples]),
        }
    cores = os.cpu_count() or 1
    need = sum(parts.values())
    print(f"{rows:,} rows, {len(files)} files; floor (polars.read_csv, wall) {floor:.3f} s")
    for k, v in parts.items():
        print(f"  {k:8s} {v:6.3f} CPU s")
    print(f"  sum      {need:6.3f} CPU s; over {cores} cores at best {need / cores:.3f} s: "
          f"ratio >= {need / cores / floor:.2f}")
    print(f"ingest (--jobs 1, new lake) {ingest_s:.3f} s wall, {ingest_cpu:.3f} CPU s: ratio "
          f"{ingest_s / floor:.2f}; the pieces above are {need / ingest_cpu:.0%} of its CPU")


if __name__ == "__main__":
    main()
