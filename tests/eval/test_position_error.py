"""The position error has one definition (riotlog.geometry.position_error, and its SQL twin
position_error_sql) and three consumers: the log's /est/V/error channel, the catalog's
``errors`` view, and the metrics of ``riotlog eval``. On one lake, with a Vicon outlier in
one sequence, the three agree with a plain-loop reference: the channel and the view against
the raw ground truth, the metrics against the repaired one, so they differ only where the
repair changed a row."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from riotlog.ingest import pipeline
from riotlog.schemas import channels, names

from riotlog.eval import evaluate, metrics
from riotlog.lake import catalog, estimates, logs, tables
from riotlog.odometry import baselines
from riotlog.odometry import infer as odometry_infer
from tests.helpers.raw import vicon_rows, write_pair, write_rows

VERSIONS = (names.VERSION_STATIONARY, "pdr")
OUTLIER_ROW = 150  #: a single-frame Vicon outlier, 0.5 m off, in the first sequence


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("position-error")
    root = base / "oxiod"
    write_pair(root, "handheld/data1", 1, n=400, seed=0)
    write_pair(root, "pocket/data1", 1, n=300, seed=1)
    rows = vicon_rows(400, seed=0)
    rows[OUTLIER_ROW, 2] += 0.5
    write_rows(root / "handheld/data1/syn/vi1.csv", rows)
    lake = base / "lake"
    assert not pipeline.ingest(root, lake).failed
    for v in VERSIONS:
        odometry_infer.infer(baselines.BaselineEstimator(v), lake, log=None)
    evaluate.evaluate(lake, out=lake / names.LAKE_REPORTS / "eval-all", plots=False)
    return lake


def _plain_errors(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """The reference: a plain loop over the samples, sqrt(dx * dx + dy * dy)."""
    out = []
    for (ex, ey), (gx, gy) in zip(est[:, :2].tolist(), gt[:, :2].tolist()):
        dx, dy = ex - gx, ey - gy
        out.append(math.sqrt(dx * dx + dy * dy))
    return np.array(out)


def _channel(log: Path, version: str) -> np.ndarray:
    """(n, 3): error_m, dx_m, dy_m of the log's /est/V/error messages."""
    msgs = logs.read_all(log).topic(names.topic_est_error(version))
    decode = channels.decoder(msgs.schema.name, msgs.schema.data)
    return np.array([[m.error_m, m.dx_m, m.dy_m] for m in map(decode, msgs.data)])


def _cases(lake: Path):
    for seq_id in tables.read_sequences(lake)["seq_id"].to_pylist():
        s = pq.read_table(tables.samples_path(lake, seq_id)).to_pydict()
        gt = np.column_stack([s["pos_x"], s["pos_y"], s["pos_z"]])
        flags = np.array(s["flags"], dtype=np.uint16)
        for v in VERSIONS:
            e = pq.read_table(estimates.estimates_path(lake, v, seq_id)).to_pydict()
            assert e["t_ns"] == s["t_ns"]  # one clock: row k is the same sample in both
            est = np.column_stack([e["pos_x"], e["pos_y"], e["pos_z"]])
            yield seq_id, v, est, gt, flags


def test_the_channel_the_view_and_the_metrics_agree_on_one_lake(lake):
    mets = pq.read_table(lake / names.LAKE_REPORTS / "eval-all" / names.REPORT_METRICS)
    rows = {(r["seq_id"], r["version"]): r for r in mets.to_pylist()}
    repaired_somewhere = False
    for seq_id, v, est, gt, flags in _cases(lake):
        raw = _plain_errors(est, gt)
        assert raw.max() > 0.1  # an estimate off the truth, so that agreeing says something

        # the log's error channel: the raw ground truth, and its components
        chan = _channel(logs.log_path(lake, seq_id), v)
        np.testing.assert_array_equal(chan[:, 0], raw)
        np.testing.assert_array_equal(chan[:, 1:], est[:, :2] - gt[:, :2])

        # the catalog's errors view: the same values, to the last bit
        got = catalog.run_query(lake, f"select error_m, error_3d_m from {names.VIEW_ERRORS} "
                                      f"where seq_id = '{seq_id}' and version = '{v}' "
                                      "order by t_ns")
        np.testing.assert_array_equal(np.array(got["error_m"].to_pylist(), dtype=float), raw)
        d3 = [math.sqrt(sum((a - b) * (a - b) for a, b in zip(p, q))) for p, q in zip(est, gt)]
        np.testing.assert_array_equal(np.array(got["error_3d_m"].to_pylist(), dtype=float), d3)

        # the metrics: the same error against the repaired ground truth
        track = metrics.repair_jumps(gt, flags)
        fixed = _plain_errors(est, track.pos)
        np.testing.assert_array_equal(metrics.position_errors(est, track.pos), fixed)
        row = rows[(seq_id, v)]
        np.testing.assert_allclose([row["mean_error_m"], row["median_error_m"], row["p90_error_m"]],
                                   [np.mean(fixed), np.median(fixed), np.percentile(fixed, 90)],
                                   rtol=1e-12)
        # raw and repaired differ exactly where the repair changed the ground truth
        assert np.array_equal(raw != fixed, track.repaired)
        repaired_somewhere |= bool(track.repaired.any())
    assert repaired_somewhere  # the Vicon outlier was repaired: the two truths were told apart


def test_the_sql_twin_gives_numpys_values_to_the_last_bit():
    import duckdb
    import pyarrow as pa
    from riotlog import geometry

    rng = np.random.default_rng(0)
    n = 20_000
    est = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
    gt = est + rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-4, 1, (n, 1))
    con = duckdb.connect()
    con.register("e", pa.table({"i": np.arange(n), **{f"pos_{c}": est[:, k] for k, c in enumerate("xyz")}}))
    con.register("s", pa.table({"i": np.arange(n), **{f"pos_{c}": gt[:, k] for k, c in enumerate("xyz")}}))
    got = con.execute(f"select {geometry.position_error_sql('e', 's')} from e join s using (i) "
                      "order by i").fetchnumpy()
    np.testing.assert_array_equal(next(iter(got.values())), geometry.position_error(est, gt))
    np.testing.assert_array_equal(geometry.position_error(est, gt), _plain_errors(est, gt))
