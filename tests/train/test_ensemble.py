"""Ensembles (``riotlog train --seeds N``): the members' mean in the recursion, with the
ensemble's own priors; their spread; honest; a killed ``train --seeds`` continues without
training a finished member again; what cannot make an ensemble is refused in one line."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from riotlog import atomic
from riotlog.app import cli, estimators
from riotlog.errors import EXIT_ERROR, RiotlogError
from riotlog.odometry import infer as odometry_infer
from riotlog.schemas import names
from riotlog.schemas.runinfo import EnsembleMember, RunInfo, ensemble_field
from riotlog.train import runs
from riotlog.train.data import NormStats
from riotlog.train.ensemble import Ensemble
from riotlog.train.estimator import RunEstimator
from riotlog.train.trainer import train_run
from tests.helpers.training import STRIDE, WINDOW, make_lake, tiny
from tests.helpers.honesty import corrupt_ground_truth_after_t0, estimated_poses

CFG = tiny("gru")


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    """A lake with the ensemble ``ens`` of 2 tiny GRUs (members ``ens-s1``, ``ens-s2``)."""
    lake = make_lake(tmp_path_factory.mktemp("ensemble"), n_seq=4)
    train_run(lake, "seq", "gru", config=CFG, name="ens", seeds=2, log=None)
    return lake


@pytest.fixture
def own_lake(lake, tmp_path):
    return Path(shutil.copytree(lake, tmp_path / "lake"))


def _log(lake: Path, k: int = 4) -> Path:
    return lake / "logs" / f"handheld-data1-{k}.mcap"


# -- the module ------------------------------------------------------------------------------------


class Fixed(nn.Module):
    """A stand-in member: ``pos[t] = t * v`` whatever the inputs; ``pos_var`` if given."""

    def __init__(self, v, var=None) -> None:
        super().__init__()
        self.v = torch.tensor(v, dtype=torch.float32)
        self.var = None if var is None else torch.tensor(var, dtype=torch.float32)

    def forward(self, imu, prior):
        t = torch.arange(imu.shape[1], dtype=torch.float32)[None, :, None]  # (1, T, 1)
        out = {"pos": (t * self.v).expand(imu.shape[0], -1, -1)}
        if self.var is not None:
            out["pos_var"] = self.var.expand(imu.shape[0], imu.shape[1], 3)
        return out


class Echo(nn.Module):
    """A stand-in member whose ``pos`` is its first three inputs plus the priors."""

    def forward(self, imu, prior):
        return {"pos": imu[..., :3] + prior}


def test_the_ensemble_is_its_members_mean_and_its_variance_their_spread_plus_their_own():
    a, b, c = Fixed([1.0, 0, 0]), Fixed([3.0, 2, 0], var=[0.5, 0.25, 0.0]), Fixed([2.0, 4, 1])
    ens = Ensemble([a, b, c])
    x, p = torch.zeros(2, 5, 9), torch.zeros(2, 5, 3)
    out = ens(x, p)
    t = torch.arange(5.0)[None, :, None]
    assert torch.allclose(out["pos"], t * torch.tensor([2.0, 2, 1 / 3]))
    members = torch.stack([m(x, p)["pos"] for m in (a, b, c)])
    spread = members.var(dim=0, unbiased=False)  # over the members, the mixture's
    own = torch.tensor([0.5, 0.25, 0.0])  # the mean over the members that have one: b alone
    assert torch.allclose(out["pos_var"], spread + own)
    assert torch.equal(out["member_pos"], members) and out["pos"].shape == (2, 5, 3)
    # no member with its own variance: the spread alone
    assert torch.allclose(Ensemble([a, c])(x, p)["pos_var"],
                          torch.stack([a(x, p)["pos"], c(x, p)["pos"]]).var(0, unbiased=False))


def test_each_member_sees_its_inputs_standardised_with_its_own_statistics():
    n0 = NormStats("imu9", tuple([0.5] * 9), tuple([2.0] * 9))
    n1 = NormStats("imu9", tuple([-1.0] * 9), tuple([0.25] * 9))
    raw = torch.randn(3, 4, 9, generator=torch.Generator().manual_seed(0)) * 3
    prior = torch.zeros(3, 4, 3)
    ens = Ensemble([Echo(), Echo()], [n0, n1])
    out = ens(n0.apply(raw), prior)["member_pos"]  # the inputs standardised as load_run says
    assert torch.allclose(out[0], n0.apply(raw)[..., :3], atol=1e-5)
    assert torch.allclose(out[1], n1.apply(raw)[..., :3], atol=1e-5)


# -- the recursion ---------------------------------------------------------------------------------


def _hand_recursion(members, x: np.ndarray, window: int, stride: int, passes: int) -> np.ndarray:
    """The recursion written out for one sequence (body frame): each window's priors from
    the estimate so far, each pass the members' mean shifted into the unknown priors, the new
    samples the window's anchor plus the mean. ``members``: (model, NormStats) pairs."""
    n = x.shape[0]
    est = np.zeros((n, 3))
    done = 1  # samples [0, done) estimated: the first pose
    starts = list(range(0, n - window + 1, stride))
    if starts[-1] + window < n:
        starts.append(n - window)
    with torch.no_grad():
        for a in starts:
            k = done - a
            prior = np.zeros((window, 3))
            prior[1:k] = est[a : a + k - 1] - est[a]
            prior[k:] = prior[k - 1]
            for _ in range(passes):
                outs = [m(norm.apply(torch.from_numpy(x[a : a + window]))[None].float(),
                          torch.from_numpy(prior[None]).float())["pos"][0].double().numpy()
                        for m, norm in members]
                mean = np.mean(outs, axis=0)  # (T, 3)
                prior[k:] = np.concatenate([np.zeros((1, 3)), mean[:-1]])[k:]
            est[a + k : a + window] = est[a] + mean[k:]
            done = a + window
    return est


