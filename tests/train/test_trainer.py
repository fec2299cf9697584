"""riotlog.train.trainer and riotlog.train.runs: the run folder, determinism, resume, the
ARIOT schedule, a loss that goes down, and the one-line errors that write nothing."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
from riotlog.ingest import synth
from riotlog.ingest.pipeline import ingest
from riotlog.schemas import names
from riotlog.train import runs
from riotlog.train.config import RunConfig, builtin_config
from riotlog.train.data import NormStats, read_windows
from riotlog.train.models import build_model
from riotlog.train.config import schedule
from riotlog.train.steps import STAGE_POSITION, trainable
from riotlog.train.trainer import train_run

from riotlog.lake import splits
from riotlog.errors import RiotlogError
from tests.helpers.kills import count_writes
from tests.helpers.raw import write_pair
from tests.helpers.training import STRIDE, WINDOW, make_lake, tiny

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_lake(tmp_path_factory.mktemp("trainer"))


def weights(lake: Path, version: str, which: str = names.RUN_CHECKPOINT) -> dict[str, torch.Tensor]:
    ckpt = torch.load(runs.run_dir(lake, version) / which, weights_only=True)
    return ckpt["model"]


def assert_same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for k, v in a.items():
        assert torch.equal(v, b[k]), k


# -- the run folder ----------------------------------------------------------------------------


def test_run_folder_layout_and_loading_back(lake: Path) -> None:
    lines: list[str] = []
    s = train_run(lake, "seq", "riot", config=tiny(), name="layout", log=lines.append)
    d = runs.run_dir(lake, "layout")
    assert s.run_dir == d and s.epochs == 2 == s.epochs_planned and s.resumed_from == 0
    assert sorted(p.name for p in d.iterdir()) == sorted(
        [names.RUN_BEST, names.RUN_CHECKPOINT, names.RUN_HISTORY, names.RUN_INFO])
    assert len(lines) == 2 and lines[0].startswith("epoch 1/2 cycle 1") and lines[1].startswith("epoch 2/2 cycle 2")

    ckpt = torch.load(d / names.RUN_CHECKPOINT, weights_only=True)  # plain data only
    for key in ("model_args", "config", "model", "optimizer", "step", "epoch", "cycle", "best_val_loss",
                "norm", "rng", "history"):
        assert key in ckpt, key
    assert ckpt["epoch"] == 2 and ckpt["cycle"] == 2 and ckpt["stage"] == STAGE_POSITION
    assert RunConfig.from_dict(ckpt["config"]) == tiny()
    assert ckpt["best_val_loss"] == s.best_val_loss == min(r["val_loss"] for r in s.history)
    assert ckpt["step"] == sum(1 for _ in range(2)) * (-(-s.n_train // 32))
    torch.load(d / names.RUN_BEST, weights_only=True)

    info = json.loads((d / names.RUN_INFO).read_text())
    meta = splits.load_split(lake, "seq")[1]
    assert info["version"] == "layout" and info["model"] == "riot" and info["split"] == "seq"
    assert info["split_sql_sha256"] == meta["sql_sha256"] and info["table_hashes"]
    assert info["config"] == tiny().to_dict() and info["epochs"] == 2 and info["created"]
    assert info["code_version"] and "git_commit" in info and info["best_val_loss"] == s.best_val_loss

    hist = pq.read_table(d / names.RUN_HISTORY)
    assert hist.schema.equals(runs.HISTORY_SCHEMA)
    assert hist.column("epoch").to_pylist() == [1, 2] and hist.column("cycle").to_pylist() == [1, 2]
    for col in ("train_loss", "val_loss", "seconds"):
        assert all(v is not None and v >= 0 for v in hist.column(col).to_pylist())

    labels = splits.load_split(lake, "seq")[0]
    train = read_windows(lake, labels, names.SPLIT_TRAIN)
    assert NormStats.from_dict(ckpt["norm"]) == NormStats.from_windows(train)

    model, info2, norm = runs.load_run(lake, "layout")
    assert not model.training and info2.to_dict() == info and norm == NormStats.from_windows(train)
    assert [r["version"] for r in runs.list_runs(lake) if r["version"] == "layout"] == ["layout"]
    row = next(r for r in runs.list_runs(lake) if r["version"] == "layout")
    assert row["model"] == "riot" and row["split"] == "seq" and row["epochs"] == 2


def test_same_seed_same_weights(lake: Path) -> None:
    train_run(lake, "seq", "riot", config=tiny(), name="det-a", log=None)
    train_run(lake, "seq", "riot", config=tiny(), name="det-b", log=None)
    assert_same_weights(weights(lake, "det-a"), weights(lake, "det-b"))
    init = build_model(tiny().model).state_dict()
    assert any(not torch.equal(init[k], v) for k, v in weights(lake, "det-a").items())
    other = dataclasses.replace(tiny(), train=dataclasses.replace(tiny().train, seed=1))
    train_run(lake, "seq", "riot", config=other, name="det-c", log=None)
    assert any(not torch.equal(weights(lake, "det-a")[k], v) for k, v in weights(lake, "det-c").items())


def test_resume_gives_the_weights_of_a_straight_run(lake: Path) -> None:
    train_run(lake, "seq", "gru", config=tiny("gru", epochs_cycle2=2), name="straight", log=None)
    train_run(lake, "seq", "gru", config=tiny("gru", epochs_cycle2=1), name="resumed", log=None)
    s = train_run(lake, "seq", "gru", config=tiny("gru", epochs_cycle2=2), name="resumed", resume=True, log=None)
    assert s.resumed_from == 2 and s.epochs == 3
    assert_same_weights(weights(lake, "straight"), weights(lake, "resumed"))
    hist = pq.read_table(runs.run_dir(lake, "resumed") / names.RUN_HISTORY)
    assert hist.column("epoch").to_pylist() == [1, 2, 3] and hist.column("cycle").to_pylist() == [1, 2, 2]
    straight = pq.read_table(runs.run_dir(lake, "straight") / names.RUN_HISTORY)
    assert hist.column("val_loss").to_pylist() == straight.column("val_loss").to_pylist()
    # resuming a finished run with its own config does nothing
    again = train_run(lake, "seq", "gru", name="resumed", resume=True, log=None)
    assert again.epochs == 3 and again.resumed_from == 3


def test_ariot_trains_its_attitude_first_then_freezes_it(lake: Path) -> None:
    cfg = tiny("ariot", epochs_attitude=1, epochs_cycle1=1, epochs_cycle2=0)
    assert schedule(cfg) == [0, 1]
    s = train_run(lake, "seq", "ariot", config=cfg, name="ariot", log=None)
    assert [r["cycle"] for r in s.history] == [0, 1]
    assert s.history[0]["val_loss_true_prior"] is None and s.best_epoch == 2  # the attitude epoch is never "best"
    after_cycle1 = weights(lake, "ariot")
    init = build_model(cfg.model).state_dict()
    att = [k for k in init if k.startswith("attitude.")]
    assert any(not torch.equal(init[k], after_cycle1[k]) for k in att)
    more = tiny("ariot", epochs_attitude=1, epochs_cycle1=1, epochs_cycle2=1)
    train_run(lake, "seq", "ariot", config=more, name="ariot", resume=True, log=None)
    after_cycle2 = weights(lake, "ariot")
    for k in after_cycle1:
        same = torch.equal(after_cycle1[k], after_cycle2[k])
        assert same == k.startswith("attitude."), k  # frozen attitude, trained position network
    model = build_model(cfg.model)
    trainable(model, STAGE_POSITION, frozen_attitude=True)
    assert not any(p.requires_grad for p in model.attitude.parameters())  # type: ignore[union-attr]


# -- learning on the physically simulated dataset ----------------------------------------------------


def test_training_lowers_the_loss_on_synthetic_walks(tmp_path: Path) -> None:
    root, lake = tmp_path / "oxiod", tmp_path / "lake"
    synth.synthesize(root, seed=0, sequences=4, minutes=1)
    ingest(root, lake, window=WINDOW, stride=STRIDE)
    splits.make_split(lake, "seq", builtin="by-sequence")
    s = train_run(lake, "seq", "riot", config=tiny(epochs_cycle1=3, epochs_cycle2=0, batch_size=64), log=None)
    losses = [r["train_loss"] for r in s.history]
    assert losses[-1] < losses[0], losses
    assert all(torch.isfinite(v).all() for v in weights(lake, "riot-seq").values())


# -- errors: one line, nothing written ------------------------------------------------------------


def no_run(lake: Path, version: str) -> bool:
    return not runs.run_dir(lake, version).exists()


def test_missing_lake_or_split(tmp_path: Path, lake: Path) -> None:
    with pytest.raises(RiotlogError, match="no such lake") as e:
        train_run(tmp_path / "nowhere", "seq", "riot", config=tiny(), log=None)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "nowhere").exists()
    with pytest.raises(RiotlogError, match="no split nosuch") as e:
        train_run(lake, "nosuch", "riot", config=tiny(), log=None)
    assert "\n" not in str(e.value)
    assert no_run(lake, "riot-nosuch")


def test_changed_tables_are_refused(tmp_path: Path) -> None:
    lake = make_lake(tmp_path)
    write_pair(tmp_path / "tree", "handheld/data1", 2, n=400, seed=99)  # new data for one sequence
    ingest(tmp_path / "tree", lake, window=WINDOW, stride=STRIDE)
    with pytest.raises(RiotlogError, match="changed since split seq was made") as e:
        train_run(lake, "seq", "riot", config=tiny(), log=None)
    assert "\n" not in str(e.value) and not runs.runs_dir(lake).exists()


def test_existing_run_and_bad_resumes(lake: Path) -> None:
    train_run(lake, "seq", "riot", config=tiny(epochs_cycle2=0), name="taken", log=None)
    before = (runs.run_dir(lake, "taken") / names.RUN_CHECKPOINT).read_bytes()
    with pytest.raises(RiotlogError, match="run taken exists .*use --resume or another --name") as e:
        train_run(lake, "seq", "riot", config=tiny(), name="taken", log=None)
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="is a 'riot' model, not 'gru'") as e:
        train_run(lake, "seq", "gru", config=tiny("gru"), name="taken", resume=True, log=None)
    assert "\n" not in str(e.value)
    bad_lr = dataclasses.replace(tiny(), train=dataclasses.replace(tiny().train, lr=0.5))
    with pytest.raises(RiotlogError, match="train.lr is 0.5") as e:
        train_run(lake, "seq", "riot", config=bad_lr, name="taken", resume=True, log=None)
    assert "\n" not in str(e.value)
    wider = dataclasses.replace(tiny(), model=dataclasses.replace(tiny().model, d_model=32))
    with pytest.raises(RiotlogError, match="model.d_model is 32") as e:
        train_run(lake, "seq", "riot", config=wider, name="taken", resume=True, log=None)
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="no run fresh to resume") as e:
        train_run(lake, "seq", "riot", config=tiny(), name="fresh", resume=True, log=None)
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="a config for model 'gru', not 'riot'") as e:
        train_run(lake, "seq", "riot", config=tiny("gru"), name="kinds", log=None)
    assert "\n" not in str(e.value)
    assert (runs.run_dir(lake, "taken") / names.RUN_CHECKPOINT).read_bytes() == before
    assert no_run(lake, "fresh") and no_run(lake, "kinds")


def test_empty_val_part_and_mismatched_window(lake: Path) -> None:
    splits.make_split(lake, "all-train", sql="SELECT seq_id, 'train' AS split FROM sequences")
    with pytest.raises(RiotlogError, match="no window is labelled 'val'") as e:
        train_run(lake, "all-train", "riot", config=tiny(), log=None)
    assert "\n" not in str(e.value)
    assert no_run(lake, "riot-all-train")
    long = dataclasses.replace(tiny(), model=dataclasses.replace(tiny().model, window=100))
    with pytest.raises(RiotlogError, match="windows of split seq are 20 samples long") as e:
        train_run(lake, "seq", "riot", config=long, name="long", log=None)
    assert "\n" not in str(e.value)
    assert no_run(lake, "long")


def test_a_copied_checkpoint_of_another_kind_is_refused(lake: Path, tmp_path: Path) -> None:
    train_run(lake, "seq", "gru", config=tiny("gru", epochs_cycle2=0), name="gru-src", log=None)
    shutil.copytree(runs.run_dir(lake, "gru-src"), runs.run_dir(lake, "looks-riot"))
    with pytest.raises(RiotlogError, match="is a 'gru' model, not 'riot'") as e:
        train_run(lake, "seq", "riot", name="looks-riot", resume=True, log=None)
    assert "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="no run 'nothing-here'") as e:
        runs.load_run(lake, "nothing-here")
    assert "\n" not in str(e.value)


def test_level_frame_with_augmentation_and_prior_dropout_is_deterministic(lake: Path) -> None:
    """The level frame, a random yaw, a gyro bias and dropped priors: the same seed gives the
    same weights (the augmentation draws from the run's seed), another seed others, and the
    run folder says its frame."""
    opts = {"input_frame": "level", "features": "imu6", "augment_yaw": True,
            "augment_gyro_bias_dps": 1.0, "augment_lag_samples": 2, "prior_dropout": 0.5}
    cfg = tiny("gru", **opts)
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, n_features=6))
    train_run(lake, "seq", "gru", config=cfg, name="lvl-a", log=None)
    train_run(lake, "seq", "gru", config=cfg, name="lvl-b", log=None)
    assert_same_weights(weights(lake, "lvl-a"), weights(lake, "lvl-b"))
    plain = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, prior_dropout=0.0))
    train_run(lake, "seq", "gru", config=plain, name="lvl-c", log=None)
    assert any(not torch.equal(weights(lake, "lvl-a")[k], v) for k, v in weights(lake, "lvl-c").items())
    info = json.loads((runs.run_dir(lake, "lvl-a") / names.RUN_INFO).read_text())
    assert info["input_frame"] == "level" and info["features"] == "imu6"


@pytest.mark.parametrize(("key", "value", "message"), [
    ("input_frame", "world", "expected body, level or walk"),
    ("prior_dropout", 1.5, "expected a share in"),
    ("augment_yaw", True, "level and walk frames only"),
    ("features", "imu12", r"expected imu9, imu6, imu9\+att or imu6\+walk"),
    ("augment_lag_samples", -1, "expected an integer >= 0"),
    ("augment_hard_iron_ut", -2.0, "expected >= 0"),
])
def test_bad_frame_options_are_one_line_errors(key: str, value, message: str) -> None:
    cfg = builtin_config("riot-small-body").to_dict()
    cfg["train"][key] = value
    with pytest.raises(RiotlogError, match=message) as e:
        RunConfig.from_dict(cfg)
    assert key in str(e.value) and "\n" not in str(e.value)


def test_hard_iron_needs_the_magnetometer() -> None:
    cfg = builtin_config("riot-small").to_dict()  # imu6
    cfg["train"]["augment_hard_iron_ut"] = 5.0
    with pytest.raises(RiotlogError, match="no magnetometer"):
        RunConfig.from_dict(cfg)
    body = builtin_config("riot-small-body").to_dict()  # imu9
    body["train"]["augment_hard_iron_ut"] = 5.0
    assert RunConfig.from_dict(body).train.augment_hard_iron_ut == 5.0


# -- killed runs ---------------------------------------------------------------------------------


def test_a_run_killed_at_any_write_resumes_to_the_weights_of_a_straight_run(
        lake: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``riotlog train`` killed (SIGKILL) at a write, each kill a run of its own: what the run
    folder shows loads, and ``--resume`` ends with a straight run's weights and history. The
    writes are counted on the straight run (4 an epoch: best, checkpoint, history, run.json;
    3 epochs); the kill points are every third write with the first and the last (1, 4, 7,
    10, 12 of 12: each file once, each epoch), a process with torch to start for each. Then
    a chain: killed at its first write, then, resumed, at a write of its second epoch."""
    import os
    import subprocess
    import sys

    from riotlog import atomic

    cfg = tiny("gru", epochs_cycle2=2)
    n_writes = count_writes(monkeypatch, lambda: train_run(
        lake, "seq", "gru", config=cfg, name="kill-straight", log=None))
    epochs = cfg.train.epochs_cycle1 + cfg.train.epochs_cycle2
    assert n_writes == 4 * epochs
    straight = weights(lake, "kill-straight")
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps(cfg.to_dict()))

    def train(name: str, *extra: str, kill_at: int | None = None) -> subprocess.CompletedProcess:
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        if kill_at is not None:
            env[atomic.KILL_AT_ENV] = str(kill_at)
        return subprocess.run([sys.executable, "-m", "riotlog", "train", "--lake", str(lake),
                               "--split", "seq", "--model", "gru", "--config", str(config),
                               "--name", name, *extra], capture_output=True, text=True,
                              env=env, timeout=300)

    def visible_files_load(rdir: Path) -> None:
        for p in rdir.iterdir():
            if atomic.TMP_MARK in p.name:
                continue
            if p.suffix == ".pt":
                runs.read_pt(p)
            elif p.suffix == ".parquet":
                pq.read_table(p)
            else:
                json.loads(p.read_text())

    def resumes_to_the_straight_run(name: str) -> None:
        rdir = runs.run_dir(lake, name)
        ckpt = rdir / names.RUN_CHECKPOINT
        done = runs.read_pt(ckpt)["epoch"] if ckpt.exists() else 0
        saved = (rdir / names.RUN_INFO).exists()  # its own config once run.json is in place
        s = train_run(lake, "seq", "gru", config=None if saved else cfg, name=name, resume=True,
                      log=None)
        assert s.resumed_from == done and s.epochs == epochs, name
        assert_same_weights(straight, weights(lake, name))
        hist = pq.read_table(rdir / names.RUN_HISTORY)
        assert hist.column("epoch").to_pylist() == list(range(1, epochs + 1))
        assert not list(rdir.glob(f"*{atomic.TMP_MARK}*"))

    points = sorted({*range(1, n_writes + 1, 3), n_writes})
    assert points == [1, 4, 7, 10, 12]
    for at in points:
        name = f"killed-{at}"
        r = train(name, kill_at=at)
        assert r.returncode == -9, (at, r.stderr)
        rdir = runs.run_dir(lake, name)
        visible_files_load(rdir)
        if at <= 2:  # best.pt, then checkpoint.pt: none in place before the second write
            assert not (rdir / names.RUN_CHECKPOINT).exists(), at
        else:
            assert 1 <= runs.read_pt(rdir / names.RUN_CHECKPOINT)["epoch"] <= (at - 1) // 4 + 1
        resumes_to_the_straight_run(name)

    rdir = runs.run_dir(lake, "killed")
    r = train("killed", kill_at=1)  # before anything is in place: a folder with no checkpoint
    assert r.returncode == -9, r.stderr
    visible_files_load(rdir)
    assert not (rdir / names.RUN_CHECKPOINT).exists()
    r = train("killed", "--resume", kill_at=6)  # epoch 1 written (4 files), killed within epoch 2
    assert r.returncode == -9, r.stderr
    assert "stopped before its first checkpoint" in r.stdout
    visible_files_load(rdir)
    assert 1 <= runs.read_pt(rdir / names.RUN_CHECKPOINT)["epoch"] < 3
    resumes_to_the_straight_run("killed")


