"""Training a RIOT-family model on a split of a lake: :func:`train_run`.

The schedule (:func:`schedule`), one epoch a row of ``history.parquet``:

* cycle 0, ARIOT only, ``epochs_attitude`` epochs: the attitude network alone, on the
  sign-invariant Quaternion Loss (:func:`~riotlog.train.losses.quaternion_loss_sign_invariant`)
  against the ground-truth attitude ``quat`` of the windows table: the Vicon marker's
  attitude in the world (Vicon) frame, the frame the position targets are in. The
  sign-invariant loss, because q and -q are one attitude and the ground truth's
  canonical sign (w >= 0) flips wherever w crosses 0, where the paper's loss would jump
  by pi for a tiny rotation. The marker frame is a fixed rotation away from the phone's
  IMU frame; the network learns that rotation with the rest. The attitude network then
  stays frozen (weights fixed, in eval mode: no dropout) for cycles 1 and 2: the paper's
  hierarchy, an attitude network that has "converged" feeding the position network. With
  ``epochs_attitude`` 0 it is not frozen and learns from the position loss alone.
* cycle 1, ``epochs_cycle1`` epochs: true position priors, ``prior[:, t] = target[:, t - 1]``.
* cycle 2, ``epochs_cycle2`` epochs: the model's own estimated priors. The paper does
  not say how they are made. Here, for each batch, the model is run once (eval mode, no
  gradient) on the true priors; its estimate is detached, shifted by one step
  (``prior[:, t] = estimate[:, t - 1]``, ``prior[:, 0] = 0``) and the training step runs on
  those priors (:func:`estimated_prior`). For a causal model (every model here, see
  :mod:`riotlog.train.models`) the estimate at t depends on inputs up to t only, as it does
  in recursive inference, where the priors of a window are the model's earlier outputs.

Losses: the paper's position MSE (m^2) in cycles 1 and 2. A model with a covariance head
(``model.covariance``) trains on the MSE for the first ``train.nll_after_epochs`` position
epochs (TLIO's warm-up: the mean first), then on the Gaussian negative log-likelihood of the
positions under its predicted variance (:func:`~riotlog.train.losses.gaussian_nll`, nats a
step), which trains the mean and the variance both, as TLIO does; the history's
``objective`` says which loss each epoch trained on. Adam (``lr``, ``weight_decay``),
gradient-norm clipping when ``grad_clip`` > 0. One optimizer a stage: a fresh Adam for the
attitude stage and one for the position stage (cycles 1 and 2 share it). Batches of
``batch_size`` windows, shuffled per epoch, the last one shorter (every train window once
an epoch); ``num_workers`` is not used: a batch is an index_select of tensors already in
memory (:class:`~riotlog.train.data.WindowLoader`), with nothing left to parallelise.

Validation, after every epoch, over the whole val part: cycle 0 reports the quaternion
loss; cycles 1 and 2 report ``val_loss``, the position loss with estimated priors made as in
cycle 2 (the closest cheap proxy of recursive inference, and the same measure in both
cycles, so epochs compare), and ``val_loss_true_prior``, with true priors; a model with a
covariance head adds ``val_nll``, the NLL with the same estimated priors. ``best.pt`` keeps
the weights of the cycle-1-or-2 epoch with the lowest ``val_loss`` (so it chooses on
accuracy); with a covariance head, among the NLL epochs only (the warm-up's weights have a
variance head that has not been trained).

Determinism: torch is seeded with ``seed`` before the model is built, the batch order of
epoch e is drawn from (seed, e), and the checkpoint stores the torch RNG state, so on the
CPU the same seed gives the same weights, and a resumed run the weights of an
uninterrupted one.

DistributedDataParallel: under ``torchrun`` (WORLD_SIZE > 1 in the environment)
:func:`train_run` joins the process group (gloo on the CPU, nccl on CUDA, device
``cuda:LOCAL_RANK``), batch i of an epoch goes to rank ``i % world`` (every rank takes the
same number of steps), DDP averages the gradients, training and validation loss sums are
all-reduced, rank 0 alone writes the run folder while the others wait on a barrier, and
the process group is destroyed at the end. Every rank holds the whole train part in memory
(see :mod:`riotlog.train.data`). Dropout is seeded ``seed + rank`` on rank ``rank`` > 0.

Ensembles (``seeds`` N > 1, :mod:`riotlog.train.ensemble`): N member runs
``<name>-s1`` .. ``<name>-sN``, each a normal run of the same config but for its seed
``train.seed + i - 1``, one after the other; then the ensemble's folder ``<name>/`` (its
run.json listing the members and the sha256 of their weights), written last and in one
rename, so it exists only once every member is done. Training an ensemble always takes up
where it stopped, with ``resume`` or without: a member whose epochs are all done is kept
(not trained again), one cut short continues from its checkpoint, a missing one is
trained. Without ``resume`` an existing member's config must be this one (device and
num_workers aside); with it, the changes ``resume`` allows (more epochs) are made to every
member. N = 1 is the plain run ``<name>``.

Under torchrun, through the one CLI::

    torchrun --standalone --nproc_per_node 2 -m riotlog train \\
        --lake LAKE --split NAME --model riot [--config FILE|BUILTIN] [--name V] [--resume]
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from torch import nn

import riotlog
from riotlog import atomic
from riotlog.errors import RiotlogError
from riotlog.lake import lock
from riotlog.schemas import names
from riotlog.schemas.runinfo import RunInfo
from riotlog.train import runs
from riotlog.train.config import (MODEL_KINDS, RunConfig, input_features, nll_epoch, resolve_config,
                                  schedule)
from riotlog.train import field as run_field
from riotlog.train import frames
from riotlog.train.data import (Batch, ModelInputs, NormStats, WindowLoader, model_inputs, n_features, part_labels,
                                read_windows)
from riotlog.train.distributed import Distributed, env_rank, resolve_device
from riotlog.train.models import build_model
from riotlog.train.steps import (STAGE_ATTITUDE, STAGE_POSITION, attitude_frozen, evaluate,
                                 make_optimizer, set_train_mode, train_step, trainable)

CHECKPOINT_FORMAT = 1
#: a prime above any epoch or rank count, so that seeds mixed from a run's seed, an epoch and
#: a rank never coincide for two epochs or ranks: ``seed + rank + SEED_STRIDE * epoch`` (the
#: torch generator of a rank but 0, resumed), ``seed * SEED_STRIDE + epoch`` (an epoch's
#: augmentation: for two seeds, two streams)
SEED_STRIDE = 1_000_003

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class RunSummary:
    """What :func:`train_run` did. ``history``: the rows of history.parquet, all epochs."""

    version: str
    run_dir: Path
    model: str
    split: str
    epochs: int  #: epochs done in all, this call and earlier ones
    epochs_planned: int
    best_val_loss: float | None  #: m^2, position loss with estimated priors
    best_epoch: int | None
    history: list[dict[str, Any]] = field(default_factory=list)
    resumed_from: int = 0  #: epochs done before this call
    world_size: int = 1
    device: str = "cpu"
    n_train: int = 0
    n_val: int = 0
    #: an ensemble's members' summaries (best_val_loss: their mean; best_epoch None)
    members: tuple[RunSummary, ...] = ()


def _objective(cycle: int, nll: bool) -> str:
    """The loss an epoch trains on (the history's ``objective``)."""
    if cycle == 0:
        return names.OBJECTIVE_QUATERNION
    return names.OBJECTIVE_NLL if nll else names.OBJECTIVE_MSE


def _with_objective(row: dict[str, Any]) -> dict[str, Any]:
    """A history row of a checkpoint written before rows said their objective: the MSE (or
    the quaternion loss in cycle 0), which is all such a run trained on."""
    row.setdefault("objective", _objective(int(row["cycle"]), False))
    row.setdefault("val_nll", None)
    return row


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


# -- the run ---------------------------------------------------------------------------------------


def train_run(lake: Path | str, split: str, model_kind: str, *,
              config: RunConfig | Path | str | None = None, name: str | None = None,
              resume: bool = False, wait: bool = True, progress: Progress | None = None,
              log: Callable[[str], None] | None = print, seeds: int = 1) -> RunSummary:
    """Train ``model_kind`` on ``split`` of ``lake`` into ``LAKE/runs/<name>/``; see the module docstring.

    ``config``: a RunConfig, a JSON file, a built-in's name, or None (``<model_kind>-small``;
    with ``resume``, the run's own config). ``name``: the run's version, default
    ``<model_kind>-<split>``. ``resume``: continue ``checkpoint.pt`` to the configured
    epochs. ``progress(steps_done, steps_total)`` is called after every training step
    (None: no progress; the CLI passes a bar); ``log`` gets one line an epoch
    (None: quiet). Under torchrun only rank 0 logs, shows progress and writes.

    Raises :class:`RiotlogError`, having written nothing, for a missing lake or split, a lake
    whose tables changed since the split was made, an empty train or val part, an existing
    run (without ``resume``), or, with ``resume``, a run of another model kind or split or a
    config that cannot continue it. Holds the run's lock (:mod:`riotlog.lake.lock`) from its
    checks to its last checkpoint: a second ``train`` of the same version waits, or with
    ``wait=False`` fails at once. A run killed before its first checkpoint starts again.

    ``seeds`` N > 1: the ensemble of N members, see the module docstring; its summary lists
    the members'.
    """
    lake = Path(lake)
    if model_kind not in MODEL_KINDS:
        raise RiotlogError(f"unknown model {model_kind!r} (known: {', '.join(MODEL_KINDS)})")
    version = runs.check_version(name or f"{model_kind}-{split}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise RiotlogError(f"seeds: expected a whole number of members >= 1, got {seeds!r}")
    if not lake.is_dir():
        raise RiotlogError(f"{lake}: no such lake (make one with riotlog ingest ROOT --lake {lake})")
    if seeds > 1:
        held = (lock.locked(lock.run_lock_path(lake, version), f"riotlog train {version}", wait=wait)
                if env_rank() == 0 else contextlib.nullcontext())
        with held:
            return _train_ensemble(lake, split, model_kind, version, config, resume, wait,
                                   progress, log, seeds)
    # under torchrun rank 0 alone writes the run folder, and alone holds its lock
    held = (lock.locked(lock.run_lock_path(lake, version), f"riotlog train {version}", wait=wait)
            if env_rank() == 0 else contextlib.nullcontext())
    with held:
        return _train_run(lake, split, model_kind, version, config, resume, progress, log)


def _train_run(lake: Path, split: str, model_kind: str, version: str,
               config: RunConfig | Path | str | None, resume: bool, progress: Progress | None,
               log: Callable[[str], None] | None) -> RunSummary:
    rdir = runs.run_dir(lake, version)
    _refuse_ensemble(lake, version)
    ckpt: dict[str, Any] | None = None
    cpath = rdir / names.RUN_CHECKPOINT
    restart = rdir.exists() and not cpath.is_file()
    if rdir.exists() and env_rank() == 0:
        atomic.remove_stale(rdir)  # what killed runs left (under the run's lock)
    if restart and log and env_rank() == 0:
        # killed before its first checkpoint: nothing to continue, nothing to keep
        log(f"run {version} was stopped before its first checkpoint ({rdir}): starting it again")
    if resume and not restart:
        if not cpath.is_file():
            raise RiotlogError(f"{rdir}: no run {version} to resume (no {names.RUN_CHECKPOINT}); "
                               "train it without --resume first")
        ckpt = runs.read_pt(cpath)
        if ckpt.get("model_kind") != model_kind:
            raise RiotlogError(f"{cpath}: run {version} is a {ckpt.get('model_kind')!r} model, not {model_kind!r}")
        if ckpt.get("split") != split:
            raise RiotlogError(f"{cpath}: run {version} was trained on split {ckpt.get('split')!r}, not {split!r}")
        saved = RunConfig.from_dict(ckpt["config"], source=cpath)
        cfg = saved if config is None else resolve_config(model_kind, config)
        runs.check_resumable(saved, cfg, [int(r["cycle"]) for r in ckpt["history"]], cpath)
    else:
        if rdir.exists() and not restart:
            raise RiotlogError(f"run {version} exists ({rdir}); use --resume or another --name")
        cfg = resolve_config(model_kind, config)

    features = input_features(cfg)
    if n_features(features) != cfg.model.n_features:
        raise RiotlogError(f"config model.n_features is {cfg.model.n_features}, but input features "
                           f"{features!r} are {n_features(features)} a step")
    plan = schedule(cfg)
    if not any(c > 0 for c in plan):
        raise RiotlogError("nothing to train: config train.epochs_cycle1 + train.epochs_cycle2 is 0")

    from riotlog.lake import splits

    meta = splits.verify_split(lake, split)
    labels, _ = splits.load_split(lake, split)
    n_train = part_labels(labels, names.SPLIT_TRAIN).num_rows
    n_val = part_labels(labels, names.SPLIT_VAL).num_rows
    for part, n in ((names.SPLIT_TRAIN, n_train), (names.SPLIT_VAL, n_val)):
        if n == 0:
            raise RiotlogError(f"split {split} of {lake}: no window is labelled {part!r}; "
                               f"training needs {names.SPLIT_TRAIN} and {names.SPLIT_VAL} windows")

    dist = Distributed.from_env(cfg.train.device)
    try:
        summary = _Trainer(lake, split, version, cfg, features, meta, labels, ckpt, dist,
                           progress, log).run()
    except BaseException:
        dist.close(sync=False)
        raise
    dist.close()
    return summary


# -- ensembles -------------------------------------------------------------------------------------


def member_version(version: str, i: int) -> str:
    """The ``i``-th member (from 1) of ensemble ``version``."""
    return f"{version}-s{i}"


def member_config(cfg: RunConfig, i: int) -> RunConfig:
    """The ``i``-th member's config: ``cfg`` with seed ``cfg.train.seed + i - 1``."""
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=cfg.train.seed + i - 1))