def test_the_estimate_averages_the_members_window_by_window_with_the_ensembles_priors(lake):
    seq = odometry_infer.read_sequence(_log(lake))[0]
    est = RunEstimator(lake, "ens").estimate([seq])[0]
    members = [runs.load_run(lake, f"ens-s{i}")[0::2] for i in (1, 2)]
    x = seq.features(names.FEATURES_IMU9).astype(np.float64)
    hand = _hand_recursion(members, x, WINDOW, STRIDE, passes=3)
    np.testing.assert_allclose(est.pos - seq.pos0, hand, atol=2e-5)
    # not one member's recursion: both members count
    alone = [RunEstimator(lake, f"ens-s{i}").estimate([seq])[0].pos for i in (1, 2)]
    assert all(np.abs(a - est.pos).max() > 1e-3 for a in alone)


def test_the_members_spread_is_where_each_members_displacements_end_apart_from_the_mean():
    """Two members of constant velocity: the ensemble walks at their mean velocity, and each
    member's final offset is (n - 1) steps of its velocity's difference from the mean."""
    n, v1, v2 = 95, np.array([0.01, 0.0, 0.0]), np.array([0.03, 0.02, 0.0])
    info = RunInfo(version="e", model="gru", split="s", window=WINDOW, stride=STRIDE,
                   features=names.FEATURES_IMU9, ensemble=ensemble_field(
                       [EnsembleMember("e-s1", 0, "a"), EnsembleMember("e-s2", 1, "b")]))
    norm = NormStats("imu9", tuple([0.0] * 9), tuple([1.0] * 9))
    est = RunEstimator.of_model(Ensemble([Fixed(v1), Fixed(v2)]), norm, info, version="e")
    seq = _synthetic_sequence(n)
    (e,) = est.estimate([seq])
    mean = (v1 + v2) / 2
    np.testing.assert_allclose(e.pos - seq.pos0, np.arange(n)[:, None] * mean, atol=1e-4)
    spread = (n - 1) * np.linalg.norm(v1 - mean)
    assert e.info["member_spread_m"] == f"{spread:.3f}"
    assert est.info()["ensemble"] == "2 members: e-s1, e-s2"


def _synthetic_sequence(n: int):
    from riotlog.odometry.estimator import SequenceInput

    return SequenceInput(seq_id="x", log=Path("x.mcap"), t_ns=np.arange(n) * 10_000_000,
                         gyro=np.zeros((n, 3)), accel=np.tile([0, 0, 9.81], (n, 1)),
                         mag=np.tile([20.0, 0, -40], (n, 1)),
                         attitude=np.tile([1.0, 0, 0, 0], (n, 1)), pos0=np.array([1.0, 2.0, 0.0]),
                         quat0=np.array([1.0, 0, 0, 0]), window=WINDOW)


def test_the_estimate_is_unchanged_when_the_ground_truth_after_t0_is(own_lake):
    log = _log(own_lake, 2)
    estimators.infer("ens", own_lake, log_paths=[log], log=None)
    before = estimated_poses("ens", log)
    corrupt_ground_truth_after_t0(log, 11)
    estimators.infer("ens", own_lake, log_paths=[log], log=None)
    after = estimated_poses("ens", log)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))


def test_the_estimates_record_names_the_ensemble_its_members_and_their_spread(own_lake):
    from riotlog.lake import logs

    log = _log(own_lake)
    estimators.infer("ens", own_lake, log_paths=[log], log=None)
    (record,) = [m.metadata for m in logs.read_all(log).metadata
                 if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == "ens"]
    assert record["ensemble"] == "2 members: ens-s1, ens-s2"
    assert float(record["member_spread_m"]) > 0


# -- training --------------------------------------------------------------------------------------