# -- the covariance head: the MSE warm-up, then the NLL -------------------------------------------


def cov_config(kind: str = "riot", nll_after: int = 1, **train: float) -> RunConfig:
    """tiny() with a covariance head, no dropout (so that a model with the head draws the
    random numbers of one without it once built), ``nll_after`` epochs of the MSE first."""
    cfg = tiny(kind, **train)
    model = dataclasses.replace(cfg.model, covariance=True, dropout=0.0)
    return RunConfig(model, dataclasses.replace(cfg.train, nll_after_epochs=nll_after))


def test_the_nll_takes_over_after_the_warm_up_and_best_is_chosen_among_its_epochs(
        lake: Path) -> None:
    cfg = cov_config(epochs_cycle1=2, epochs_cycle2=1, nll_after=1)
    plain = RunConfig(dataclasses.replace(cfg.model, covariance=False),
                      dataclasses.replace(cfg.train, nll_after_epochs=0, epochs_cycle1=1,
                                          epochs_cycle2=0))
    lines: list[str] = []
    s = train_run(lake, "seq", "riot", config=cfg, name="cov-straight", log=lines.append)
    hist = pq.read_table(runs.run_dir(lake, "cov-straight") / names.RUN_HISTORY)
    assert hist.schema.equals(runs.HISTORY_SCHEMA)
    assert hist.column("objective").to_pylist() == [names.OBJECTIVE_MSE, names.OBJECTIVE_NLL,
                                                    names.OBJECTIVE_NLL]
    assert hist.column("cycle").to_pylist() == [1, 1, 2]
    val_nll = hist.column("val_nll").to_pylist()
    assert all(v is not None and v == v for v in val_nll)  # reported in every position epoch
    assert "train nll" not in lines[0] and "train nll" in lines[1] and "val nll" in lines[0]
    # best.pt: the lowest position MSE among the NLL epochs (the warm-up's head is untrained)
    val = hist.column("val_loss").to_pylist()
    assert s.best_epoch in (2, 3) and s.best_val_loss == min(val[1:])
    assert runs.read_pt(runs.run_dir(lake, "cov-straight") / names.RUN_BEST)["epoch"] == s.best_epoch

    # the warm-up is the MSE exactly: stopped after epoch 1, the run's weights are those of
    # the same run without a head, and its head is as it was built
    class Stop(Exception):
        pass

    steps_per_epoch = s.history[0]["steps"]

    def stop_in_epoch_2(done: int, total: int) -> None:
        if done > steps_per_epoch:
            raise Stop

    with pytest.raises(Stop):
        train_run(lake, "seq", "riot", config=cfg, name="cov", progress=stop_in_epoch_2, log=None)
    warm = weights(lake, "cov")
    assert runs.read_pt(runs.run_dir(lake, "cov") / names.RUN_CHECKPOINT)["epoch"] == 1
    p = train_run(lake, "seq", "riot", config=plain, name="cov-plain", log=None)
    assert p.history[0]["objective"] == names.OBJECTIVE_MSE and p.history[0]["val_nll"] is None
    mse_only = weights(lake, "cov-plain")
    torch.manual_seed(cfg.train.seed)
    init = build_model(cfg.model).state_dict()
    head = [k for k in warm if k.startswith("var_head.")]
    assert head and set(warm) - set(head) == set(mse_only)
    for k in mse_only:
        assert torch.equal(warm[k], mse_only[k]), k
    for k in head:
        assert torch.equal(warm[k], init[k]), k
    # resumed, the NLL epochs train the head, and the run ends where the straight one did
    r = train_run(lake, "seq", "riot", config=cfg, name="cov", resume=True, log=None)
    assert r.resumed_from == 1
    assert_same_weights(weights(lake, "cov"), weights(lake, "cov-straight"))
    assert all(not torch.equal(weights(lake, "cov")[k], init[k]) for k in head)