def _refuse_ensemble(lake: Path, version: str) -> None:
    path = runs.run_dir(lake, version) / names.RUN_INFO
    if path.is_file():
        info = runs.read_info_file(path)
        if info.members:
            raise RiotlogError(f"run {version} is an ensemble of {len(info.members)} ({path}): "
                               f"train it with --seeds {len(info.members)}, or use another --name")


def _existing_ensemble(lake: Path, version: str, seeds: int) -> RunInfo | None:
    rdir = runs.run_dir(lake, version)
    if not rdir.exists():
        return None
    path = rdir / names.RUN_INFO
    if not path.is_file():
        raise RiotlogError(f"{rdir} exists and is not an ensemble (no {names.RUN_INFO}); "
                           "use another --name")
    info = runs.read_info_file(path)
    if not info.members:
        raise RiotlogError(f"run {version} exists and is a single run, not an ensemble ({rdir}); "
                           "use another --name")
    if len(info.members) != seeds:
        raise RiotlogError(f"ensemble {version} has {len(info.members)} members, not {seeds} "
                           f"({path}); use --seeds {len(info.members)} or another --name")
    return info


def _ensemble_config(lake: Path, model_kind: str, version: str,
                     config: RunConfig | Path | str | None, resume: bool, seeds: int) -> RunConfig:
    """The members' config but for the seed: the given one, else (``resume``) the first
    member's own, its seed taken back to the ensemble's."""
    if config is not None or not resume:
        return resolve_config(model_kind, config)
    for i in range(1, seeds + 1):
        cpath = runs.run_dir(lake, member_version(version, i)) / names.RUN_CHECKPOINT
        if cpath.is_file():
            saved = RunConfig.from_dict(runs.read_pt(cpath)["config"], source=cpath)
            return member_config(saved, 2 - i)  # seed - (i - 1)
    raise RiotlogError(f"no ensemble {version} to resume (no member {member_version(version, 1)} .. "
                       f"{member_version(version, seeds)} has a {names.RUN_CHECKPOINT}); "
                       "train it without --resume first")


