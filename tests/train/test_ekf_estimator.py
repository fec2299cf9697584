"""``RUN-ekf``: the filter over a run's window steps, resolved by name, written like any
estimate, with its covariance, and honest (no ground truth after t0)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from riotlog.app import estimators
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.lake import logs, splits
from riotlog.odometry import infer as odometry_infer
from riotlog.schemas import names
from riotlog.train import trainer
from riotlog.train.ekf_estimator import EkfEstimator
from tests.helpers.honesty import corrupt_ground_truth_after_t0, estimated_poses
from tests.helpers.raw import write_pair

TINY = {"model": {"kind": "gru", "gru_hidden": 16, "gru_layers": 1},
        "train": {"epochs_cycle1": 1, "epochs_cycle2": 0, "batch_size": 32}}
LEVEL = {"model": {**TINY["model"], "n_features": 6},
         "train": {**TINY["train"], "input_frame": "level", "features": "imu6"}}


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ekf")
    root = tmp / "root"
    for k in range(1, 4):
        write_pair(root, "handheld/data1", k, n=900, seed=k)
    lake = tmp / "lake"
    pipeline.ingest(root, lake)
    splits.make_split(lake, "by-sequence")
    for name, cfg in (("tiny", TINY), ("tiny-level", LEVEL)):
        path = tmp / f"{name}.json"
        path.write_text(json.dumps(cfg))
        trainer.train_run(lake, "by-sequence", "gru", config=path, name=name, log=None)
    return lake


@pytest.mark.parametrize("run", ["tiny-level", "tiny"])
def test_run_ekf_is_the_filter_over_the_runs_steps(lake, run):
    est = estimators.estimator_for(run + names.EKF_SUFFIX, lake)
    assert isinstance(est, EkfEstimator) and est.version == run + "-ekf"
    seq = odometry_infer.read_sequence(lake / "logs" / "handheld-data1-2.mcap")[0]
    (e,) = est.estimate([seq])
    (net,) = est.run.estimate([seq])
    assert e.pos.shape == (seq.n, 3) and e.quat.shape == (seq.n, 4)
    assert np.array_equal(e.pos[0], seq.pos0) and np.isfinite(e.pos).all()
    assert e.cov.shape == (seq.n, 3, 3) and not e.cov[0].any()
    assert np.all(np.linalg.eigvalsh(e.cov[1:, :2, :2]) > 0)
    assert np.trace(e.cov[-1]) > np.trace(e.cov[seq.n // 2])  # nothing fixes the position
    if run == "tiny-level":  # the filter's heading turns the level-frame steps again
        assert not np.allclose(e.pos, net.pos)
    else:  # body frame: the network's displacements are the world's already
        np.testing.assert_allclose(e.pos, net.pos, atol=1e-9)
    info = est.info()
    assert info["method"] == run + "-ekf" and info["kind"] == "filter" and info["run"] == run
    assert info["step_covariance"].startswith("fixed (fixed: 0.2 m an axis")  # no covariance head
    assert "magnetometer every 1 s" in info["heading_updates"] and "ekf_mag_deg" in info
    assert e.info["ekf_step_cov"] == "fixed" and "ekf_heading_updates" in e.info
    assert est.windows([seq]) == est.run.windows([seq])


def test_run_ekf_is_inferred_into_the_log_and_refuses_truth_priors(lake, tmp_path):
    log = tmp_path / "handheld-data1-3.mcap"
    shutil.copy(lake / "logs" / "handheld-data1-3.mcap", log)
    r = estimators.infer("tiny-level-ekf", lake, log_paths=[log], log=None)
    assert r.version == "tiny-level-ekf"
    meta = [m.metadata for m in logs.read_all(log).metadata
            if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == r.version]
    assert meta and meta[0]["filter"] == "ekf" and meta[0]["run"] == "tiny-level"
    r = estimators.infer("tiny-level-ekf", lake, log_paths=[log], alignment="self", log=None)
    assert r.version == "tiny-level-self-aligned-ekf"
    with pytest.raises(RiotlogError, match="this estimator has none"):
        estimators.infer("tiny-level-ekf", lake, log_paths=[log], priors="truth", log=None)
    with pytest.raises(RiotlogError):
        estimators.infer("nope-ekf", lake, log_paths=[log], log=None)


def test_run_ekf_does_not_change_when_the_ground_truth_after_t0_does(lake, tmp_path):
    own = Path(shutil.copytree(lake, tmp_path / "lake"))
    log = own / "logs" / "handheld-data1-1.mcap"
    version = "tiny-level-ekf"
    estimators.infer(version, own, log_paths=[log], log=None)
    pos, quat = estimated_poses(version, log)
    t, gt_pos, _ = logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))
    corrupt_ground_truth_after_t0(log, seed=11)
    gt2 = logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))[1]
    assert np.array_equal(gt2[0], gt_pos[0]) and (gt2[1:] != gt_pos[1:]).any(axis=1).all()
    estimators.infer(version, own, log_paths=[log], log=None)
    pos2, quat2 = estimated_poses(version, log)
    assert np.array_equal(pos, pos2) and np.array_equal(quat, quat2)
