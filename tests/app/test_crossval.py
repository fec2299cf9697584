"""``riotlog crossval``: folds that partition the sequences, each sequence estimated by the
model of the fold that held it out, pooled figures that are the per-sequence figures'
weighted means, a crossval killed after its first fold that continues without retraining
it, and bad input in one line."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from riotlog import atomic
from riotlog.app import crossval, estimators
from riotlog.app.cli import main
from riotlog.errors import RiotlogError
from riotlog.eval import evaluate
from riotlog.ingest import pipeline, synth
from riotlog.lake import logs, splits, tables
from riotlog.schemas import names
from riotlog.train import runs, trainer
from tests.helpers.training import STRIDE, WINDOW, tiny

K = 3  #: folds: 6 sequences (4 in the Vicon room, 2 Tango walks), 2 a fold
NAME = "tiny"  #: the config file's stem, so the crossval's name
BASELINES = (names.VERSION_STATIONARY, names.VERSION_PDR)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic lake in windows of 20: 4 Vicon sequences of 4 placements and 2 Tango
    walks, 15 s each, and a tiny config (one epoch) in ``tiny.json`` beside it."""
    d = tmp_path_factory.mktemp("cv")
    synth.synthesize(d / "src", seed=0, sequences=4, minutes=0.25, large_scale=2)
    pipeline.ingest(d / "src" / synth.OXIOD_ROOT, d / "lake", window=WINDOW, stride=STRIDE)
    (d / f"{NAME}.json").write_text(json.dumps(tiny("riot", epochs_cycle2=0).to_dict()))
    return d


def _copy(base: Path, to: Path, lake: str = "lake") -> Path:
    shutil.copytree(base / lake, to / "lake", symlinks=True)
    return to / "lake"


@pytest.fixture(scope="module")
def done(base: Path, one_thread_module) -> dict:
    """A whole crossval on a copy of the lake (``done-lake``), in-process, its atomic writes
    counted: ``writes_before_fold2`` is the count when fold 2 started."""
    lake = base / "done-lake"
    shutil.copytree(base / "lake", lake)
    lines: list[str] = []
    count = [0]
    at_fold2: list[int] = []

    def log(line: str) -> None:
        if line.startswith(f"fold 2/{K}:") and not at_fold2:
            at_fold2.append(count[0])
        lines.append(line)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(atomic, "_maybe_killed", lambda: count.__setitem__(0, count[0] + 1))
        result = crossval.crossval(lake, folds=K, model="riot", config=str(base / f"{NAME}.json"),
                                   plots=False, log=log)
    return {"lake": lake, "result": result, "lines": lines, "writes_before_fold2": at_fold2[0]}


@pytest.fixture(scope="module")
def one_thread_module():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _fold_tests(lake: Path, folds: int = K) -> dict[int, set[str]]:
    out = {}
    for i in range(1, folds + 1):
        table, _ = splits.load_split(lake, f"{NAME}-fold{i}")
        out[i] = {s for s, lab in zip(table["seq_id"].to_pylist(), table["split"].to_pylist())
                  if lab == names.SPLIT_TEST}
    return out


def test_folds_partition_the_sequences_and_each_is_estimated_by_its_own_fold(done):
    lake, result = done["lake"], done["result"]
    ids = set(tables.read_sequences(lake)["seq_id"].to_pylist())
    tests = _fold_tests(lake)
    assert all(tests.values())
    assert set().union(*tests.values()) == ids
    assert sum(len(t) for t in tests.values()) == len(ids)  # no sequence in two folds
    for i, test in tests.items():
        table, meta = splits.load_split(lake, f"{NAME}-fold{i}")
        assert meta["builtin"] == "kfold" and meta["params"] == {"folds": str(K), "fold": str(i),
                                                                 "seed": "0"}
        trained_on = {s for s, lab in zip(table["seq_id"].to_pylist(), table["split"].to_pylist())
                      if lab in (names.SPLIT_TRAIN, names.SPLIT_VAL)}
        assert not trained_on & test, i
        assert trained_on == ids - test
        assert runs.read_info(lake, f"{NAME}-fold{i}").split == f"{NAME}-fold{i}"
    fold_of = {s: i for i, t in tests.items() for s in t}
    pooled = pq.read_table(result.paths["pooled"]).to_pylist()
    assert {(r["seq_id"], r["version"]) for r in pooled} == {
        (s, v) for s in ids for v in (*BASELINES, NAME)}
    for r in pooled:
        want = f"{NAME}-fold{fold_of[r['seq_id']]}" if r["version"] == NAME else r["version"]
        assert r["estimated_by"] == want and r["fold"] == fold_of[r["seq_id"]], r
    for s in ids:  # a fold's model estimated its own test sequences, and no other
        log = lake / names.LAKE_LOGS / f"{s}{names.LOG_SUFFIX}"
        models = [v for v in logs.log_versions(log) if v.startswith(f"{NAME}-fold")]
        assert models == [f"{NAME}-fold{fold_of[s]}"], s
    md = result.report.read_text()
    for s in ids:
        row = next(line for line in md.splitlines() if line.startswith(f"| {s} |"))
        assert f"| {fold_of[s]} | `{NAME}-fold{fold_of[s]}` |" in row, row


