"""Estimates in the lake: a version's channels in each log and its rows in
``tables/estimates/<version>/<seq_id>.parquet`` (:data:`riotlog.schemas.tables.ESTIMATES_SCHEMA`).

The two are written one after the other, under the lake's lock (:mod:`riotlog.lake.lock`).
A process killed between them would leave the table behind its log, so a journal entry
(``LAKE/.riotlog-journal/``) names the pair before the log is touched and goes once the
table is written; :func:`repair` finishes what such an entry names: the table is rebuilt
from the log's ``/est/V/pose`` channel (it holds the same times, positions and attitudes,
in float64) and ``/est/V/covariance`` (the covariance columns, where there is one) where
the log has the version, and left as it was where the log was not replaced.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from riotlog import atomic, stage
from riotlog.errors import RiotlogError
from riotlog.lake import logs, tables
from riotlog.schemas import names
from riotlog.schemas.tables import ESTIMATE_COVARIANCE, ESTIMATES_SCHEMA


def estimates_path(lake: Path, version: str, seq_id: str) -> Path:
    return tables.tables_dir(lake) / names.TABLE_ESTIMATES / version / f"{seq_id}.parquet"


def estimates_table(seq_id: str, t_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray,
                    cov: np.ndarray | None = None) -> pa.Table:
    """The estimates table's rows of one sequence; ``cov`` (n, 3, 3) m² or None (the
    covariance columns null)."""
    n = int(t_ns.shape[0])
    cols = {"seq_id": pa.array([seq_id] * n, pa.string()),
            "sample": np.arange(n, dtype=np.int32), "t_ns": np.asarray(t_ns, dtype=np.int64)}
    for i, c in enumerate("xyz"):
        cols[f"pos_{c}"] = np.asarray(pos[:, i], dtype=np.float64)
    for i, c in enumerate("wxyz"):
        cols[f"quat_{c}"] = np.asarray(quat[:, i], dtype=np.float64)
    for a in ESTIMATE_COVARIANCE:
        i, j = "xyz".index(a[0]), "xyz".index(a[1])
        cols[f"cov_{a}"] = (pa.nulls(n, pa.float64()) if cov is None
                            else np.asarray(cov[:, i, j], dtype=np.float64))
    return pa.table(cols, schema=ESTIMATES_SCHEMA)


def check_covariance(where: str, n: int, cov: np.ndarray | None) -> None:
    """A RiotlogError naming ``where`` unless ``cov`` is None or (n, 3, 3) finite covariances
    (no negative variance)."""
    if cov is None:
        return
    c = np.asarray(cov)
    if c.shape != (n, 3, 3):
        raise RiotlogError(f"{where}: expected a covariance of shape ({n}, 3, 3), one a "
                           f"position, got {c.shape}")
    if not np.isfinite(c).all():
        k = int(np.flatnonzero(~np.isfinite(c).all(axis=(1, 2)))[0])
        raise RiotlogError(f"{where}: the covariance of sample {k} is not finite")
    neg = (np.diagonal(c, axis1=1, axis2=2) < 0).any(axis=1)
    if neg.any():
        raise RiotlogError(f"{where}: the covariance of sample {int(np.flatnonzero(neg)[0])} "
                           "has a negative variance")


def write(lake: Path, log: Path, seq_id: str, version: str, t_ns: np.ndarray, pos: np.ndarray,
          quat: np.ndarray, info: dict[str, str], gt: np.ndarray | None = None,
          cov: np.ndarray | None = None) -> None:
    """Version ``version``'s estimates of one sequence: into its log (replacing that
    version's channels, every other record kept) and into the estimates table. The caller
    holds the lake's lock; the log is read again here, under it.

    ``gt`` (n, 3): the ground truth, for the ``/est/V/error`` channel only. ``cov`` (n, 3,
    3) m²: the positions' covariance, into ``/est/V/covariance`` and the table's ``cov_*``
    columns (None: neither has one). Both go in the one rewrite of the log: a kill leaves
    the pose and its covariance together, or neither.
    """
    check_covariance(f"{log}: {version}", int(t_ns.shape[0]), cov)
    entry = _journal_entry(lake, version, seq_id)
    table = estimates_path(lake, version, seq_id)
    atomic.write_bytes(entry, json.dumps({"version": version, "seq_id": seq_id,
                                          "log": _in_lake(lake, log),
                                          "table": _in_lake(lake, table)}).encode())
    logs.write_estimates(log, version, t_ns, pos, quat, info, gt=gt, cov=cov)
    atomic.write_parquet(table, estimates_table(seq_id, t_ns, pos, quat, cov))
    atomic.remove(entry)


def _in_lake(lake: Path, path: Path) -> str:
    """A journal's path: relative to the lake where it is in it (so that the entry means the
    same in a copy of the lake, or in an object-store lake's stage on another machine)."""
    try:
        return Path(os.path.abspath(path)).relative_to(os.path.abspath(lake)).as_posix()
    except ValueError:
        return str(path)


def written_keys(version: str, seq_id: str) -> list[str]:
    """The lake-relative keys :func:`write` writes besides the log: the table and the
    journal entry (a worker's stage of an object-store lake looks them up first)."""
    return [estimates_path(Path(), version, seq_id).as_posix(),
            _journal_entry(Path(), version, seq_id).as_posix()]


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
            version, seq_id = e["version"], e["seq_id"]
            log, table = Path(lake) / e["log"], Path(lake) / e["table"]  # relative, or absolute
            log = stage.local(log)  # an object-store lake's, pulled where the command had not
        except (ValueError, KeyError, TypeError, OSError):
            atomic.remove(entry)  # written atomically: only another program makes this
            continue
        if log.is_file() and version in logs.log_versions(log):
            t_ns, pos, quat, cov = logs.read_estimate(logs.open_bulk(log), version)
            want = estimates_table(seq_id, t_ns, pos, quat, cov)
            if not (table.is_file() and pq.read_table(table).equals(want)):
                atomic.write_parquet(table, want)
                lines.append(f"repaired {table}: rebuilt from {log}, whose {version} estimates "
                             "an interrupted run had written without it")
        atomic.remove(entry)
    return lines
