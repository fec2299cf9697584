"""Estimates in the lake: a version's channels in each log and its rows in
``tables/estimates/<version>/<seq_id>.parquet`` (:data:`riotlog.schemas.tables.ESTIMATES_SCHEMA`).

The two are written one after the other, under the lake's lock (:mod:`riotlog.lake.lock`).
A process killed between them would leave the table behind its log, so a journal entry
(``LAKE/.riotlog-journal/``) names the pair before the log is touched and goes once the
table is written; :func:`repair` finishes what such an entry names: the table is rebuilt
from the log's ``/est/V/pose`` channel (it holds the same times, positions and attitudes,
in float64) where the log has the version, and left as it was where the log was not
replaced.
"""

from __future__ import annotations

import hashlib
import json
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
    version's channels, every other record kept) and into the estimates table. The caller
    holds the lake's lock; the log is read again here, under it.

    ``gt`` (n, 3): the ground truth, for the ``/est/V/error`` channel only.
    """
    entry = _journal_entry(lake, version, seq_id)
    table = estimates_path(lake, version, seq_id)
    atomic.write_bytes(entry, json.dumps({"version": version, "seq_id": seq_id,
                                          "log": str(log), "table": str(table)}).encode())
    logs.write_estimates(log, version, t_ns, pos, quat, info, gt=gt)
    atomic.write_parquet(table, estimates_table(seq_id, t_ns, pos, quat))
    entry.unlink()


def _journal_entry(lake: Path, version: str, seq_id: str) -> Path:
    key = hashlib.sha256(f"{version}\n{seq_id}".encode()).hexdigest()[:20]
    return Path(lake) / names.LAKE_JOURNAL / f"estimates-{key}.json"


def repair(lake: Path) -> list[str]:
    """Finish the estimate writes a killed process left half done (see the module
    docstring); returns a line for each one repaired. The caller holds the lake's lock."""
    lines = []
    stale = atomic.remove_stale(Path(lake))  # live writers' temporary files are spared
    if stale:
        lines.append(f"removed {stale} temporary files that killed writers left in {lake}")
    folder = Path(lake) / names.LAKE_JOURNAL
    if not folder.is_dir():
        return lines
    for entry in sorted(folder.glob("estimates-*.json")):
        try:
            e = json.loads(entry.read_text())
            version, seq_id, log, table = e["version"], e["seq_id"], Path(e["log"]), Path(e["table"])
        except (ValueError, KeyError, TypeError, OSError):
            entry.unlink(missing_ok=True)  # written atomically: only another program makes this
            continue
        if log.is_file() and version in logs.log_versions(log):
            t_ns, pos, quat = logs.decode_poses(logs.read_all(log).topic(names.topic_est_pose(version)))
            want = estimates_table(seq_id, t_ns, pos, quat)
            if not (table.is_file() and pq.read_table(table).equals(want)):
                atomic.write_parquet(table, want)
                lines.append(f"repaired {table}: rebuilt from {log}, whose {version} estimates "
                             "an interrupted run had written without it")
        entry.unlink()
    return lines