def _train_ensemble(lake: Path, split: str, model_kind: str, version: str,
                    config: RunConfig | Path | str | None, resume: bool, wait: bool,
                    progress: Progress | None, log: Callable[[str], None] | None,
                    seeds: int) -> RunSummary:
    existing = _existing_ensemble(lake, version, seeds)
    cfg = _ensemble_config(lake, model_kind, version, config, resume, seeds)
    say = log if env_rank() == 0 else None
    members = []
    for i in range(1, seeds + 1):
        mv, mcfg = member_version(version, i), member_config(cfg, i)
        if say:
            say(f"run {mv}: member {i} of {seeds} of ensemble {version}, seed {mcfg.train.seed}")
        members.append(_train_member(lake, split, model_kind, mv, mcfg, resume, wait, progress, log))
    if env_rank() == 0:
        info = _ensemble_info(lake, version, cfg, [m.version for m in members], existing)
        if existing is not None and existing.ensemble == info.ensemble:
            if say:
                say(f"ensemble {version}: its {seeds} members are done and unchanged")
        else:
            runs.write_ensemble(lake, info)
            if say:
                say(f"ensemble {version} of {seeds} members: {runs.run_dir(lake, version)}")
    vals = [m.best_val_loss for m in members if m.best_val_loss is not None]
    first = members[0]
    return RunSummary(version, runs.run_dir(lake, version), first.model, split,
                      min(m.epochs for m in members), first.epochs_planned,
                      sum(vals) / len(vals) if vals else None, None, [], 0, first.world_size,
                      first.device, first.n_train, first.n_val, tuple(members))