def test_one_seed_is_the_plain_run(own_lake):
    s = train_run(own_lake, "seq", "gru", config=CFG, name="one", seeds=1, log=None)
    assert s.members == () and not runs.run_dir(own_lake, "one-s1").exists()
    assert (runs.run_dir(own_lake, "one") / names.RUN_BEST).is_file()
    assert not runs.read_info(own_lake, "one").members


def test_the_ensembles_record_lists_its_members_seeds_and_weights(lake):
    info = runs.read_info(lake, "ens")
    assert [(m.version, m.seed) for m in info.members] == [("ens-s1", CFG.train.seed),
                                                          ("ens-s2", CFG.train.seed + 1)]
    assert [m.sha256 for m in info.members] == [runs.weights_sha256(lake, f"ens-s{i}")
                                                for i in (1, 2)]
    assert sorted(p.name for p in runs.run_dir(lake, "ens").iterdir()) == [names.RUN_INFO]
    for i in (1, 2):
        member = runs.read_info(lake, f"ens-s{i}")
        assert member.config["train"]["seed"] == CFG.train.seed + i - 1
        assert (member.window, member.stride, member.norm) == (info.window, info.stride, info.norm)
    assert info.config["train"]["seed"] == CFG.train.seed


def test_runs_lists_the_ensemble_with_its_members(lake, capsys):
    assert cli.main(["runs", "--lake", str(lake)]) == 0
    out = capsys.readouterr().out
    assert "of 2: ens-s1, ens-s2" in out and out.count("member of ens") == 2
    assert out.index("of 2: ens-s1") < out.index("member of ens")


def _train_cli(lake: Path, config: Path, *extra: str, kill_at: int | None = None):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop(atomic.KILL_AT_ENV, None)
    if kill_at is not None:
        env[atomic.KILL_AT_ENV] = str(kill_at)
    return subprocess.run([sys.executable, "-m", "riotlog", "train", "--lake", str(lake),
                           "--split", "seq", "--model", "gru", "--config", str(config),
                           "--name", "k", "--seeds", "2", *extra], capture_output=True,
                          text=True, env=env, timeout=300)


def _stamp(lake: Path, version: str) -> dict[str, tuple[int, bytes]]:
    d = runs.run_dir(lake, version)
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(d.iterdir())}


def test_a_killed_train_seeds_continues_and_keeps_the_finished_member(own_lake, tmp_path):
    """Writes: 4 an epoch a member (2 epochs each: 1-8 member 1, 9-16 member 2), then the
    ensemble's folder (17). Killed in member 2's first epoch: no ensemble; run again (no
    --resume), member 1 is kept as it was, member 2 continues. Killed at the ensemble's
    rename: only its hidden temporary folder is left, and the next run puts it in place."""
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps(CFG.to_dict()))
    r = _train_cli(own_lake, config, kill_at=12)
    assert r.returncode == -9, r.stderr
    assert not runs.run_dir(own_lake, "k").exists()
    assert runs.read_pt(runs.run_dir(own_lake, "k-s2") / names.RUN_CHECKPOINT)["epoch"] == 1
    first = _stamp(own_lake, "k-s1")
    r = _train_cli(own_lake, config)
    assert r.returncode == 0, r.stderr
    assert "run k-s1: all 2 epochs done already, kept" in r.stdout
    assert _stamp(own_lake, "k-s1") == first  # not trained again, not even rewritten
    assert runs.read_pt(runs.run_dir(own_lake, "k-s2") / names.RUN_CHECKPOINT)["epoch"] == 2
    assert [m.version for m in runs.read_info(own_lake, "k").members] == ["k-s1", "k-s2"]
    runs.load_run(own_lake, "k")

    shutil.rmtree(runs.run_dir(own_lake, "k"))
    listed = [row["version"] for row in runs.list_runs(own_lake)]
    r = _train_cli(own_lake, config, kill_at=1)  # the members are done: the first write is the ensemble's
    assert r.returncode == -9, r.stderr
    assert not runs.run_dir(own_lake, "k").exists()
    assert list(runs.runs_dir(own_lake).glob(f".k{atomic.TMP_MARK}*"))
    assert [row["version"] for row in runs.list_runs(own_lake)] == listed  # not the hidden one
    r = _train_cli(own_lake, config)
    assert r.returncode == 0, r.stderr
    assert not list(runs.runs_dir(own_lake).glob(f".k{atomic.TMP_MARK}*"))
    assert runs.read_info(own_lake, "k").members


# -- refusals --------------------------------------------------------------------------------------


