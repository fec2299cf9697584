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
from riotlog.errors import RiotlogError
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
    # byte-stream-split floats compress better and faster
    strings = [f.name for f in table.schema if pa.types.is_string(f.type)]
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    return atomic.write_parquet(path, table, compression=compression, use_dictionary=strings,
                                column_encoding={c: "BYTE_STREAM_SPLIT" for c in floats} or None,
                                write_statistics=compression != "none")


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


def windows_table(rec: Recording, window: int, stride: int) -> pa.Table:
    """One row a window: where it starts and how many of its samples are flagged. Its
    values are the samples table's rows ``start .. start + window - 1``
    (:func:`read_window_values`, :func:`gather_windows`)."""
    starts = window_starts(rec.n, window, stride)
    m = starts.shape[0]
    flagged = np.concatenate([[0], np.cumsum(rec.flags != 0)])
    return pa.Table.from_arrays([
        _repeated(rec.seq_id, m),
        pa.array(np.arange(m, dtype=np.int32)),
        pa.array(starts.astype(np.int32)),
        pa.array(rec.t_ns[starts] if m else np.zeros(0, np.int64)),
        pa.array((flagged[starts + window] - flagged[starts]).astype(np.int32)),
    ], schema=ts.windows_schema(window))


#: A window's values by name, and the samples table's columns each is made of, in order.
#: ``att``: CoreMotion's attitude, or where a device has none the one derived from its
#: sensors (:func:`riotlog.geometry.derived_attitude`), the same that
#: ``riotlog.odometry.infer.read_sequence`` gives an estimator.
WINDOW_VALUES: dict[str, tuple[str, ...]] = {
    "imu": ts.WINDOW_IMU_FEATURES,
    "att": tuple(f"att_{c}" for c in "wxyz"),
    "pos": tuple(f"pos_{c}" for c in "xyz"),
    "quat": tuple(f"quat_{c}" for c in "wxyz"),
}


def read_window_values(lake: Path, seq_id: str, which: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A sequence's per-sample values of the windows (names of :data:`WINDOW_VALUES`) from
    its samples table: ``name -> (n, k)`` float32, one row a sample. Raises
    :class:`RiotlogError` for a missing file or column."""
    path = samples_path(lake, seq_id)
    if not path.exists():
        raise RiotlogError(f"{path}: missing samples table of sequence {seq_id!r}; "
                           "run riotlog ingest again")
    unknown = [w for w in which if w not in WINDOW_VALUES]
    if unknown:
        raise ValueError(f"unknown window values {unknown} (known: {', '.join(WINDOW_VALUES)})")
    cols = [c for w in which for c in WINDOW_VALUES[w]]
    if "att" in which:  # what a derived attitude is made of, where the device has none
        cols += ["t_ns", *WINDOW_VALUES["imu"]]
    cols = list(dict.fromkeys(cols))
    with pq.ParquetFile(path) as f:
        missing = [c for c in cols if c not in f.schema_arrow.names]
        if missing:
            raise RiotlogError(f"{path}: no column {missing[0]!r} (expected a riotlog samples "
                               "table)")
        t = f.read(columns=cols)

    def block(names_: tuple[str, ...]) -> np.ndarray:
        return np.column_stack([t.column(c).to_numpy(zero_copy_only=False) for c in names_]
                               ).astype(np.float32, copy=False)

    out = {w: block(WINDOW_VALUES[w]) for w in which if w != "att"}
    if "att" in which:
        if t.column("att_w").null_count < t.num_rows:
            out["att"] = block(WINDOW_VALUES["att"])
        else:
            imu = out["imu"] if "imu" in out else block(WINDOW_VALUES["imu"])
            out["att"] = geometry.derived_attitude(t.column("t_ns").to_numpy(), imu[:, 0:3],
                                                   imu[:, 3:6]).astype(np.float32)
    return out


def gather_windows(values: np.ndarray, starts: np.ndarray, window: int) -> np.ndarray:
    """(n, k) per-sample values -> (m, window, k) windows starting at ``starts``, one
    vectorised copy."""
    idx = np.asarray(starts, dtype=np.int64)[:, None] + np.arange(window)[None, :]
    return values[idx]


def write_sequence_tables(lake: Path, rec: Recording, window: int, stride: int) -> int:
    """Write the sequence's samples and windows; returns the number of windows."""
    _write_table(samples_path(lake, rec.seq_id), samples_table(rec), compression="lz4")
    win = windows_table(rec, window, stride)
    _write_table(windows_path(lake, rec.seq_id), win)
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
