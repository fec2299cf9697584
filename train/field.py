"""The magnetic field a run learns from its training sequences, for the heading filter.

A level-frame run turns its outputs into the world with a heading source
(:mod:`riotlog.odometry.heading`). Its magnetometer-aided filter needs the field's direction in
the world: the sequence's own first seconds give it anywhere (self-alignment); a field learned
from training sequences with ground truth gives it better, in the room it was learned in
(docs/odometry.md). A run learns it when it is trained and stores it in ``run.json``
(``magnetic_field``); at inference :func:`riotlog.odometry.heading.estimate` uses it for a
sequence only where it agrees with that sequence's own first seconds
(:data:`~riotlog.odometry.heading.FIELD_AGREE_MAX_DEG`), so a sequence from elsewhere
self-aligns. Learning reads the ground truth of training sequences only.

Only sequences whose ground truth is expressed in one fixed room frame teach it
(:data:`ROOM_FRAMES`: Vicon's; Tango's world frame is each sequence's own start), with a CoreMotion
attitude (the tilt) and a steady magnetometer (:func:`~riotlog.odometry.heading.magnetometer_steady`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from riotlog.errors import RiotlogError
from riotlog.lake import tables
from riotlog.odometry import heading
from riotlog.schemas import names
from riotlog.schemas.runinfo import RunInfo

#: ground-truth systems whose world frame is one room's, the same in every sequence
ROOM_FRAMES = (names.GT_VICON,)

_ATT = ["att_w", "att_x", "att_y", "att_z"]
_MAG = ["mag_x", "mag_y", "mag_z"]
_QUAT = ["quat_w", "quat_x", "quat_y", "quat_z"]


def _columns(table, cols: list[str]) -> np.ndarray:
    return np.column_stack([table.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
                            for c in cols])


def learn_run_field(lake: Path, seq_ids: list[str] | set[str]) -> dict[str, Any] | None:
    """``run.json``'s ``magnetic_field`` for a run trained on ``seq_ids``: ``{"field_ut": "x,y",
    "sequences": k, "gt_source": ...}``, or None where no training sequence can teach one."""
    rows = [r for r in tables.read_sequences(lake).to_pylist() if r["seq_id"] in set(seq_ids)]
    learned: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for r in rows:
        if r.get("gt_source") not in ROOM_FRAMES or not r.get("has_attitude"):
            continue
        t = pq.read_table(tables.samples_path(lake, r["seq_id"]), columns=_ATT + _MAG + _QUAT)
        att, mag, quat = _columns(t, _ATT), _columns(t, _MAG), _columns(t, _QUAT)
        ok = np.isfinite(quat).all(axis=1) & np.isfinite(att).all(axis=1)
        if ok.sum() < 2 or not heading.magnetometer_steady(mag[ok])[0]:
            continue
        learned.setdefault(r["gt_source"], []).append((att[ok], mag[ok], quat[ok]))
    if not learned:
        return None
    source, seqs = max(learned.items(), key=lambda kv: len(kv[1]))
    field = heading.learn_field(seqs)
    return {"field_ut": field.text(), "sequences": field.sequences, "gt_source": source}


def run_field(run_info: RunInfo) -> heading.MagneticField | None:
    """The field a run's ``run.json`` holds, or None (a run trained before runs learned one,
    or on sequences that could not teach one)."""
    f = run_info.magnetic_field
    if not f:
        return None
    try:
        return heading.MagneticField.parse(str(f["field_ut"]), int(f.get("sequences", 0)))
    except (KeyError, TypeError, ValueError) as e:
        raise RiotlogError(f"run {run_info.version}: run.json magnetic_field {f!r}: "
                           "expected {\"field_ut\": \"x,y\", \"sequences\": n}") from e