def _train_member(lake: Path, split: str, model_kind: str, version: str, cfg: RunConfig,
                  resume: bool, wait: bool, progress: Progress | None,
                  log: Callable[[str], None] | None) -> RunSummary:
    """Member run ``version`` trained to ``cfg``'s epochs: kept if done, else continued or
    started (see the module docstring)."""
    cpath = runs.run_dir(lake, version) / names.RUN_CHECKPOINT
    if not cpath.is_file():
        return train_run(lake, split, model_kind, config=cfg, name=version, wait=wait,
                         progress=progress, log=log)
    ckpt = runs.read_pt(cpath)
    if ckpt.get("model_kind") != model_kind or ckpt.get("split") != split:
        raise RiotlogError(f"{cpath}: member run {version} is a {ckpt.get('model_kind')!r} model "
                           f"of split {ckpt.get('split')!r}, not {model_kind!r} of {split!r}; "
                           "use another --name")
    saved = RunConfig.from_dict(ckpt["config"], source=cpath)
    done = [int(r["cycle"]) for r in ckpt["history"]]
    if resume:
        runs.check_resumable(saved, cfg, done, cpath)
    else:
        old, now = saved.to_dict(), cfg.to_dict()
        for key in ("device", "num_workers"):
            old["train"].pop(key, None)
            now["train"].pop(key, None)
        diff = runs._first_difference(old, now)
        if diff is not None:
            key, a, b = diff
            raise RiotlogError(f"{cpath}: member run {version} exists with another config: {key} "
                               f"is {b!r}, the run's is {a!r} (--resume continues it with more "
                               "epochs; or use another --name)")
    if len(done) >= len(schedule(cfg)):
        info = runs.read_info(lake, version)
        if log and env_rank() == 0:
            log(f"run {version}: all {len(done)} epochs done already, kept")
        return RunSummary(version, runs.run_dir(lake, version), model_kind, split, len(done),
                          len(schedule(cfg)), ckpt["best_val_loss"], ckpt["best_epoch"],
                          [dict(r) for r in ckpt["history"]], len(done), info.world_size or 1,
                          info.device or "cpu", info.n_train or 0, info.n_val or 0)
    return train_run(lake, split, model_kind, config=cfg, name=version, resume=True, wait=wait,
                     progress=progress, log=log)


