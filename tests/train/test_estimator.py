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
from tests.helpers.honesty import corrupt_ground_truth_after_t0, estimated_poses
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
    cov = tmp / "tiny-cov.json"  # the level frame with a covariance head, NLL after 1 epoch
    cov.write_text(json.dumps({**TINY, "train": {**TINY["train"], "input_frame": "level",
                                                 "features": "imu6", "nll_after_epochs": 1}} | {
        "model": {**TINY["model"], "n_features": 6, "covariance": True}}))
    trainer.train_run(lake, "by-sequence", "gru", config=cov, name="tiny-cov", log=None)
    return lake


def _estimates(lake, version, log):
    return logs.decode_poses(logs.read_all(log).topic(names.topic_est_pose(version)))[1]


def _ground_truth(log):
    """(t_ns, pos, quat) of the log's ground-truth poses."""
    return logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))


def _errors(log, version):
    """The ``error_m`` of each message of version's error channel (m)."""
    err = logs.read_all(log).topic(names.topic_est_error(version))
    assert err is not None, f"{log}: no error channel for {version}"
    decode = ch.decoder(err.schema.name, err.schema.data)
    return np.array([decode(m).error_m for m in err.data])


@pytest.fixture
def own_lake(lake, tmp_path):
    """A copy of the module's lake for one test: its trained runs, logs nobody else changed."""
    return Path(shutil.copytree(lake, tmp_path / "lake"))


HONEST = ["tiny", "tiny-level", "tiny-walk", "tiny-hint", "tiny-cov", "stationary", "pdr",
          "strapdown"]


@pytest.mark.parametrize(("version", "seed"), [(v, k) for k, v in enumerate(HONEST, start=1)],
                         ids=HONEST)
def test_estimates_do_not_change_when_the_ground_truth_after_t0_does(own_lake, version, seed):
    """Each case corrupts a log of its own lake copy with its own draw, and checks that the
    corruption did change the log before it checks that the estimate did not."""
    log = own_lake / "logs" / "handheld-data1-1.mcap"
    estimators.infer(version, own_lake, log_paths=[log], log=None)
    (pos_before, quat_before), err_before = estimated_poses(version, log), _errors(log, version)
    t, pos, quat = _ground_truth(log)
    corrupt_ground_truth_after_t0(log, seed)
    # the log's ground truth did change: every pose after t0, and none but those
    t2, pos2, quat2 = _ground_truth(log)
    assert np.array_equal(t2, t)
    assert np.array_equal(pos2[0], pos[0]) and np.array_equal(quat2[0], quat[0])
    assert (pos2[1:] != pos[1:]).any(axis=1).all() and (quat2[1:] != quat[1:]).any(axis=1).all()
    estimators.infer(version, own_lake, log_paths=[log], log=None)
    pos_after, quat_after = estimated_poses(version, log)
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
    corrupt_ground_truth_after_t0(log, seed=0)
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


@pytest.mark.parametrize("version", ["tiny", "tiny-level", "tiny-cov"])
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
        if version == "tiny-cov":  # its own head: a covariance a step and a sample
            assert st.cov.shape == (len(starts), 3, 3) and e.cov.shape == (seq.n, 3, 3)
            assert (np.diagonal(st.cov, axis1=1, axis2=2) > 0).all()
            assert not e.cov[0].any() and (np.linalg.eigvalsh(e.cov[1:]) > 0).all()
            # it grows along the sequence: each window's added to its anchor's
            assert np.trace(e.cov[-1]) > np.trace(e.cov[est.window - 1]) > 0
        else:
            assert st.cov is None and e.cov is None  # no covariance head
        world = st.disp if st.psi is None else frames.rotate_z(st.disp, st.psi)
        np.testing.assert_allclose(world, e.pos[st.b] - e.pos[st.a], atol=1e-9)
        assert np.abs(st.disp).max() > 0.01  # the displacements are not all zero
        if version != "tiny":
            assert st.psi.shape == (len(starts),) and np.ptp(st.psi) > 0  # headings turn
            # the turn matters: unturned, the displacements would not chain
            assert not np.allclose(st.disp[:, :2], world[:, :2], atol=1e-3)
        else:
            assert st.psi is None


# -- the recursion's covariance -------------------------------------------------------------------
class _Identity:
    """Stands in for a run's NormStats: inputs as they are."""

    @staticmethod
    def apply(x):
        return x