def _weighted(rows: list[dict], field: str) -> float:
    num = den = 0.0
    for r in rows:
        if not math.isnan(r[field]) and r["n_samples"] > 0:
            num += r[field] * r["n_samples"]
            den += r["n_samples"]
    return num / den if den else math.nan


def test_the_pooled_and_fold_figures_are_the_weighted_means_of_the_sequences(done):
    lake, result = done["lake"], done["result"]
    pooled = pq.read_table(result.paths["pooled"]).to_pylist()
    weighted = pq.read_table(result.paths["weighted"]).to_pylist()
    scopes = {"pooled": {r["seq_id"] for r in pooled}}
    for r in pooled:
        scopes.setdefault(f"fold{r['fold']}", set()).add(r["seq_id"])
    source = {r["seq_id"]: r["gt_source"] for r in pooled}
    seen = set()
    for w in weighted:
        ids = {s for s in scopes[w["scope"]] if w["gt_source"] in ("all", source[s])}
        rows = [r for r in pooled if r["version"] == w["version"] and r["seq_id"] in ids]
        still = [r for r in pooled if r["version"] == names.VERSION_STATIONARY and r["seq_id"] in ids]
        assert w["n_sequences"] == len(ids) == len(rows)
        for f in ("ate_m", "rte_m", "drift", "heading_median_deg"):
            assert w[f] == pytest.approx(_weighted(rows, f), rel=1e-12, nan_ok=True), (w, f)
        assert w["ate_ratio"] == pytest.approx(_weighted(rows, "ate_m") / _weighted(still, "ate_m"),
                                               rel=1e-12)
        assert w["rte_ratio"] == pytest.approx(_weighted(rows, "rte_m") / _weighted(still, "rte_m"),
                                               rel=1e-12)
        seen.add((w["scope"], w["gt_source"]))
    assert ("pooled", "vicon") in seen and ("pooled", "tango") in seen and ("pooled", "all") in seen
    assert {f"fold{i}" for i in range(1, K + 1)} <= {s for s, _ in seen}
    # the per-sequence figures are riotlog eval's, version by version
    ev = evaluate.evaluate(lake, out=lake.parent / "eval-check", plots=False)
    by = {(m.seq_id, m.version): m for m in ev.metrics}
    for r in pooled:
        m = by[(r["seq_id"], r["estimated_by"])]
        assert (r["ate_m"], r["rte_m"], r["drift"]) == (m.ate_m, m.rte_m, m.drift), r
    text = "\n".join(done["lines"])
    assert "baseline stationary: estimating 6 of 6 sequences" in text
    for i in range(1, K + 1):
        assert f"fold {i}/{K}: run {NAME}-fold{i}: training" in text


def test_the_cli_prints_the_pooled_table_and_takes_what_is_done(done, tmp_path, capsys):
    lake = _copy(done["lake"].parent, tmp_path, "done-lake")
    before = {p: p.stat().st_mtime_ns for p in (lake / names.LAKE_RUNS).rglob("*") if p.is_file()}
    assert main(["crossval", "--lake", str(lake), "--folds", str(K), "--model", "riot",
                 "--config", str(done["lake"].parent / f"{NAME}.json"), "--no-plots"]) == 0
    out = capsys.readouterr().out
    for i in range(1, K + 1):
        assert f"fold {i}/{K}: run {NAME}-fold{i}: trained already (1/1 epochs)" in out
        assert f"fold {i}/{K}: infer {NAME}-fold{i}: current in its 2 test logs" in out
    assert "baseline pdr: current in all 6 logs" in out
    assert "pooled, ground truth vicon (4 sequences):" in out
    assert "pooled, ground truth tango (2 sequences):" in out
    table = out[out.index("pooled, ground truth vicon"):]
    assert "ATE ÷ still" in table and f"\n  {NAME} " in table
    assert f"report: {lake / names.LAKE_REPORTS / ('crossval-' + NAME) / names.REPORT_MARKDOWN}" in out
    after = {p: p.stat().st_mtime_ns for p in (lake / names.LAKE_RUNS).rglob("*") if p.is_file()}
    assert after == before  # no run touched