def _ensemble_info(lake: Path, version: str, cfg: RunConfig, member_versions: list[str],
                   existing: RunInfo | None) -> RunInfo:
    """The ensemble's run.json: the first member's record (window, stride, features, frame,
    field, norm, counts), the members' config with the ensemble's seed, the members with
    their seeds and weights' sha256, the mean of their best validation losses, their
    seconds summed."""
    from riotlog.schemas.runinfo import EnsembleMember, ensemble_field

    infos = [runs.read_info(lake, v) for v in member_versions]
    members = [EnsembleMember(v, cfg.train.seed + i, runs.weights_sha256(lake, v))
               for i, v in enumerate(member_versions)]
    vals = [i.best_val_loss for i in infos if i.best_val_loss is not None]
    now = _now()
    return dataclasses.replace(
        infos[0], version=version, config=cfg.to_dict(), ensemble=ensemble_field(members),
        git_commit=runs.git_commit(), code_version=riotlog.__version__,
        epochs=min(i.epochs or 0 for i in infos), steps=sum(i.steps or 0 for i in infos),
        best_val_loss=sum(vals) / len(vals) if vals else None, best_epoch=None,
        seconds=round(sum(i.seconds or 0.0 for i in infos), 3),
        created=existing.created if existing is not None else now, updated=now)


