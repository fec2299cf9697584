"""Recursive inference: honest (no ground truth after t0), batched like one at a time,
written into the logs; mismatches are one-line errors that leave every log unchanged."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from riotlog.lake import logs
from riotlog.lake import splits
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.lake import channels as enc
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from riotlog.app import estimators
from riotlog.lake import estimates
from riotlog.odometry import infer as odometry_infer
from riotlog.train import estimator as run_estimator
from riotlog.train import trainer
from tests.helpers.raw import write_pair

TINY = {"model": {"kind": "gru", "gru_hidden": 16, "gru_layers": 1},
        "train": {"epochs_cycle1": 1, "epochs_cycle2": 1, "batch_size": 32}}


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("infer")
    root = tmp / "root"
    for k in range(1, 5):
        write_pair(root, "handheld/data1", k, n=900, seed=k)
    lake = tmp / "lake"
    pipeline.ingest(root, lake)
    splits.make_split(lake, "by-sequence")
    cfg = tmp / "tiny.json"
    cfg.write_text(json.dumps(TINY))
    trainer.train_run(lake, "by-sequence", "gru", config=cfg, name="tiny", log=None)
    level = tmp / "tiny-level.json"
    level.write_text(json.dumps({**TINY, "train": {**TINY["train"], "input_frame": "level",
                                                   "features": "imu6", "augment_yaw": True,
                                                   "augment_gyro_bias_dps": 0.5}} | {
        "model": {**TINY["model"], "n_features": 6}}))
    trainer.train_run(lake, "by-sequence", "gru", config=level, name="tiny-level", log=None)
    walk = tmp / "tiny-walk.json"
    walk.write_text(json.dumps({**TINY, "train": {**TINY["train"], "input_frame": "walk",
                                                  "features": "imu6"}} | {
        "model": {**TINY["model"], "n_features": 6}}))
    trainer.train_run(lake, "by-sequence", "gru", config=walk, name="tiny-walk", log=None)
    hint = tmp / "tiny-hint.json"
    hint.write_text(json.dumps({**TINY, "train": {**TINY["train"], "input_frame": "level",
                                                  "features": "imu6+walk"}} | {
        "model": {**TINY["model"], "n_features": 9}}))
    trainer.train_run(lake, "by-sequence", "gru", config=hint, name="tiny-hint", log=None)
    return lake


def _estimates(lake, version, log):
    return logs.decode_poses(logs.read_all(log).topic(names.topic_est_pose(version)))[1]


def _estimated_poses(version, log):
    """(pos, quat) of the estimate ``version`` in the log."""
    return logs.decode_poses(logs.read_all(log).topic(names.topic_est_pose(version)))[1:]


def _ground_truth(log):
    """(t_ns, pos, quat) of the log's ground-truth poses."""
    return logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))


def _errors(log, version):
    """The ``error_m`` of each message of version's error channel (m)."""
    err = logs.read_all(log).topic(names.topic_est_error(version))
    assert err is not None, f"{log}: no error channel for {version}"
    decode = ch.decoder(err.schema.name, err.schema.data)
    return np.array([decode(m).error_m for m in err.data])


def _corrupt_ground_truth_after_t0(log, seed):
    """Replace every ground-truth pose but the first with nonsense drawn from ``seed``:
    positions tens of metres off, attitudes at random."""
    contents = logs.read_all(log)
    gt = contents.topic(names.TOPIC_GT_POSE)
    t, pos, quat = logs.decode_poses(gt)
    rng = np.random.default_rng(seed)
    pos[1:] = rng.normal(0, 50, pos[1:].shape)
    q = rng.normal(size=quat[1:].shape)
    quat[1:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    gt.data = enc.encode_pose_in_frame(t, pos, quat).messages()
    logs.rewrite(contents)


@pytest.fixture
def own_lake(lake, tmp_path):
    """A copy of the module's lake for one test: its trained runs, logs nobody else changed."""
    return Path(shutil.copytree(lake, tmp_path / "lake"))


HONEST = ["tiny", "tiny-level", "tiny-walk", "tiny-hint", "stationary", "pdr", "strapdown"]


@pytest.mark.parametrize(("version", "seed"), [(v, k) for k, v in enumerate(HONEST, start=1)],
                         ids=HONEST)
def test_estimates_do_not_change_when_the_ground_truth_after_t0_does(own_lake, version, seed):
    """Each case corrupts a log of its own lake copy with its own draw, and checks that the
    corruption did change the log before it checks that the estimate did not."""
    log = own_lake / "logs" / "handheld-data1-1.mcap"
    estimators.infer(version, own_lake, log_paths=[log], log=None)
    (pos_before, quat_before), err_before = _estimated_poses(version, log), _errors(log, version)
    t, pos, quat = _ground_truth(log)
    _corrupt_ground_truth_after_t0(log, seed)
    # the log's ground truth did change: every pose after t0, and none but those
    t2, pos2, quat2 = _ground_truth(log)
    assert np.array_equal(t2, t)
    assert np.array_equal(pos2[0], pos[0]) and np.array_equal(quat2[0], quat[0])
    assert (pos2[1:] != pos[1:]).any(axis=1).all() and (quat2[1:] != quat[1:]).any(axis=1).all()
    estimators.infer(version, own_lake, log_paths=[log], log=None)
    pos_after, quat_after = _estimated_poses(version, log)
    assert np.array_equal(pos_before, pos_after) and np.array_equal(quat_before, quat_after)
    # the error channel does see the corrupted truth: it is computed after estimation
    err_after = _errors(log, version)
    assert err_after.shape == err_before.shape == (pos_after.shape[0],)
    np.testing.assert_allclose(err_after, np.hypot(*(pos_after[:, :2] - pos2[:, :2]).T),
                               rtol=1e-12)
    assert err_after[0] == err_before[0] and (err_after[1:] != err_before[1:]).all()


def test_batched_inference_equals_one_sequence_at_a_time(lake):
    from riotlog.train.runs import load_run

    model, info, norm = load_run(lake, "tiny")
    seqs = [odometry_infer.read_sequence(lake / "logs" / f"handheld-data1-{k}.mcap")[0]
            for k in (2, 3)]
    feats = [s.features(names.FEATURES_IMU9) for s in seqs]
    feats[1] = feats[1][:700]  # sequences of different lengths
    together = run_estimator.recursive_estimate(model, norm, feats, window=info.window,
                                        stride=info.stride)
    alone = [run_estimator.recursive_estimate(model, norm, [f], window=info.window,
                                      stride=info.stride)[0] for f in feats]
    for a, b in zip(together, alone):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, atol=1e-5)
    assert np.all(together[0][0] == 0)