def test_killed_after_its_first_fold_it_continues_without_retraining_it(base, done, tmp_path):
    """SIGKILL at the first write after fold 2's split (the writes counted on the straight
    run: its run's first file, before the rename): the rerun takes fold 1's split, run and
    estimates as done, leaves its files as they were, trains fold 2 from the start and ends
    with the straight run's figures."""
    lake = _copy(base, tmp_path)
    cfg = str(base / f"{NAME}.json")
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           atomic.KILL_AT_ENV: str(done["writes_before_fold2"] + 1)}
    r = subprocess.run([sys.executable, "-m", "riotlog", "crossval", "--lake", str(lake),
                        "--folds", str(K), "--model", "riot", "--config", cfg, "--no-plots"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == -9, r.stdout + r.stderr
    for s in _fold_tests(lake, 1)[1]:  # fold 1 was done: its estimates are in its test logs
        assert f"{NAME}-fold1" in logs.log_versions(lake / names.LAKE_LOGS / f"{s}{names.LOG_SUFFIX}")
    assert not (lake / names.LAKE_REPORTS).exists()
    run1 = runs.run_dir(lake, f"{NAME}-fold1")
    files = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run1.iterdir()}
    assert not (runs.run_dir(lake, f"{NAME}-fold2") / names.RUN_CHECKPOINT).exists()
    lines: list[str] = []
    result = crossval.crossval(lake, folds=K, model="riot", config=cfg, plots=False,
                               log=lines.append)
    text = "\n".join(lines)
    assert f"fold 1/{K}: split {NAME}-fold1: current" in text
    assert f"fold 1/{K}: run {NAME}-fold1: trained already (1/1 epochs)" in text
    assert f"fold 1/{K}: infer {NAME}-fold1: current in its 2 test logs" in text
    assert f"fold 2/{K}: split {NAME}-fold2: current" in text
    assert f"fold 2/{K}: run {NAME}-fold2: training" in text
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run1.iterdir()} == files
    got = pq.read_table(result.paths["pooled"])
    want = pq.read_table(done["result"].paths["pooled"])
    assert got.equals(want)


def test_runs_trained_with_train_on_the_fold_splits_are_taken_as_done(base, tmp_path):
    """As the runs a user trained with ``riotlog split --builtin kfold`` and ``riotlog
    train`` before any crossval: not retrained, estimated; a run on another split, or of
    another config, is an error, not overwritten."""
    lake = _copy(base, tmp_path)
    cfg = str(base / f"{NAME}.json")
    splits.make_split(lake, f"{NAME}-fold1", builtin="kfold",
                      params={"folds": str(K), "fold": "1", "seed": "0"})
    trainer.train_run(lake, f"{NAME}-fold1", "riot", config=cfg, name=f"{NAME}-fold1", log=None)
    ckpt = runs.run_dir(lake, f"{NAME}-fold1") / names.RUN_CHECKPOINT
    stamp = ckpt.stat().st_mtime_ns
    lines: list[str] = []
    crossval.crossval(lake, folds=K, model="riot", config=cfg, plots=False, log=lines.append,
                      dry_run=True)
    assert f"fold 1/{K}: run {NAME}-fold1: trained already (1/1 epochs)" in lines
    assert f"fold 2/{K}: split {NAME}-fold2: to make (not made yet)" in lines
    assert not (lake / names.LAKE_REPORTS).exists()
    assert not splits.split_path(lake, f"{NAME}-fold2").exists()  # a dry run writes nothing
    for b in BASELINES:
        assert all(b not in logs.log_versions(p) for p in (lake / names.LAKE_LOGS).iterdir())

    other = tiny("riot", epochs_cycle2=0)
    other = dataclasses.replace(other, train=dataclasses.replace(other.train, lr=other.train.lr / 2))
    with pytest.raises(RiotlogError, match=r"cannot resume with this config: train\.lr"):
        crossval.crossval(lake, folds=K, model="riot", config=_write(tmp_path / "o" / f"{NAME}.json",
                                                                    other), plots=False, log=None)
    assert ckpt.stat().st_mtime_ns == stamp

    # a run of that name trained on another split (kfold seed 7) is not the fold's run
    shutil.rmtree(runs.run_dir(lake, f"{NAME}-fold1"))
    splits.make_split(lake, f"{NAME}-fold1", builtin="kfold",
                      params={"folds": str(K), "fold": "1", "seed": "7"})
    trainer.train_run(lake, f"{NAME}-fold1", "riot", config=cfg, name=f"{NAME}-fold1", log=None)
    stamp = ckpt.stat().st_mtime_ns
    with pytest.raises(RiotlogError, match=rf"run {NAME}-fold1 was trained on another split"):
        crossval.crossval(lake, folds=K, model="riot", config=cfg, plots=False, log=None)
    assert ckpt.stat().st_mtime_ns == stamp


