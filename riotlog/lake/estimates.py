"""Estimates in the lake: a version's channels in each log and its rows in
``tables/estimates/<version>/<seq_id>.parquet`` (:data:`riotlog.schemas.tables.ESTIMATES_SCHEMA`).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from riotlog import atomic
from riotlog.lake import logs, tables
from riotlog.schemas import names
from riotlog.schemas.tables import ESTIMATES_SCHEMA


def estimates_path(lake: Path, version: str, seq_id: str) -> Path:
    return tables.tables_dir(lake) / names.TABLE_ESTIMATES / version / f"{seq_id}.parquet"


def estimates_table(seq_id: str, t_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> pa.Table:
    n = int(t_ns.shape[0])
    cols = {"seq_id": pa.array([seq_id] * n, pa.string()),
            "sample": np.arange(n, dtype=np.int32), "t_ns": np.asarray(t_ns, dtype=np.int64)}
    for i, c in enumerate("xyz"):
        cols[f"pos_{c}"] = np.asarray(pos[:, i], dtype=np.float64)
    for i, c in enumerate("wxyz"):
        cols[f"quat_{c}"] = np.asarray(quat[:, i], dtype=np.float64)
    return pa.table(cols, schema=ESTIMATES_SCHEMA)


def write(lake: Path, log: Path, seq_id: str, version: str, t_ns: np.ndarray, pos: np.ndarray,
          quat: np.ndarray, info: dict[str, str], gt: np.ndarray | None = None) -> None:
    """Version ``version``'s estimates of one sequence: into its log (replacing that
    version's channels, every other record kept) and into the estimates table.

    ``gt`` (n, 3): the ground truth, for the ``/est/V/error`` channel only.
    """
    logs.write_estimates(log, version, t_ns, pos, quat, info, gt=gt)
    buf = io.BytesIO()
    pq.write_table(estimates_table(seq_id, t_ns, pos, quat), buf)
    atomic.write_bytes(estimates_path(lake, version, seq_id), buf.getvalue())
