"""The magnetic field a run learns: from training sequences in one room frame only, with a
steady magnetometer; read back from run.json, refused in one line when malformed."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from riotlog.errors import RiotlogError
from riotlog.ingest.pipeline import ingest
from riotlog.lake import tables
from riotlog.odometry import heading
from riotlog.schemas import names
from riotlog.schemas.runinfo import RunInfo
from riotlog.train import field as run_field
from tests.helpers.raw import write_pair


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("field")
    for k in range(1, 4):
        write_pair(tmp / "tree", "handheld/data1", k, n=400, seed=k)
    ingest(tmp / "tree", tmp / "lake")
    return tmp / "lake"


def _set_column(lake, column: str, seq_id: str, value) -> None:
    t = tables.read_sequences(lake)
    vals = [value if s == seq_id else v for s, v in
            zip(t.column("seq_id").to_pylist(), t.column(column).to_pylist())]
    i = t.schema.get_field_index(column)
    pq.write_table(t.set_column(i, t.schema.field(i), pa.array(vals, t.schema.field(i).type)),
                   tables.sequences_path(lake))


def test_learned_from_room_sequences_only(lake, tmp_path) -> None:
    ids = [r["seq_id"] for r in tables.read_sequences(lake).to_pylist()]
    f = run_field.learn_run_field(lake, ids)
    assert f is not None and f["sequences"] == 3 and f["gt_source"] == names.GT_VICON
    # the same as heading.learn_field over those sequences' samples
    cols = ["att_w", "att_x", "att_y", "att_z", "mag_x", "mag_y", "mag_z",
            "quat_w", "quat_x", "quat_y", "quat_z"]
    seqs = []
    for s in ids:
        a = np.column_stack([c.to_numpy().astype(float) for c in
                             pq.read_table(tables.samples_path(lake, s), columns=cols).columns])
        seqs.append((a[:, :4], a[:, 4:7], a[:, 7:]))
    direct = heading.learn_field(seqs)
    parsed = run_field.run_field(_info(f))
    assert math.isclose(parsed.direction, direct.direction, abs_tol=1e-3)
    assert run_field.learn_run_field(lake, ids[:1])["sequences"] == 1
    assert run_field.learn_run_field(lake, []) is None
    # a Tango sequence (its own world frame) teaches nothing
    copy = tmp_path / "lake"
    import shutil
    shutil.copytree(lake, copy)
    _set_column(copy, "gt_source", ids[0], names.GT_TANGO)
    assert run_field.learn_run_field(copy, ids)["sequences"] == 2
    _set_column(copy, "gt_source", ids[1], names.GT_TANGO)
    _set_column(copy, "gt_source", ids[2], names.GT_TANGO)
    assert run_field.learn_run_field(copy, ids) is None


def _info(field: dict | None) -> RunInfo:
    """A run.json holding ``field`` as its magnetic_field."""
    return RunInfo(version="v", model="riot", split="s", window=100, magnetic_field=field)


def test_run_json_field_read_back() -> None:
    assert run_field.run_field(_info(None)) is None
    f = run_field.run_field(_info({"field_ut": "-1.0,-15.0", "sequences": 16}))
    assert f.sequences == 16 and math.isclose(f.strength_ut, math.hypot(1, 15))
    with pytest.raises(RiotlogError, match="expected"):
        run_field.run_field(_info({"field_ut": "north"}))