def test_estimates_go_into_the_log_and_the_estimates_table(lake):
    import polars as pl

    log = lake / "logs" / "handheld-data1-2.mcap"
    report = estimators.infer("tiny", lake, log_paths=[log], log=None)
    assert report.sequences == ["handheld-data1-2"]
    est = _estimates(lake, "tiny", log)
    table = pl.read_parquet(estimates.estimates_path(lake, "tiny", "handheld-data1-2"))
    assert np.array_equal(table.select("pos_x", "pos_y", "pos_z").to_numpy(), est)
    assert "tiny" in logs.versions(logs.read_all(log).topics)


def test_a_run_of_another_window_is_refused_and_no_log_changes(lake, tmp_path):
    root = tmp_path / "root"
    write_pair(root, "pocket/data1", 1, n=600)
    other = tmp_path / "lake50"
    pipeline.ingest(root, other, window=50, stride=25)
    log = other / "logs" / "pocket-data1-1.mcap"
    before = log.read_bytes()
    # the run lives in the first lake; point it at a log of the second
    with pytest.raises(RiotlogError, match="windows of 50 samples"):
        estimators.infer("tiny", lake, log_paths=[log], log=None)
    assert log.read_bytes() == before


def test_a_log_without_ground_truth_is_estimated_from_the_origin(lake, tmp_path):
    src = lake / "logs" / "handheld-data1-3.mcap"
    log = tmp_path / "no-gt.mcap"
    log.write_bytes(src.read_bytes())
    logs.rewrite(logs.read_all(log), keep_channel=lambda t: not t.startswith(("/gt/", "/tf")))
    estimators.infer("stationary", lake, log_paths=[log], log=None)
    c = logs.read_all(log)
    _, pos, _ = logs.decode_poses(c.topic(names.topic_est_pose("stationary")))
    assert (pos == 0).all()
    assert c.topic(names.topic_est_error("stationary")) is None


def test_the_level_frame_with_no_turns_is_the_body_frame(lake):
    """With every heading 0 the level recursion is the body recursion, step for step."""
    from riotlog.train.runs import load_run

    model, info, norm = load_run(lake, "tiny")
    seq = odometry_infer.read_sequence(lake / "logs" / "handheld-data1-2.mcap")[0]
    f = seq.features(names.FEATURES_IMU9)
    zero = np.zeros(seq.n)
    body = run_estimator.recursive_estimate(model, norm, [f], window=info.window,
                                            stride=info.stride)[0]
    level = run_estimator.recursive_estimate(model, norm, [f], window=info.window,
                                             stride=info.stride, rel_heading=[zero],
                                             world_heading=[zero])[0]
    np.testing.assert_allclose(level, body, atol=1e-6)


def test_a_level_run_says_its_frame_and_heading_source(lake):
    log = lake / "logs" / "handheld-data1-2.mcap"
    estimators.infer("tiny-level", lake, log_paths=[log], log=None)
    meta = [m.metadata for m in logs.read_all(log).metadata
            if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == "tiny-level"]
    assert meta and meta[0]["input_frame"] == "level" and meta[0]["heading"] == "filter"
    # the run learned the field of its training sequences and says what it made of this one
    run = json.loads((lake / "runs" / "tiny-level" / names.RUN_INFO).read_text())
    assert run["magnetic_field"]["gt_source"] == names.GT_VICON
    assert run["magnetic_field"]["sequences"] >= 1
    assert meta[0]["alignment"] in ("field", "self") and "learned field" in meta[0]["field_check"]
    assert (meta[0]["alignment"] == "field") == ("field_ut" in meta[0])
    # --alignment self: the sequence's own first seconds, under another version
    r = estimators.infer("tiny-level", lake, log_paths=[log], alignment="self", log=None)
    assert r.version == "tiny-level" + names.SELF_ALIGNED_SUFFIX
    selfa = [m.metadata for m in logs.read_all(log).metadata
             if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == r.version]
    assert selfa[0]["alignment"] == "self" and "field_check" not in selfa[0]
    with pytest.raises(RiotlogError, match="always self-align"):
        estimators.infer("pdr", lake, log_paths=[log], alignment="self", log=None)