def test_a_member_trained_again_is_noticed_and_training_again_records_it(own_lake):
    best = runs.run_dir(own_lake, "ens-s2") / names.RUN_BEST
    best.write_bytes((runs.run_dir(own_lake, "ens-s1") / names.RUN_BEST).read_bytes())
    with pytest.raises(RiotlogError, match=r"^ensemble ens: member ens-s2 was trained again since "
                                           r"the ensemble was made .*--seeds 2 --name ens again$"):
        runs.load_run(own_lake, "ens")
    train_run(own_lake, "seq", "gru", config=CFG, name="ens", seeds=2, log=None)
    model, _, _ = runs.load_run(own_lake, "ens")
    assert len(model) == 2


def test_a_missing_member_is_refused(own_lake):
    shutil.rmtree(runs.run_dir(own_lake, "ens-s1"))
    with pytest.raises(RiotlogError, match="^ensemble ens: member run ens-s1 is missing"):
        RunEstimator(own_lake, "ens")


@pytest.mark.parametrize(("key", "value"), [("window", 40), ("stride", 5), ("features", "imu6"),
                                            ("input_frame", "level"),
                                            ("magnetic_field", {"field_ut": "1,2"})])
def test_a_member_that_sees_other_windows_is_refused_naming_it(own_lake, key, value):
    path = runs.run_dir(own_lake, "ens-s2") / names.RUN_INFO
    data = json.loads(path.read_text())
    data[key] = value
    path.write_text(json.dumps(data))
    with pytest.raises(RiotlogError) as err:
        runs.load_run(own_lake, "ens")
    assert str(err.value).startswith(f"ensemble ens: member ens-s2 has {key} ")
    assert "\n" not in str(err.value)


def test_what_cannot_be_an_ensemble_is_refused_in_one_line(own_lake, capsys):
    with pytest.raises(RiotlogError, match="^run ens is an ensemble of 2 .*--seeds 2"):
        train_run(own_lake, "seq", "gru", config=CFG, name="ens", log=None)
    with pytest.raises(RiotlogError, match="^run ens is an ensemble of 2"):
        train_run(own_lake, "seq", "gru", config=CFG, name="ens", resume=True, log=None)
    with pytest.raises(RiotlogError, match="^ensemble ens has 2 members, not 3"):
        train_run(own_lake, "seq", "gru", config=CFG, name="ens", seeds=3, log=None)
    with pytest.raises(RiotlogError, match="^seeds: expected a whole number"):
        train_run(own_lake, "seq", "gru", config=CFG, name="x", seeds=0, log=None)
    train_run(own_lake, "seq", "gru", config=CFG, name="single", log=None)
    with pytest.raises(RiotlogError, match="^run single exists and is a single run"):
        train_run(own_lake, "seq", "gru", config=CFG, name="single", seeds=2, log=None)
    other = dataclasses.replace(CFG, train=dataclasses.replace(CFG.train, lr=CFG.train.lr * 2))
    with pytest.raises(RiotlogError, match=r"member run ens-s1 exists with another config: "
                                           r"train.lr is"):
        train_run(own_lake, "seq", "gru", config=other, name="ens", seeds=2, log=None)
    with pytest.raises(RiotlogError, match="^no ensemble fresh to resume"):
        train_run(own_lake, "seq", "gru", name="fresh", seeds=2, resume=True, log=None)
    # through the CLI: one line, the status of work it could not do
    assert cli.main(["train", "--lake", str(own_lake), "--split", "seq", "--model", "gru",
                     "--name", "ens", "--seeds", "3"]) == EXIT_ERROR
    err = capsys.readouterr().err
    assert err.startswith("riotlog: error: ensemble ens has 2 members, not 3") and err.count("\n") == 1


def test_with_resume_the_members_take_more_epochs(own_lake):
    more = dataclasses.replace(CFG, train=dataclasses.replace(CFG.train, epochs_cycle2=2))
    s = train_run(own_lake, "seq", "gru", config=more, name="ens", seeds=2, resume=True, log=None)
    assert [m.epochs for m in s.members] == [3, 3] and [m.resumed_from for m in s.members] == [2, 2]
    assert runs.read_info(own_lake, "ens").epochs == 3
    runs.load_run(own_lake, "ens")


def test_runs_of_the_same_config_and_seeds_copied_in_are_members_not_trained_again(own_lake):
    """The ensemble of 3 over two runs of its first seeds (the members of another ensemble,
    copied): only the third member is trained."""
    for i in (1, 2):
        shutil.copytree(runs.run_dir(own_lake, f"ens-s{i}"), runs.run_dir(own_lake, f"big-s{i}"))
    stamps = {i: _stamp(own_lake, f"big-s{i}") for i in (1, 2)}
    s = train_run(own_lake, "seq", "gru", config=CFG, name="big", seeds=3, log=None)
    assert [m.resumed_from for m in s.members] == [2, 2, 0]
    assert all(_stamp(own_lake, f"big-s{i}") == stamps[i] for i in (1, 2))
    assert len(runs.load_run(own_lake, "big")[0]) == 3