def _write(path: Path, cfg) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(cfg.to_dict()))
    return str(path)


def test_a_variant_is_inferred_on_each_fold_and_pooled_beside_the_model(done, tmp_path,
                                                                         monkeypatch):
    """``--variant ekf``: the version RUN-ekf of each fold (here a stand-in: the run itself
    under that name, as ``estimator_for`` resolves it) on that fold's test sequences only."""
    lake = _copy(done["lake"].parent, tmp_path, "done-lake")
    real = estimators.estimator_for
    asked: list[str] = []

    def stand_in(name, lake, **kw):
        asked.append(name)
        if name.endswith("-ekf"):
            est = real(name[: -len("-ekf")], lake, **kw)
            est.version = name
            return est
        return real(name, lake, **kw)

    monkeypatch.setattr(estimators, "estimator_for", stand_in)
    result = crossval.crossval(lake, folds=K, model="riot",
                               config=str(done["lake"].parent / f"{NAME}.json"),
                               variants=["ekf"], plots=False, log=None)
    assert asked == [f"{NAME}-fold{i}-ekf" for i in range(1, K + 1)]
    assert result.labels == [*BASELINES, NAME, f"{NAME}-ekf"]
    tests = _fold_tests(lake)
    for i, test in tests.items():
        for s in test:
            log = lake / names.LAKE_LOGS / f"{s}{names.LOG_SUFFIX}"
            assert f"{NAME}-fold{i}-ekf" in logs.log_versions(log)
            assert result.estimated_by[(s, f"{NAME}-ekf")] == f"{NAME}-fold{i}-ekf"
    by = {(m.seq_id, m.version): m for m in result.metrics}
    for s in set().union(*tests.values()):  # the stand-in is the run: the same figures
        assert by[(s, f"{NAME}-ekf")].ate_m == by[(s, NAME)].ate_m


def test_seeds_train_an_ensemble_a_fold_through_train_run(done, tmp_path, monkeypatch):
    """``--seeds 2``: train_run(..., seeds=2) a fold (a stand-in: members RUN-s1, RUN-s2 with
    seeds 0 and 1, the ensemble folder a copy of the first); a rerun takes them as done."""
    lake = _copy(done["lake"].parent, tmp_path, "done-lake")
    real = trainer.train_run
    calls: list[tuple[str, int]] = []

    def stand_in(lake, split, model, *, config, name, seeds=1, **kw):
        calls.append((name, seeds))
        cfg = trainer.resolve_config(model, config)
        for i in range(1, seeds + 1):
            c = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=cfg.train.seed + i - 1))
            real(lake, split, model, config=c, name=f"{name}-s{i}", log=None)
        shutil.copytree(runs.run_dir(lake, f"{name}-s1"), runs.run_dir(lake, name))

    monkeypatch.setattr(trainer, "train_run", stand_in)
    cfg = str(done["lake"].parent / f"{NAME}.json")
    crossval.crossval(lake, folds=K, model="riot", config=cfg, seeds=2, name="ens", plots=False,
                      log=None)
    assert calls == [(f"ens-fold{i}", 2) for i in range(1, K + 1)]
    assert runs.read_info(lake, "ens-fold1-s2").config["train"]["seed"] == \
        runs.read_info(lake, "ens-fold1-s1").config["train"]["seed"] + 1
    lines: list[str] = []
    crossval.crossval(lake, folds=K, model="riot", config=cfg, seeds=2, name="ens", plots=False,
                      log=lines.append)
    assert len(calls) == K
    assert f"fold 1/{K}: run ens-fold1: trained already (1/1 epochs)" in lines


