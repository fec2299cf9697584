"""The lake's tables: writing a sequence's rows, and reading the tables back.

Layout under ``LAKE/tables/``: ``samples/<seq_id>.parquet`` and ``windows/<seq_id>.parquet``
(one file a sequence, each holding its ``seq_id`` column), and ``sequences.parquet``.
Every file is written atomically.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from riotlog import atomic, geometry
from riotlog.lake.recording import Recording
from riotlog.schemas import names
from riotlog.schemas import tables as ts


def sha256_file(path: Path) -> str:
    """The sha256 of a file's bytes, read a MiB at a time."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def tables_dir(lake: Path) -> Path:
    return Path(lake) / names.LAKE_TABLES


def samples_path(lake: Path, seq_id: str) -> Path:
    return tables_dir(lake) / names.TABLE_SAMPLES / f"{seq_id}.parquet"


def windows_path(lake: Path, seq_id: str) -> Path:
    return tables_dir(lake) / names.TABLE_WINDOWS / f"{seq_id}.parquet"


def sequences_path(lake: Path) -> Path:
    return tables_dir(lake) / f"{names.TABLE_SEQUENCES}.parquet"


def _write_table(path: Path, table: pa.Table, compression: str = "zstd") -> int:
    # dictionaries only where values repeat (float dictionaries cost time, then fall back);
    # byte-stream-split floats compress better and faster. pyarrow writes the file itself:
    # no copy of it in memory, and no Python call (nor the GIL) per page
    strings = [f.name for f in table.schema if pa.types.is_string(f.type)]
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    with atomic.atomic_path(path) as tmp:
        pq.write_table(table, str(tmp), compression=compression, use_dictionary=strings,
                       column_encoding={c: "BYTE_STREAM_SPLIT" for c in floats} or None,
                       write_statistics=compression != "none")
        return tmp.stat().st_size


def _repeated(text: str, n: int) -> pa.Array:
    """A string column holding ``text`` ``n`` times (built in Arrow, not from a Python list)."""
    return pa.repeat(pa.scalar(text, pa.string()), n)


def samples_table(rec: Recording) -> pa.Table:
    n = rec.n
    absent = pa.nulls(n, pa.float32())  # a field the device does not have
    cols: dict[str, np.ndarray] = {
        "seq_id": _repeated(rec.seq_id, n),
        "sample": rec.samples_index.astype(np.int32),
        "t_ns": rec.t_ns,
    }
    for prefix, arr in (("gyro", rec.gyro), ("acc", rec.accel), ("grav", rec.gravity),
                        ("uacc", rec.user_accel), ("mag", rec.mag)):
        for i, c in enumerate("xyz"):
            cols[f"{prefix}_{c}"] = absent if arr is None else arr[:, i]
    for i, c in enumerate(("roll", "pitch", "yaw")):
        cols[f"att_{c}"] = absent if rec.attitude_rpy is None else rec.attitude_rpy[:, i]
    for i, c in enumerate("wxyz"):
        cols[f"att_{c}"] = absent if rec.attitude is None else rec.attitude[:, i]
    cols["vicon_frame"] = rec.vicon_frame
    for i, c in enumerate("xyz"):
        cols[f"pos_{c}"] = rec.pos[:, i]
    for i, c in enumerate("wxyz"):
        cols[f"quat_{c}"] = rec.quat[:, i]
    cols["flags"] = rec.flags
    return pa.Table.from_pydict({f.name: cols[f.name] for f in ts.SAMPLES}, schema=ts.SAMPLES)


def window_starts(n: int, window: int, stride: int) -> np.ndarray:
    """First sample of each full window: 0, stride, ... while start + window <= n."""
    if n < window:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, n - window + 1, stride, dtype=np.int64)


def _tensor(values: np.ndarray, starts: np.ndarray, window: int) -> pa.Array:
    """(n, k) per-sample values -> fixed-size lists (m, window, k) of float32."""
    k = values.shape[1]
    idx = starts[:, None] + np.arange(window)[None, :]  # (m, window)
    # to float32 before the gather: each sample lands in window / stride windows
    flat = values.astype(np.float32, copy=False)[idx].reshape(-1)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat), k)
    return pa.FixedSizeListArray.from_arrays(inner, window)


def window_attitude(rec: Recording) -> np.ndarray:
    """(n, 4) the windows' ``att``: CoreMotion's, or for a device without it the attitude
    derived from its sensors (:func:`riotlog.geometry.derived_attitude`), the same that
    ``riotlog.odometry.infer.read_sequence`` gives an estimator."""
    if rec.attitude is not None:
        return rec.attitude
    return geometry.derived_attitude(rec.t_ns, rec.gyro, rec.accel).astype(np.float32)


def windows_table(rec: Recording, window: int, stride: int) -> pa.Table:
    starts = window_starts(rec.n, window, stride)
    m = starts.shape[0]
    flagged = np.concatenate([[0], np.cumsum(rec.flags != 0)])
    imu = np.concatenate([rec.gyro, rec.accel, rec.mag], axis=1)
    schema = ts.windows_schema(window)
    return pa.Table.from_arrays([
        _repeated(rec.seq_id, m),
        pa.array(np.arange(m, dtype=np.int32)),
        pa.array(starts.astype(np.int32)),
        pa.array(rec.t_ns[starts] if m else np.zeros(0, np.int64)),
        pa.array((flagged[starts + window] - flagged[starts]).astype(np.int32)),
        _tensor(imu, starts, window),
        _tensor(window_attitude(rec), starts, window),
        _tensor(rec.pos, starts, window),
        _tensor(rec.quat, starts, window),
    ], schema=schema)


def write_sequence_tables(lake: Path, rec: Recording, window: int, stride: int) -> int:
    """Write the sequence's samples and windows; returns the number of windows."""
    _write_table(samples_path(lake, rec.seq_id), samples_table(rec), compression="lz4")
    win = windows_table(rec, window, stride)
    # tensors of sensor floats hardly compress, and each sample is in two windows
    _write_table(windows_path(lake, rec.seq_id), win, compression="none")
    return win.num_rows


def read_sequences(lake: Path) -> pa.Table:
    path = sequences_path(lake)
    if not path.exists():
        return ts.SEQUENCES.empty_table()
    with pq.ParquetFile(path) as f:  # one file: pq.read_table would import the dataset layer
        return f.read()


def write_sequences(lake: Path, rows: list[dict]) -> None:
    """Replace sequences.parquet with ``rows`` (one dict a sequence), sorted by id."""
    rows = sorted(rows, key=lambda r: r["seq_id"])
    table = pa.Table.from_pylist(rows, schema=ts.SEQUENCES)
    _write_table(sequences_path(lake), table)
