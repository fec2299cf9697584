"""Logs read by @mcap/core, the library the Foxglove app itself reads MCAP with (Node)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from riotlog.ingest import pipeline
from riotlog.lake import logs
from riotlog.schemas import names
from tests.helpers.raw import write_pair

NODE_DIR = Path(__file__).parent.parent / "node"


@pytest.fixture(scope="module")
def node_reader() -> list[str]:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: cannot run the viewers' MCAP reader")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip(f"@mcap/core is not installed: run `npm ci` in {NODE_DIR}")
    return [node, str(NODE_DIR / "check_mcap.mjs")]


def read_with_mcap_core(node_reader: list[str], log: Path, *topics: str) -> dict:
    r = subprocess.run([*node_reader, str(log), *topics], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_ingested_log_reads_to_the_footer_and_decodes(node_reader, tmp_path):
    write_pair(tmp_path / "root", "handheld/data1", 1, n=3000)
    lake = tmp_path / "lake"
    report = pipeline.ingest(tmp_path / "root", lake)
    assert not report.failed
    log = lake / "logs" / "handheld-data1-1.mcap"
    topics = (names.TOPIC_IMU, names.TOPIC_GT_POSE, names.TOPIC_GT_TRAIL, names.TOPIC_TF)
    out = read_with_mcap_core(node_reader, log, *topics)
    assert out["done"] is True
    assert out["records"]["Footer"] == 1 and out["records"]["Attachment"] == 2
    assert out["counts"][names.TOPIC_IMU] == out["counts"][names.TOPIC_GT_POSE] == 3000
    pose = out["decoded"][names.TOPIC_GT_POSE]
    assert pose["frame_id"] == names.FRAME_WORLD
    # the second pose, on the recording's own clock: write_pair's column 0 is 1.4955e11 x 10 ms
    # (2017-05-23T00:40Z, +-14 h), so the log starts at that day's midnight, UTC
    t0 = int(logs.read_all(log).topic(names.TOPIC_GT_POSE).log_time[0])
    assert t0 == 1_495_497_600 * names.NS_PER_S
    assert pose["timestamp"] == dict(zip(("seconds", "nanos"),
                                         divmod(t0 + names.SYN_PERIOD_NS, names.NS_PER_S)))
    assert np.isclose(pose["pose"]["position"]["x"], 0.01, atol=1e-4)  # vicon_rows walks along x
    imu = out["decoded"][names.TOPIC_IMU]
    assert imu["sample"] == 1 and np.isclose(imu["linear_acceleration"]["z"], names.G, atol=0.5)
    assert len(out["decoded"][names.TOPIC_GT_TRAIL]["poses"]) >= 1
    assert out["decoded"][names.TOPIC_TF]["child_frame_id"] == names.FRAME_GT


def test_log_rewritten_by_infer_reads_and_decodes(node_reader, tmp_path):
    from riotlog.app import estimators

    write_pair(tmp_path / "root", "pocket/data1", 1, n=2000)
    lake = tmp_path / "lake"
    pipeline.ingest(tmp_path / "root", lake)
    log = lake / "logs" / "pocket-data1-1.mcap"
    estimators.infer("stationary", lake, log_paths=[log], log=None)
    estimators.infer("pdr", lake, log_paths=[log], log=None)
    estimators.infer("stationary", lake, log_paths=[log], log=None)  # replaced: chunks copied
    v = "pdr"
    topics = (names.TOPIC_GT_POSE, names.topic_est_pose(v), names.topic_est_trail(v),
              names.topic_est_tf(v), names.topic_est_error(v), names.topic_est_pose("stationary"))
    out = read_with_mcap_core(node_reader, log, *topics)
    assert out["done"] is True and out["records"]["Attachment"] == 2
    assert all(out["counts"][t] == 2000 for t in (names.TOPIC_GT_POSE, names.topic_est_pose(v),
                                                  names.topic_est_error(v)))
    assert out["decoded"][names.topic_est_tf(v)]["child_frame_id"] == names.frame_est(v)
    err = out["decoded"][names.topic_est_error(v)]
    assert set(err) >= {"timestamp", "error_m", "dx_m", "dy_m"}
    pose = out["decoded"][names.topic_est_pose("stationary")]["pose"]["position"]
    first = out["decoded"][names.TOPIC_GT_POSE]["pose"]["position"]
    assert np.isclose(pose["y"], 1.5, atol=0.01) and np.isclose(first["y"], 1.5, atol=0.01)


def test_the_covariance_channel_reads_and_decodes_as_the_viewers_read_it(node_reader, tmp_path):
    """``/est/V/covariance`` (riotlog.PositionCovariance) decoded by @mcap/support's protobuf
    with the schema the log carries: every field a Plot panel would draw, the values written."""
    from riotlog.odometry import infer
    from tests.helpers.uncertain import NoisyTruth

    write_pair(tmp_path / "root", "pocket/data1", 1, n=2000)
    lake = tmp_path / "lake"
    pipeline.ingest(tmp_path / "root", lake)
    log = lake / "logs" / "pocket-data1-1.mcap"
    infer.infer(NoisyTruth("noisy", sigma=0.25), lake, log_paths=[log], log=None)
    v = "noisy"
    out = read_with_mcap_core(node_reader, log, names.topic_est_pose(v),
                              names.topic_est_covariance(v))
    assert out["done"] is True
    assert out["counts"][names.topic_est_covariance(v)] == out["counts"][names.topic_est_pose(v)] == 2000
    cov = out["decoded"][names.topic_est_covariance(v)]  # the second sample's
    assert cov["frame_id"] == names.FRAME_WORLD
    assert cov["timestamp"] == out["decoded"][names.topic_est_pose(v)]["timestamp"]
    for f in ("cov_xx_m2", "cov_yy_m2", "cov_zz_m2"):
        assert cov[f] == pytest.approx(0.25 ** 2, rel=1e-15)
    for f in ("sigma_x_m", "sigma_y_m", "sigma_xy_m", "sigma_major_m", "sigma_minor_m"):
        assert cov[f] == pytest.approx(0.25, rel=1e-15)
    # proto3 leaves fields of value 0 out of toObject: the off-diagonal terms and the angle
    assert all(cov.get(f, 0) == 0 for f in ("cov_xy_m2", "cov_xz_m2", "cov_yz_m2",
                                             "major_angle_rad"))