@pytest.mark.parametrize(("version", "frame"), [("tiny-walk", "walk"), ("tiny-hint", "level")])
def test_a_walk_run_takes_the_angle_its_training_windows_took(lake, version, frame):
    """The walking direction (the walk frame's turn, imu6+walk's hint) comes from the IMU
    alone, the same in training (the samples table) and at inference (the log), and the
    estimate says which it took."""
    from riotlog.train import data

    log = lake / "logs" / "handheld-data1-2.mcap"
    estimators.infer(version, lake, log_paths=[log], log=None)
    meta = [m.metadata for m in logs.read_all(log).metadata
            if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == version]
    assert meta and meta[0]["input_frame"] == frame
    trained = np.degrees(data.sequence_walk_angle(lake, "handheld-data1-2"))
    assert float(meta[0]["walk_angle_deg"]) == pytest.approx(trained, abs=0.05)
    assert np.isfinite(_estimates(lake, version, log)).all()


def test_truth_priors_are_marked_and_do_use_the_ground_truth(lake, tmp_path):
    """--priors truth (not honest) writes RUN-truth-priors, says so, and its estimates do
    move with the ground truth after t0: the opposite of the honesty test above."""

    src = lake / "logs" / "handheld-data1-3.mcap"
    log = tmp_path / "handheld-data1-3.mcap"
    log.write_bytes(src.read_bytes())
    r = estimators.infer("tiny", lake, log_paths=[log], priors="truth", log=None)
    version = "tiny" + names.TRUTH_PRIORS_SUFFIX
    assert r.version == version
    meta = [m.metadata for m in logs.read_all(log).metadata
            if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == version]
    assert meta[0]["priors"] == "truth" and meta[0]["ground_truth_after_t0"].startswith("yes")
    before = _estimates(lake, version, log)
    _corrupt_ground_truth_after_t0(log, seed=0)
    estimators.infer("tiny", lake, log_paths=[log], priors="truth", log=None)
    assert not np.allclose(before, _estimates(lake, version, log))
    with pytest.raises(RiotlogError, match="for trained runs"):
        estimators.infer("pdr", lake, log_paths=[log], priors="truth", log=None)


def test_reports_say_a_truth_priors_version_is_not_honest(lake):
    from riotlog.eval import evaluate

    all_logs = sorted((lake / "logs").glob("*.mcap"))
    estimators.infer("stationary", lake, log_paths=all_logs, log=None)
    estimators.infer("tiny", lake, log_paths=all_logs, priors="truth", log=None)
    res = evaluate.evaluate(lake, versions=["tiny" + names.TRUTH_PRIORS_SUFFIX],
                            out=lake / "reports" / "truth")
    assert "**Not honest: `tiny-truth-priors`**" in res.report.read_text()
    assert any(line.startswith("NOT HONEST: tiny-truth-priors") for line in evaluate.format_summary(res))


@pytest.mark.parametrize("version", ["tiny", "tiny-level"])
def test_window_steps_chain_to_the_estimate(lake, version):
    """Each window step's displacement, turned by its world heading (level frame) or as it is
    (body frame), is est[b] - est[a] of the very estimate it comes with; the steps cover the
    sequence window by window, and the estimate is estimate()'s."""
    from riotlog.train import frames

    est = run_estimator.RunEstimator(lake, version)
    seqs = [odometry_infer.read_sequence(lake / "logs" / f"handheld-data1-{k}.mcap")[0]
            for k in (2, 3)]
    both = est.estimate_steps(seqs)
    plain = est.estimate(seqs)
    for seq, (e, st), p in zip(seqs, both, plain):
        np.testing.assert_array_equal(e.pos, p.pos)
        starts = run_estimator._starts(seq.n, est.window, est.stride)
        assert st.a.tolist() == starts and st.disp.shape == (len(starts), 3)
        assert st.b.tolist() == [a + est.window - 1 for a in starts] and st.b[-1] == seq.n - 1
        assert st.cov is None and e.cov is None  # no covariance head
        world = st.disp if st.psi is None else frames.rotate_z(st.disp, st.psi)
        np.testing.assert_allclose(world, e.pos[st.b] - e.pos[st.a], atol=1e-9)
        assert np.abs(st.disp).max() > 0.01  # the displacements are not all zero
        if version == "tiny-level":
            assert st.psi.shape == (len(starts),) and np.ptp(st.psi) > 0  # headings turn
            # the turn matters: unturned, the displacements would not chain
            assert not np.allclose(st.disp[:, :2], world[:, :2], atol=1e-3)
        else:
            assert st.psi is None
