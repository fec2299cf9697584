"""A small lake of the synthetic dataset with baseline estimates in its logs, and the
readers and writers the evaluation tests use on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from riotlog.ingest import pipeline, synth
from riotlog.lake import logs, tables
from riotlog.odometry import baselines

#: the baselines make_lake estimates every sequence with
VERSIONS = ("stationary", "pdr")


def samples(lake: Path, seq_id: str) -> dict[str, np.ndarray]:
    """A sequence's samples table as arrays: what a baseline reads, and the ground truth."""
    t = pq.read_table(tables.samples_path(lake, seq_id))

    def cols(*c: str) -> np.ndarray:
        return np.stack([t[x].to_numpy().astype(np.float64) for x in c], axis=1)

    return {"t_ns": t["t_ns"].to_numpy(), "gyro": cols("gyro_x", "gyro_y", "gyro_z"),
            "accel": cols("acc_x", "acc_y", "acc_z"), "mag": cols("mag_x", "mag_y", "mag_z"),
            "attitude": cols("att_w", "att_x", "att_y", "att_z"),
            "pos": cols("pos_x", "pos_y", "pos_z"), "quat": cols("quat_w", "quat_x", "quat_y", "quat_z"),
            "flags": t["flags"].to_numpy()}


def seq_ids(lake: Path) -> list[str]:
    return tables.read_sequences(lake)["seq_id"].to_pylist()


def write_version(lake: Path, seq_id: str, version: str, t_ns: np.ndarray, pos: np.ndarray,
                  quat: np.ndarray | None = None) -> None:
    """Write an estimate ``version`` into the sequence's log (attitude: identity unless given)."""
    if quat is None:
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (t_ns.shape[0], 1))
    contents = logs.read_all(logs.log_path(lake, seq_id))
    logs.write_estimates(contents, version, t_ns, pos, quat, {"made_by": "tests"})


def add_baseline(lake: Path, seq_id: str, name: str) -> None:
    s = samples(lake, seq_id)
    pos, quat = baselines.BASELINES[name](s["t_ns"], s["gyro"], s["accel"], s["mag"],
                                          s["attitude"], s["pos"][0], s["quat"][0])
    write_version(lake, seq_id, name, s["t_ns"], pos, quat)


def make_lake(base: Path, sequences: int = 4, minutes: float = 0.5,
              versions: tuple[str, ...] = VERSIONS) -> Path:
    """``base/lake``: ``synthesize``'s dataset (seed 0) ingested, each of ``versions``
    (baselines) written into every log."""
    synth.synthesize(base / "src", seed=0, sequences=sequences, minutes=minutes)
    lake = base / "lake"
    pipeline.ingest(base / "src" / synth.OXIOD_ROOT, lake)
    for seq_id in seq_ids(lake):
        for v in versions:
            add_baseline(lake, seq_id, v)
    return lake