class _Trainer:
    """The state of one train_run call once its inputs are checked."""

    def __init__(self, lake: Path, split: str, version: str, cfg: RunConfig, features: str,
                 meta: dict[str, Any], labels: Any, ckpt: dict[str, Any] | None, dist: Distributed,
                 progress: Progress | None, log: Callable[[str], None] | None) -> None:
        self.lake, self.split, self.version, self.cfg = lake, split, version, cfg
        self.features, self.meta, self.ckpt, self.dist = features, meta, ckpt, dist
        self.rdir = runs.run_dir(lake, version)
        self.kind = cfg.model.kind
        self.plan = schedule(cfg)
        self.frozen = attitude_frozen(cfg)
        self.progress = progress
        self.log = log if dist.main else None
        self.device = resolve_device(cfg.train.device, dist.local_rank)

        need_quat = self.kind == "ariot"
        frame = cfg.train.input_frame
        train = read_windows(lake, labels, names.SPLIT_TRAIN, features=features, quat=need_quat,
                             frame=frame)
        val = read_windows(lake, labels, names.SPLIT_VAL, features=features, quat=need_quat,
                           frame=frame)
        if train.window != cfg.model.window:
            raise RiotlogError(f"config model.window is {cfg.model.window}, but the windows of split "
                               f"{split} are {train.window} samples long (ingest with --window "
                               f"{cfg.model.window}, or set model.window)")
        self.n_train, self.n_val = len(train), len(val)
        self.norm = NormStats.from_dict(ckpt["norm"]) if ckpt else NormStats.from_windows(train)
        t = cfg.train
        self.train_loader = WindowLoader(train, t.batch_size, shuffle=True, seed=t.seed,
                                         rank=dist.rank, world=dist.world, device=self.device)
        self.val_loader = WindowLoader(val, t.batch_size, shuffle=False, rank=dist.rank,
                                       world=dist.world, even=False, device=self.device)
        if len(self.train_loader) == 0:
            raise RiotlogError(f"split {split}: {len(train)} train windows make fewer batches of "
                               f"{t.batch_size} than there are ranks ({dist.world})")

        torch.manual_seed(t.seed)
        self.model = build_model(cfg.model).to(self.device)
        self.history: list[dict[str, Any]] = []
        self.epoch = 0
        self.step = 0
        self.best_val: float | None = None
        self.best_epoch: int | None = None
        self.created = _now()
        self.seconds = 0.0
        if ckpt is not None:
            self.model.load_state_dict(ckpt["model"])
            self.history = [_with_objective(dict(r)) for r in ckpt["history"]]
            self.epoch = int(ckpt["epoch"])
            self.step = int(ckpt["step"])
            self.best_val = ckpt["best_val_loss"]
            self.best_epoch = ckpt["best_epoch"]
            self.created = str(ckpt.get("created", self.created))
            self.seconds = float(ckpt.get("seconds", 0.0))
            if dist.main:
                torch.set_rng_state(ckpt["rng"]["torch"])
                if self.device.type == "cuda" and ckpt["rng"].get("cuda") is not None:
                    torch.cuda.set_rng_state(ckpt["rng"]["cuda"], self.device)
            else:
                torch.manual_seed(t.seed + dist.rank + SEED_STRIDE * self.epoch)
        elif not dist.main:
            torch.manual_seed(t.seed + dist.rank)
        self.resumed_from = self.epoch
        self.commit = runs.git_commit()
        train_ids = set(part_labels(labels, names.SPLIT_TRAIN).column("seq_id").to_pylist())
        self.field = run_field.learn_run_field(lake, train_ids) if dist.main else None

    # -- the loop --

    def run(self) -> RunSummary:
        steps_per_epoch = len(self.train_loader)
        total_steps = steps_per_epoch * (len(self.plan) - self.epoch)
        if self.epoch >= len(self.plan) and self.log:
            self.log(f"run {self.version}: all {len(self.plan)} epochs done already")
        if not self.dist.main:
            self._loop(None, total_steps)
        else:
            self._loop(self.progress, total_steps)
        return self._summary()

    def _loop(self, report: Progress | None, total_steps: int) -> None:
        stage: str | None = None
        net: nn.Module = self.model
        opt: torch.optim.Optimizer | None = None
        done_steps = 0
        while self.epoch < len(self.plan):
            cycle = self.plan[self.epoch]
            nll = nll_epoch(self.cfg, self.epoch)
            want = STAGE_ATTITUDE if cycle == 0 else STAGE_POSITION
            if want != stage:
                module = trainable(self.model, want, self.frozen)
                opt = make_optimizer(module, self.cfg)
                if self.ckpt is not None and self.ckpt.get("stage") == want and self.epoch == self.resumed_from:
                    opt.load_state_dict(self.ckpt["optimizer"])
                net = self.dist.wrap(module, self.device)
                stage = want
            assert opt is not None
            started = time.perf_counter()
            set_train_mode(self.model, self.frozen and cycle > 0)
            total = torch.zeros((), dtype=torch.float64, device=self.device)
            count = 0
            aug = torch.Generator(device=self.device)
            aug.manual_seed(self.cfg.train.seed * SEED_STRIDE + self.epoch)
            for batch in self.train_loader.batches(self.epoch):
                batch = self._augment(batch, aug)
                inp = self._drop_priors(model_inputs(batch, self.norm), aug)
                loss = train_step(net, self.model, opt, inp, cycle, grad_clip=self.cfg.train.grad_clip,
                                  frozen_attitude=self.frozen and cycle > 0, nll=nll)
                total += loss.double() * len(inp)
                count += len(inp)
                self.step += 1
                done_steps += 1
                if report is not None:
                    report(done_steps, total_steps)
            train_sum, train_n = self.dist.sum(total, torch.tensor(float(count)))
            v, v_true, v_nll, v_n = self.dist.sum(*evaluate(self.model, self.val_loader, self.norm,
                                                            cycle))
            self.epoch += 1
            seconds = time.perf_counter() - started
            self.seconds += seconds
            row = {"epoch": self.epoch, "cycle": cycle,
                   "objective": _objective(cycle, nll), "train_loss": train_sum / train_n,
                   "val_loss": v / v_n, "val_loss_true_prior": None if cycle == 0 else v_true / v_n,
                   "val_nll": v_nll / v_n if math.isfinite(v_nll) else None,
                   "steps": self.step, "seconds": seconds}
            self.history.append(row)
            improved = cycle > 0 and math.isfinite(row["val_loss"]) and (
                nll or not self.cfg.model.covariance) and (
                self.best_val is None or row["val_loss"] < self.best_val)
            if improved:
                self.best_val, self.best_epoch = row["val_loss"], self.epoch
            if self.dist.main:
                self._write(stage, opt, cycle, improved)
            self.dist.barrier()
            if self.log:
                self.log(self._line(row, improved))

    def _line(self, row: dict[str, Any], improved: bool) -> str:
        head = f"epoch {row['epoch']}/{len(self.plan)} cycle {row['cycle']}"
        if row["cycle"] == 0:
            body = f"attitude train {row['train_loss']:.4f} rad  val {row['val_loss']:.4f} rad"
        else:
            train = (f"train nll {row['train_loss']:.4f}" if row["objective"] == names.OBJECTIVE_NLL
                     else f"train {row['train_loss']:.5f} m2")
            body = (f"{train}  val {row['val_loss']:.5f} m2 "
                    f"(true priors {row['val_loss_true_prior']:.5f})")
            if row["val_nll"] is not None:
                body += f"  val nll {row['val_nll']:.4f}"
        return f"{head}  {body}  {row['seconds']:.1f} s{'  best' if improved else ''}"

    def _augment(self, batch: Batch, generator: torch.Generator) -> Batch:
        t = self.cfg.train
        if not (t.augment_yaw or t.augment_gyro_bias_dps > 0.0 or t.augment_lag_samples > 0
                or t.augment_hard_iron_ut > 0.0):
            return batch
        inputs, pos, quat = frames.augment(batch.inputs, batch.pos, batch.quat, yaw=t.augment_yaw,
                                           gyro_bias_dps=t.augment_gyro_bias_dps,
                                           lag_samples=t.augment_lag_samples,
                                           hard_iron_ut=t.augment_hard_iron_ut,
                                           generator=generator)
        return Batch(inputs, pos, quat, batch.index)

    def _drop_priors(self, inp: ModelInputs, generator: torch.Generator) -> ModelInputs:
        p = self.cfg.train.prior_dropout
        if p <= 0.0 or inp.prior is None:
            return inp
        keep = (torch.rand((len(inp), 1, 1), generator=generator, device=self.device) >= p)
        return ModelInputs(inp.imu, inp.target, inp.prior * keep.to(inp.prior.dtype), inp.quat)

    # -- the run folder --

    def _write(self, stage: str, opt: torch.optim.Optimizer, cycle: int, improved: bool) -> None:
        state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        common = {"format": CHECKPOINT_FORMAT, "version": self.version, "model_kind": self.kind,
                  "split": self.split, "model_args": self.model.model_args(), "config": self.cfg.to_dict(),
                  "features": self.features, "norm": self.norm.to_dict(), "model": state}
        if improved:
            runs.write_pt(self.rdir / names.RUN_BEST, {**common, "epoch": self.epoch, "cycle": cycle,
                                                       "val_loss": self.best_val})
        rng: dict[str, Any] = {"torch": torch.get_rng_state(), "cuda": None}
        if self.device.type == "cuda":
            rng["cuda"] = torch.cuda.get_rng_state(self.device)
        runs.write_pt(self.rdir / names.RUN_CHECKPOINT, {
            **common, "optimizer": opt.state_dict(), "stage": stage, "epoch": self.epoch, "cycle": cycle,
            "step": self.step, "best_val_loss": self.best_val, "best_epoch": self.best_epoch, "rng": rng,
            "history": self.history, "created": self.created, "seconds": self.seconds,
        })
        runs.write_history(self.rdir / names.RUN_HISTORY, self.history)
        runs.write_info(self.rdir / names.RUN_INFO, self._info())

    def _info(self) -> RunInfo:
        m = self.meta
        return RunInfo(
            version=self.version,
            model=self.kind,
            split=self.split,
            split_sql_sha256=m.get("sql_sha256"),
            table_hashes=m.get("tables"),
            window=m.get("window"),
            stride=m.get("stride"),
            features=self.features,
            input_frame=self.cfg.train.input_frame,
            magnetic_field=self.field,
            config=self.cfg.to_dict(),
            norm=self.norm.to_dict(),
            n_train=self.n_train,
            n_val=self.n_val,
            code_version=riotlog.__version__,
            git_commit=self.commit,
            world_size=self.dist.world,
            device=str(self.device),
            epochs=self.epoch,
            epochs_planned=len(self.plan),
            cycle=self.plan[self.epoch - 1] if self.epoch else None,
            steps=self.step,
            best_val_loss=self.best_val,
            best_epoch=self.best_epoch,
            seconds=round(self.seconds, 3),
            created=self.created,
            updated=_now(),
        )

    def _summary(self) -> RunSummary:
        return RunSummary(self.version, self.rdir, self.kind, self.split, self.epoch, len(self.plan),
                          self.best_val, self.best_epoch, list(self.history), self.resumed_from,
                          self.dist.world, str(self.device), self.n_train, self.n_val)