@pytest.mark.parametrize(("covariance", "nll_after", "message"), [
    (False, 1, "needs a covariance head"),
    (True, 2, "fewer than the 2 position epochs"),
])
def test_a_warm_up_the_config_cannot_end_is_refused(covariance: bool, nll_after: int,
                                                    message: str) -> None:
    body = tiny().to_dict()
    body["model"]["covariance"] = covariance
    body["train"]["nll_after_epochs"] = nll_after
    with pytest.raises(RiotlogError, match=f"key 'train.nll_after_epochs': .*{message}"):
        RunConfig.from_dict(body, source="x.json")
    body["train"]["nll_after_epochs"] = 0
    assert RunConfig.from_dict(body).train.nll_after_epochs == 0


def test_a_warm_up_epoch_is_never_best_however_low_its_loss(lake: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Epoch 1 (the MSE warm-up) made to report the lowest val_loss of all: best.pt is still
    an NLL epoch's, with a trained head."""
    from riotlog.train import trainer

    real = trainer.evaluate
    calls: list[int] = []

    def first_looks_best(model, loader, norm, cycle):
        total, true, nll, n = real(model, loader, norm, cycle)
        calls.append(1)
        return (total * 1e-3 if len(calls) == 1 else total), true, nll, n

    monkeypatch.setattr(trainer, "evaluate", first_looks_best)
    s = train_run(lake, "seq", "riot", config=cov_config(epochs_cycle1=1, epochs_cycle2=1),
                  name="cov-best", log=None)
    assert s.history[0]["val_loss"] < s.history[1]["val_loss"]
    assert s.best_epoch == 2 and s.best_val_loss == s.history[1]["val_loss"]