def test_seeds_without_ensembles_in_train_run_is_a_clear_error(base, monkeypatch):
    def no_seeds(lake, split, model, *, config=None, name=None, resume=False, wait=True,
                 progress=None, log=None):
        raise AssertionError("not to be called")

    monkeypatch.setattr(trainer, "train_run", no_seeds)
    with pytest.raises(RiotlogError, match="--seeds 3: this riotlog trains no ensembles"):
        crossval.plan(base / "lake", folds=K, model="riot", seeds=3)


@pytest.mark.parametrize("args, message", [
    (["--folds", "1"], "--folds 1: a cross-validation needs at least 2 folds"),
    (["--folds", "7"], "--folds 7: fold 7 would hold out no sequence (the lake has 6)"),
    (["--folds", "3", "--config", "riot-huge"], "no built-in config named 'riot-huge'"),
    (["--folds", "3", "--config", "gru-small"], "a config for model 'gru', not 'riot'"),
    (["--folds", "3", "--seeds", "0"], "--seeds 0: expected 1 or more"),
    (["--folds", "3", "--variant", "e/kf"], "--variant 'e/kf': expected a suffix"),
    (["--folds", "3", "--name", "a/b"], "run name 'a/b': expected letters"),
    (["--folds", "3", "--config", "riot-small"],
     "config model.window is 100, but the lake's windows are 20 samples long"),
], ids=["one-fold", "more-folds-than-sequences", "unknown-config", "config-of-another-model",
        "no-seeds", "bad-variant", "bad-name", "window-of-another-lake"])
def test_bad_input_is_one_line_and_writes_nothing(base, tmp_path, capsys, args, message):
    lake = _copy(base, tmp_path)
    before = sorted(p.relative_to(lake) for p in lake.rglob("*"))
    if "--config" not in args:
        args = [*args, "--config", str(base / f"{NAME}.json")]
    assert main(["crossval", "--lake", str(lake), "--model", "riot", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("riotlog: error: ") and message in err, err
    assert sorted(p.relative_to(lake) for p in lake.rglob("*")) == before


def test_no_lake_is_one_line(tmp_path, capsys):
    assert main(["crossval", "--lake", str(tmp_path / "none"), "--folds", "2", "--model",
                 "riot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{tmp_path / 'none'}: no such lake" in err


def test_with_ray_the_folds_are_inferred_and_evaluated_on_the_cluster(done, s3_server, tmp_path,
                                                                      monkeypatch):
    """``--ray``: every estimate made again (this code's stamp changed) by the workers of a
    local two-CPU cluster, each stamped as made by this code, and the pooled evaluation
    through the cluster gives the figures of the straight run."""
    from tests.helpers.cluster import local_cluster

    lake = _copy(done["lake"].parent, tmp_path, "done-lake")
    monkeypatch.setattr(crossval, "_code_stamp", lambda: "riotlog under test --ray")

    def not_here(*args, **kw):
        raise AssertionError("estimated or evaluated in the driver, not on the cluster")

    from riotlog.odometry import infer as odometry_infer

    monkeypatch.setattr(odometry_infer, "_infer_here", not_here)  # the workers' are their own
    monkeypatch.setattr(evaluate, "evaluate_log", not_here)
    with local_cluster(s3_server.env):
        result = crossval.crossval(lake, folds=K, model="riot",
                                   config=str(done["lake"].parent / f"{NAME}.json"),
                                   plots=False, ray="local", log=None)
    for i, test in _fold_tests(lake).items():
        for s in test:
            log = lake / names.LAKE_LOGS / f"{s}{names.LOG_SUFFIX}"
            assert crossval.made_from(log, names.VERSION_PDR) == "riotlog under test --ray"
            assert crossval.made_from(log, f"{NAME}-fold{i}").endswith("riotlog under test --ray")
    want = {(m.seq_id, m.version): m for m in done["result"].metrics}
    got = {(m.seq_id, m.version): m for m in result.metrics}
    assert got.keys() == want.keys()
    for k, m in got.items():
        assert m.ate_m == pytest.approx(want[k].ate_m, rel=1e-9, abs=1e-9), k
