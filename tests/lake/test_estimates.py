"""riotlog.lake.estimates with a covariance: ``/est/V/covariance`` beside the pose, read back
by the bulk reader and by the ``mcap`` package's, the estimates table's ``cov_*`` columns,
their repair, their removal with the version, the catalog's views and ``riotlog info``."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.lake import catalog, estimates, logs
from riotlog.odometry import infer
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from riotlog.schemas.tables import ESTIMATE_COVARIANCE, ESTIMATES_SCHEMA
from tests.helpers.lakes import make_lake, seq_ids
from tests.helpers.uncertain import NoisyTruth

V = "noisy"


@pytest.fixture(scope="module")
def base_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_lake(tmp_path_factory.mktemp("estimates"), sequences=2, minutes=0.2,
                     versions=("stationary",))


@pytest.fixture
def lake(base_lake: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(base_lake, tmp_path / "lake"))


def random_cov(n: int, seed: int) -> np.ndarray:
    """(n, 3, 3) covariances of every shape: A Aᵀ of random A (full, tilted), the first zero."""
    a = np.random.default_rng(seed).normal(0.0, 0.3, (n, 3, 3))
    cov = a @ np.swapaxes(a, 1, 2)
    cov[0] = 0.0
    return cov


def test_the_covariance_channel_reads_back_through_both_readers_and_the_table(lake):
    est = NoisyTruth(V)
    inputs = [infer.read_sequence(logs.log_path(lake, s))[0] for s in seq_ids(lake)]
    s = inputs[0]
    cov = random_cov(s.n, 1)
    e = est.estimate([s])[0]
    log = s.log
    with_cov = dict(est.info())
    estimates.write(lake, log, s.seq_id, V, s.t_ns, e.pos, e.quat, with_cov, cov=cov)

    # the bulk reader: the covariance, bit for bit, at the pose's times
    t, pos, quat, back = logs.read_estimate(logs.open_bulk(log), V)
    assert np.array_equal(t, s.t_ns) and np.array_equal(pos, e.pos)
    assert back.dtype == np.float64 and np.array_equal(back, cov)
    # the mcap package's reader and protobuf's own decoder: the message's every field
    c = logs.read_all(log).topic(names.topic_est_covariance(V))
    assert c.schema.name == names.SCHEMA_COVARIANCE and c.schema.encoding == "protobuf"
    assert c.channel.message_encoding == names.ENCODING_PROTOBUF
    assert np.array_equal(np.asarray(c.log_time), s.t_ns)
    decode = ch.decoder(c.schema.name, c.schema.data)
    k = 7
    m = decode(c.data[k])
    assert (m.timestamp.seconds, m.timestamp.nanos) == divmod(int(s.t_ns[k]), names.NS_PER_S)
    assert m.frame_id == names.FRAME_WORLD
    for a in ESTIMATE_COVARIANCE:
        i, j = "xyz".index(a[0]), "xyz".index(a[1])
        assert getattr(m, f"cov_{a}_m2") == cov[k, i, j]
    assert m.sigma_x_m == math.sqrt(cov[k, 0, 0]) and m.sigma_y_m == math.sqrt(cov[k, 1, 1])
    assert m.sigma_xy_m == pytest.approx(math.sqrt((cov[k, 0, 0] + cov[k, 1, 1]) / 2), rel=1e-15)
    major, minor, angle = (x[k] for x in geometry.xy_ellipse(cov))
    assert (m.sigma_major_m, m.sigma_minor_m, m.major_angle_rad) == (major, minor, angle)
    # the ellipse is the x-y block's: its axes turn it back to the block
    r = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    assert r @ np.diag([major ** 2, minor ** 2]) @ r.T == pytest.approx(cov[k, :2, :2], abs=1e-12)
    first = decode(c.data[0])  # the first pose's zero covariance: every field 0
    assert first.sigma_xy_m == 0.0 and first.sigma_major_m == 0.0 and first.cov_xx_m2 == 0.0

    # the table's columns: the covariance written, nothing else null
    table = pq.read_table(estimates.estimates_path(lake, V, s.seq_id))
    assert table.schema.equals(ESTIMATES_SCHEMA)
    for a in ESTIMATE_COVARIANCE:
        i, j = "xyz".index(a[0]), "xyz".index(a[1])
        assert table[f"cov_{a}"].null_count == 0
        assert np.array_equal(table[f"cov_{a}"].to_numpy(), cov[:, i, j]), a
    assert table.equals(estimates.estimates_table(s.seq_id, t, pos, quat, back))

    # rewritten without a covariance: the channel goes with the version, the columns null
    estimates.write(lake, log, s.seq_id, V, s.t_ns, e.pos, e.quat, with_cov)
    bulk = logs.open_bulk(log)
    assert names.topic_est_covariance(V) not in bulk.topics
    assert names.topic_est_pose(V) in bulk.topics
    assert logs.read_estimate(bulk, V)[3] is None
    table = pq.read_table(estimates.estimates_path(lake, V, s.seq_id))
    assert all(table[f"cov_{a}"].null_count == s.n for a in ESTIMATE_COVARIANCE)


def test_infer_writes_the_estimators_covariance_and_refuses_a_bad_one(lake):
    infer.infer(NoisyTruth(V), lake, log=None)
    for seq_id in seq_ids(lake):
        log = logs.log_path(lake, seq_id)
        t, _, _, cov = logs.read_estimate(logs.open_bulk(log), V)
        assert cov.shape == (t.shape[0], 3, 3)
        assert np.array_equal(cov[1:], np.tile(np.eye(3) * 0.3 ** 2, (t.shape[0] - 1, 1, 1)))
        assert (cov[0] == 0).all()
        assert logs.read_estimate(logs.open_bulk(log), "stationary")[3] is None  # baselines: none
    before = {p: p.read_bytes() for p in sorted((lake / names.LAKE_LOGS).glob("*.mcap"))}

    class Bad(NoisyTruth):
        def __init__(self, broken):
            super().__init__("bad")
            self.broken = broken

        def estimate(self, seqs):
            out = super().estimate(seqs)
            out[-1].cov = self.broken(out[-1].cov)
            return out

    last = logs.log_path(lake, seq_ids(lake)[-1])
    for broken, says in ((lambda c: c[:-1], r"expected a covariance of shape \(\d+, 3, 3\)"),
                         (lambda c: np.where(np.arange(len(c))[:, None, None] == 5, np.nan, c),
                          "the covariance of sample 5 is not finite"),
                         (lambda c: c * np.where(np.arange(len(c))[:, None, None] == 9, -1, 1),
                          "the covariance of sample 9 has a negative variance")):
        with pytest.raises(RiotlogError) as err:
            infer.infer(Bad(broken), lake, log=None)
        assert str(err.value).startswith(f"{last}: bad: ") and "\n" not in str(err.value)
        assert re.search(says, str(err.value))
    assert {p: p.read_bytes() for p in before} == before  # no log touched, not even the first
    assert not estimates.estimates_path(lake, "bad", seq_ids(lake)[0]).exists()


def test_repair_rebuilds_the_covariance_columns_from_the_log(lake):
    infer.infer(NoisyTruth(V), lake, log=None)
    s = seq_ids(lake)[0]
    path = estimates.estimates_path(lake, V, s)
    want = pq.read_table(path)
    path.unlink()  # as a kill between the log and the table leaves it
    entry = estimates._journal_entry(lake, V, s)
    entry.parent.mkdir(parents=True, exist_ok=True)
    entry.write_text(json.dumps({"version": V, "seq_id": s, "log": str(logs.log_path(lake, s)),
                                 "table": str(path)}))
    lines = estimates.repair(lake)
    assert len(lines) == 1 and lines[0].startswith(f"repaired {path}")
    assert pq.read_table(path).equals(want)
    assert pq.read_table(path)["cov_xx"].null_count == 0


def test_the_catalog_and_info_show_the_covariance(lake, capsys):
    from riotlog.app import cli

    infer.infer(NoisyTruth(V), lake, log=None)
    # an estimates table written before the covariance columns: its rows read them as NULL
    old = estimates.estimates_path(lake, "old", seq_ids(lake)[0])
    new = pq.read_table(estimates.estimates_path(lake, V, seq_ids(lake)[0]))
    old.parent.mkdir(parents=True)
    pq.write_table(new.drop_columns([f"cov_{a}" for a in ESTIMATE_COVARIANCE]), old)
    rows = catalog.run_query(lake, "SELECT version, count(*) AS n, count(cov_xx) AS with_cov, "
                             "max(cov_yy) AS yy, max(abs(cov_xy)) AS xy FROM estimates "
                             "GROUP BY version ORDER BY version").to_pylist()
    n = new.num_rows
    assert rows == [{"version": V, "n": 2 * n, "with_cov": 2 * n, "yy": 0.3 ** 2, "xy": 0.0},
                    {"version": "old", "n": n, "with_cov": 0, "yy": None, "xy": None}]
    log = logs.log_path(lake, seq_ids(lake)[0])
    assert cli.main(["info", str(log), "--json"]) == 0
    chans = {c["topic"]: c for c in json.loads(capsys.readouterr().out)["channels"]}
    assert chans[names.topic_est_covariance(V)]["schema"] == names.SCHEMA_COVARIANCE
    cov, pose = chans[names.topic_est_covariance(V)], chans[names.topic_est_pose(V)]
    assert cov["messages"] == pose["messages"]
    assert names.topic_est_covariance("stationary") not in chans


def test_the_schema_is_the_one_the_fields_say():
    schema = ch.covariance_schema()
    cls = ch.message_type(schema)
    fields = {f.name: f.number for f in cls.DESCRIPTOR.fields}
    assert fields == {name: number for number, name, _, _ in ch.COVARIANCE_FIELDS}
    assert pa.types.is_float64(ESTIMATES_SCHEMA.field("cov_xx").type)
    assert ESTIMATES_SCHEMA.field("cov_zz").nullable