class _ConstantVariance:
    """Stands in for a model with a covariance head: 0.1 m a step forward (x of the window's
    frame), and ``var`` (3,) m² at every step (``by_step``: ``j * var`` at step j)."""

    def __init__(self, var, by_step: bool = False) -> None:
        import torch

        self.var = torch.tensor(var, dtype=torch.float32)
        self.by_step = by_step

    def __call__(self, imu, prior):
        import torch

        B, T, _ = imu.shape
        j = torch.arange(T, dtype=torch.float32)[None, :, None]  # (1, T, 1)
        pos = (j * torch.tensor([0.1, 0.0, 0.0])).expand(B, T, 3)
        var = (j * self.var if self.by_step else self.var.expand(1, T, 3)).expand(B, T, 3)
        return {"pos": pos, "pos_var": var}


def _rot(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


C = (0.01, 0.04, 0.0009)  #: m², the stand-in's variance, x, y, z


@pytest.mark.parametrize("n", [30, 32])
def test_the_covariance_after_k_windows_is_k_window_variances(n):
    """Windows of 10 every 5, a constant diagonal variance D a window, the body frame: the
    samples window k (1, 2, ...) adds have k D. With 32 samples the last window starts at 22
    (ending at the last sample), inside window 4's samples (20-24, 4 D): its samples 30 and
    31 get 4 D + D = 5 D, not window 5's 5 D + D: the anchor's covariance is carried."""
    from riotlog.train import estimator as est

    (r,) = est.recursion(_ConstantVariance(C), _Identity(), [np.zeros((n, 6), np.float32)],
                         window=10, stride=5)
    k = np.zeros(n)
    k[1:10], k[10:15], k[15:20], k[20:25], k[25:30] = 1, 2, 3, 4, 5
    k[30:] = 5  # n = 32: the window at 22 (4 D) adds 1 D
    assert r.cov.shape == (n, 3, 3)
    np.testing.assert_allclose(r.cov, k[:, None, None] * np.diag(C)[None], rtol=1e-6)
    assert r.steps.cov.shape == (len(r.steps.a), 3, 3)
    np.testing.assert_allclose(r.steps.cov, np.broadcast_to(np.diag(C), r.steps.cov.shape),
                               rtol=1e-6)
    assert r.steps.a.tolist() == ([0, 5, 10, 15, 20] + ([22] if n == 32 else []))


def test_the_covariance_takes_the_variance_of_each_new_samples_step():
    """A variance j D at step j: sample i of any window is its anchor's plus (i - anchor) D,
    so every sample has i D (the window steps' cov that of their last step, 9 D); and a
    sequence shorter than a window ends its one step at its last sample."""
    from riotlog.train import estimator as est

    q = np.array(C)
    long, short = est.recursion(_ConstantVariance(C, by_step=True), _Identity(),
                                [np.zeros((32, 6), np.float32), np.zeros((7, 6), np.float32)],
                                window=10, stride=5)
    np.testing.assert_allclose(long.cov, np.arange(32)[:, None, None] * np.diag(q)[None], rtol=1e-6)
    np.testing.assert_allclose(long.steps.cov, np.broadcast_to(9 * np.diag(q), (6, 3, 3)), rtol=1e-6)
    assert short.steps.a.tolist() == [0] and short.steps.b.tolist() == [6]
    np.testing.assert_allclose(short.cov, np.arange(7)[:, None, None] * np.diag(q)[None], rtol=1e-6)
    np.testing.assert_allclose(short.steps.cov[0], 6 * np.diag(q), rtol=1e-6)
    np.testing.assert_allclose(short.steps.disp[0], [0.6, 0.0, 0.0], atol=1e-6)


def test_the_level_frame_turns_each_windows_variance_by_its_heading():
    """Headings 0.1 rad a sample: window k's samples get the sum over the windows of their
    chain (k windows here, 30 samples) of R(psi[a]) D R(psi[a])^T, a each window's anchor;
    the window steps keep D in the window's frame."""
    from riotlog.train import estimator as est

    n = 30
    psi = 0.1 * np.arange(n)
    (r,) = est.recursion(_ConstantVariance(C), _Identity(), [np.zeros((n, 6), np.float32)],
                         window=10, stride=5, rel_heading=[np.zeros(n)], world_heading=[psi])
    D = np.diag(C)
    turned = [_rot(psi[a]) @ D @ _rot(psi[a]).T for a in (0, 5, 10, 15, 20)]
    expected = np.zeros((n, 3, 3))
    for k, (lo, hi) in enumerate([(1, 10), (10, 15), (15, 20), (20, 25), (25, 30)]):
        expected[lo:hi] = sum(turned[: k + 1])
    np.testing.assert_allclose(r.cov, expected, rtol=1e-6, atol=1e-12)
    assert abs(r.cov[-1, 0, 1]) > 1e-4  # the turns do mix x and y
    np.testing.assert_allclose(r.steps.cov, np.broadcast_to(D, (5, 3, 3)), rtol=1e-6)
    np.testing.assert_allclose(r.steps.psi, psi[[0, 5, 10, 15, 20]])
    # and the positions chain as they do without a head: 0.9 m a window step, turned
    np.testing.assert_allclose(r.steps.disp, np.broadcast_to([0.9, 0.0, 0.0], (5, 3)), atol=1e-6)


@pytest.mark.parametrize("version", ["tiny", "tiny-level"])
def test_a_model_returning_pos_var_fills_the_estimates_covariance(lake, version):
    """Any model that returns "pos_var" (a run's own head, an ensemble) alike: the estimate's
    covariance at each window's last sample is its anchor's plus the window's variance at
    that step turned into the world; the positions are those of the model without it."""
    import torch

    est = run_estimator.RunEstimator(lake, version)
    seq = odometry_infer.read_sequence(lake / "logs" / "handheld-data1-2.mcap")[0]
    (plain, plain_steps), = est.estimate_steps([seq])
    model = est.model

    def with_variance(imu, prior):
        out = model(imu, prior)
        step = torch.arange(imu.shape[1], dtype=torch.float32)[None, :, None]
        return {**out, "pos_var": (1e-3 + step * 1e-4) * torch.tensor([1.0, 2.0, 0.5])}

    est.model = with_variance
    (e, st), = est.estimate_steps([seq])
    np.testing.assert_array_equal(e.pos, plain.pos)
    np.testing.assert_array_equal(st.disp, plain_steps.disp)
    assert e.cov.shape == (seq.n, 3, 3) and not e.cov[0].any()
    np.testing.assert_allclose(e.cov, np.swapaxes(e.cov, 1, 2), atol=1e-15)
    assert (np.linalg.eigvalsh(e.cov[1:]) > 0).all()
    last = st.b - st.a  # the step of each window's last sample
    var = (1e-3 + last[:, None] * 1e-4) * np.array([1.0, 2.0, 0.5])  # (k, 3)
    np.testing.assert_allclose(st.cov, var[:, :, None] * np.eye(3)[None], rtol=1e-6)
    R = (np.stack([_rot(p) for p in st.psi]) if st.psi is not None
         else np.broadcast_to(np.eye(3), (len(st.a), 3, 3)))
    added = R @ st.cov @ np.swapaxes(R, 1, 2)
    np.testing.assert_allclose(e.cov[st.b] - e.cov[st.a], added, rtol=1e-6, atol=1e-12)
    if version == "tiny-level":
        assert np.abs(e.cov[:, 0, 1]).max() > 1e-5  # turned: x and y correlated somewhere


def test_a_run_written_before_the_covariance_head_loads_infers_and_resumes(lake, tmp_path):
    """A run folder whose checkpoints, run.json and history know nothing of the head (no
    model.covariance, train.nll_after_epochs, objective or val_nll, as runs trained before
    it are): it loads, infers exactly the positions it did, with no covariance, and resumes
    with its epochs' objective filled in as the MSE they were."""
    import pyarrow.parquet as pq
    import torch

    from riotlog.train import runs

    own = Path(shutil.copytree(lake, tmp_path / "lake"))
    old = runs.run_dir(own, "tiny")
    for name in (names.RUN_BEST, names.RUN_CHECKPOINT):
        ckpt = torch.load(old / name, weights_only=True)
        del ckpt["model_args"]["covariance"], ckpt["config"]["model"]["covariance"]
        del ckpt["config"]["train"]["nll_after_epochs"]
        for row in ckpt.get("history", []):
            del row["objective"], row["val_nll"]
        torch.save(ckpt, old / name)
    info = json.loads((old / names.RUN_INFO).read_text())
    del info["config"]["model"]["covariance"], info["config"]["train"]["nll_after_epochs"]
    (old / names.RUN_INFO).write_text(json.dumps(info))
    hist = pq.read_table(old / names.RUN_HISTORY)
    pq.write_table(hist.drop_columns(["objective", "val_nll"]), old / names.RUN_HISTORY)

    seqs = [odometry_infer.read_sequence(own / "logs" / f"handheld-data1-{k}.mcap")[0]
            for k in (2, 3)]
    before = run_estimator.RunEstimator(lake, "tiny").estimate(seqs)
    after = run_estimator.RunEstimator(own, "tiny").estimate(seqs)
    for b, a in zip(before, after):
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.quat, b.quat)
        assert a.cov is None
    cfg = tmp_path / "more.json"
    cfg.write_text(json.dumps({**TINY, "train": {**TINY["train"], "epochs_cycle2": 2}}))
    s = trainer.train_run(own, "by-sequence", "gru", config=cfg, name="tiny", resume=True,
                          log=None)
    assert s.resumed_from == 2 and s.epochs == 3
    hist = pq.read_table(old / names.RUN_HISTORY)
    assert hist.column("objective").to_pylist() == [names.OBJECTIVE_MSE] * 3
    assert hist.column("val_nll").to_pylist() == [None] * 3
