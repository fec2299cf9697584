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


def test_the_viewing_channels_read_and_decode_as_the_viewers_read_them(node_reader, tmp_path):
    """``/gt/travel``, ``/gt/path``, ``/gt/status`` and an estimate's travel, path and
    ellipse (foxglove.PoseInFrame, PosesInFrame, SceneUpdate) decoded by @mcap/support's
    protobuf with the schemas the log carries."""
    from riotlog.ingest import format as fmt
    from riotlog.ingest import synth
    from riotlog.odometry import infer
    from tests.helpers.uncertain import NoisyTruth

    root = tmp_path / "root"
    synth.synthesize(root, seed=0, sequences=1, minutes=1.0, large_scale=1)
    (tango,) = sorted(root.rglob("tango*.csv"))
    lines = tango.read_text().splitlines()
    lost = ",".join(["0", "0", "0", *(f"{v:g}" for v in fmt.TANGO_PLACEHOLDER_QUAT_XYZW)])
    lines[-700:] = [",".join(r.split(",")[:2]) + "," + lost for r in lines[-700:]]
    tango.write_text("\n".join(lines) + "\n")  # the tracker lost for the last 7 s
    lake = tmp_path / "lake"
    assert not pipeline.ingest(root, lake).failed
    (log,) = sorted((lake / "logs").glob("large_scale*.mcap"))
    infer.infer(NoisyTruth("noisy", sigma=0.25), lake, log_paths=[log], log=None)
    v = "noisy"
    topics = (names.TOPIC_GT_POSE, names.TOPIC_TF, names.TOPIC_GT_TRAVEL, names.TOPIC_GT_PATH,
              names.TOPIC_GT_STATUS, names.topic_est_pose(v), names.topic_est_travel(v),
              names.topic_est_path(v), names.topic_est_ellipse(v))
    out = read_with_mcap_core(node_reader, log, *topics)
    assert out["done"] is True
    c, d = out["counts"], out["decoded"]
    assert c[names.TOPIC_GT_TRAVEL] == c[names.TOPIC_TF]  # at the transforms' rate
    assert d[names.TOPIC_GT_TRAVEL]["frame_id"] == names.FRAME_WORLD
    q = d[names.TOPIC_GT_TRAVEL]["pose"]["orientation"]
    assert np.isclose(q["z"] ** 2 + q["w"] ** 2, 1.0) and q["x"] == q["y"] == 0  # level
    path = d[names.TOPIC_GT_PATH]  # the second: at 1 s, the poses of 0, 0.5 s and 1 s
    assert len(path["poses"]) == 3 and path["poses"][0]["orientation"] == {"w": 1}
    n = c[names.topic_est_pose(v)]  # every sample: the estimate goes on where the truth stops
    assert c[names.topic_est_travel(v)] == len(range(0, n, names.SYN_RATE_HZ // names.TF_RATE_HZ))
    assert c[names.topic_est_path(v)] == len(range(0, n, names.SYN_RATE_HZ // names.PATH_RATE_HZ)) + 1
    assert c[names.TOPIC_GT_STATUS] == 1  # where it ends: the one message (decoded: the first)
    status = d[names.TOPIC_GT_STATUS]["entities"][0]
    assert status["id"] == names.GT_STATUS_ENTITY_ID and status["frame_id"] == names.FRAME_WORLD
    assert status["texts"][0]["text"].startswith("ground truth ends: ")
    assert status["texts"][0]["billboard"] is True and len(status["cubes"]) == 1
    assert c[names.TOPIC_GT_POSE] < n
    ell = d[names.topic_est_ellipse(v)]["entities"][0]
    assert ell["id"] == names.ELLIPSE_ENTITY_ID and ell["frame_id"] == names.FRAME_WORLD
    line = ell["lines"][0]
    assert line["type"] == 1 and line["scale_invariant"] is True and line["thickness"] == 2
    assert len(line["points"]) == names.ELLIPSE_POINTS
    assert ell["lifetime"] == {}  # present, 0: never expires
    assert c[names.topic_est_ellipse(v)] == len(range(0, n, names.SYN_RATE_HZ // names.ELLIPSE_RATE_HZ))
    assert d[names.topic_est_travel(v)]["frame_id"] == names.FRAME_WORLD
