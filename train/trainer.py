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

Losses: the paper's position MSE (m^2) in cycles 1 and 2; Adam (``lr``, ``weight_decay``),
gradient-norm clipping when ``grad_clip`` > 0. One optimizer a stage: a fresh Adam for the
attitude stage and one for the position stage (cycles 1 and 2 share it). Batches of
``batch_size`` windows, shuffled per epoch, the last one shorter (every train window once
an epoch); ``num_workers`` is not used: a batch is an index_select of tensors already in
memory (:class:`~riotlog.train.data.WindowLoader`), with nothing left to parallelise.

Validation, after every epoch, over the whole val part: cycle 0 reports the quaternion
loss; cycles 1 and 2 report ``val_loss``, the position loss with estimated priors made as in
cycle 2 (the closest cheap proxy of recursive inference, and the same measure in both
cycles, so epochs compare), and ``val_loss_true_prior``, with true priors. ``best.pt``
keeps the weights of the cycle-1-or-2 epoch with the lowest ``val_loss``.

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

Run as a module for torchrun::

    torchrun --standalone --nproc_per_node 2 -m riotlog.train.trainer \\
        --lake LAKE --split NAME --model riot [--config FILE|BUILTIN] [--name V] [--resume]
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from riotlog.schemas import names
from riotlog.train import runs
from riotlog.train.config import MODEL_KINDS, RunConfig, builtin_config, load_config
from riotlog.train.data import (
    ModelInputs,
    NormStats,
    WindowLoader,
    model_inputs,
    n_features,
    part_labels,
    read_windows,
    shift_prior,
)
from riotlog.train.losses import position_loss, quaternion_loss_sign_invariant
from riotlog.train.models import OdometryModel, build_model
from torch import Tensor, nn

import riotlog
from riotlog.errors import RiotlogError

STAGE_ATTITUDE = "attitude"  #: cycle 0: ARIOT's attitude network on the quaternion loss
STAGE_POSITION = "position"  #: cycles 1 and 2: the position loss
CHECKPOINT_FORMAT = 1

#: TrainConfig fields that may change on --resume: the rest must equal the run's.
RESUMABLE_CHANGES = ("epochs_cycle1", "epochs_cycle2", "epochs_attitude", "device", "num_workers")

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


# -- the schedule and its steps -------------------------------------------------------------------


def schedule(cfg: RunConfig) -> list[int]:
    """The cycle of every epoch: ``[0] * epochs_attitude`` (ARIOT only) + ``[1] * ...`` + ``[2] * ...``."""
    t = cfg.train
    attitude = t.epochs_attitude if cfg.model.kind == "ariot" else 0
    return [0] * attitude + [1] * t.epochs_cycle1 + [2] * t.epochs_cycle2


def input_features(cfg: RunConfig) -> str:
    """The run's input feature set (riotlog.train.data.FEATURE_SETS): ``train.features`` if the
    config has that field, else ``imu9``."""
    return str(getattr(cfg.train, "features", names.FEATURES_IMU9))


def attitude_frozen(cfg: RunConfig) -> bool:
    """ARIOT's attitude network is frozen in cycles 1 and 2 when it had a stage of its own."""
    return cfg.model.kind == "ariot" and cfg.train.epochs_attitude > 0


def set_train_mode(model: OdometryModel, frozen_attitude: bool) -> None:
    model.train()
    if frozen_attitude:
        model.attitude.eval()  # type: ignore[union-attr]


@torch.no_grad()
def estimated_prior(model: OdometryModel, inp: ModelInputs, frozen_attitude: bool = False) -> Tensor:
    """Cycle 2's priors: the model once on the true priors, eval mode, detached, shifted a step."""
    was_training = model.training
    model.eval()
    est = model(inp.imu, inp.prior)["pos"]  # (B, T, 3)
    if was_training:
        set_train_mode(model, frozen_attitude)
    return shift_prior(est)  # (B, T, 3)


def step_loss(net: nn.Module, model: OdometryModel, inp: ModelInputs, cycle: int,
              frozen_attitude: bool = False) -> Tensor:
    """The training loss of one batch. ``net`` is what the gradient flows through (``model``,
    ``model.attitude`` in cycle 0, or a DDP wrapper of either); ``model`` the bare model."""
    if cycle == 0:
        assert inp.quat is not None, "cycle 0 needs the ground-truth attitude"
        return quaternion_loss_sign_invariant(net(inp.imu), inp.quat)  # rad
    prior = inp.prior if cycle == 1 else estimated_prior(model, inp, frozen_attitude)
    return position_loss(net(inp.imu, prior)["pos"], inp.target)  # m^2


def train_step(net: nn.Module, model: OdometryModel, opt: torch.optim.Optimizer, inp: ModelInputs,
               cycle: int, *, grad_clip: float = 0.0, frozen_attitude: bool = False) -> Tensor:
    """One optimizer step; returns the batch's loss, detached (no host sync)."""
    loss = step_loss(net, model, inp, cycle, frozen_attitude)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0.0:
        nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], grad_clip)
    opt.step()
    return loss.detach()


def trainable(model: OdometryModel, stage: str, frozen_attitude: bool) -> nn.Module:
    """The module a stage trains; sets ``requires_grad`` accordingly."""
    if stage == STAGE_ATTITUDE:
        model.requires_grad_(False)
        model.attitude.requires_grad_(True)  # type: ignore[union-attr]
        return model.attitude  # type: ignore[return-value]
    model.requires_grad_(True)
    if frozen_attitude:
        model.attitude.requires_grad_(False)  # type: ignore[union-attr]
    return model


def make_optimizer(module: nn.Module, cfg: RunConfig) -> torch.optim.Adam:
    params = [p for p in module.parameters() if p.requires_grad]
    return torch.optim.Adam(params, lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)


@torch.no_grad()
def evaluate(model: OdometryModel, loader: WindowLoader, norm: NormStats, cycle: int) -> tuple[Tensor, Tensor, Tensor]:
    """Sums over this rank's batches: (loss x windows, true-prior loss x windows, windows).

    Cycle 0: the quaternion loss (and NaN for the second). Cycles 1 and 2: the position loss
    with estimated priors, then with true priors.
    """
    was_training = model.training
    model.eval()
    device = loader.device
    total = torch.zeros((), dtype=torch.float64, device=device)
    total_true = torch.zeros((), dtype=torch.float64, device=device)
    count = 0
    for batch in loader.batches(0):
        inp = model_inputs(batch, norm)
        b = len(inp)
        if cycle == 0:
            assert inp.quat is not None
            total += quaternion_loss_sign_invariant(model.attitude(inp.imu), inp.quat).double() * b  # type: ignore[operator]
            total_true += float("nan")
        else:
            est = model(inp.imu, inp.prior)["pos"]  # (B, T, 3)
            total_true += position_loss(est, inp.target).double() * b
            total += position_loss(model(inp.imu, shift_prior(est))["pos"], inp.target).double() * b
        count += b
    if was_training:
        model.train()
    return total, total_true, torch.tensor(float(count), dtype=torch.float64, device=device)


# -- distributed ---------------------------------------------------------------------------------


@dataclass
class _Dist:
    """This process's place in a torchrun job (world 1 when not under one)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owned: bool = False
    reduce_device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        return self.rank == 0

    @classmethod
    def from_env(cls, device_spec: str) -> _Dist:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls()
        import torch.distributed as dist

        rank = int(os.environ.get("RANK", "0"))
        local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        cuda = _wants_cuda(device_spec)
        owned = False
        if not dist.is_initialized():
            if cuda:
                torch.cuda.set_device(local_rank)
            dist.init_process_group(backend="nccl" if cuda else "gloo")
            owned = True
        red = torch.device("cuda", local_rank) if dist.get_backend() == "nccl" else torch.device("cpu")
        return cls(rank=rank, world=dist.get_world_size(), local_rank=local_rank, owned=owned, reduce_device=red)

    def sum(self, *values: Tensor) -> list[float]:
        t = torch.stack([v.to(self.reduce_device, torch.float64) for v in values])
        if self.world > 1:
            import torch.distributed as dist

            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return [float(v) for v in t.tolist()]

    def barrier(self) -> None:
        if self.world > 1:
            import torch.distributed as dist

            dist.barrier()

    def wrap(self, module: nn.Module, device: torch.device) -> nn.Module:
        if self.world <= 1:
            return module
        from torch.nn.parallel import DistributedDataParallel as DDP

        ids = [device.index] if device.type == "cuda" else None
        # the only buffers are the constant position encodings: nothing to broadcast
        return DDP(module, device_ids=ids)

    def close(self) -> None:
        if self.owned:
            import torch.distributed as dist

            dist.destroy_process_group()
            self.owned = False


def _wants_cuda(spec: str) -> bool:
    return (spec == "auto" and torch.cuda.is_available()) or spec.startswith("cuda")


def resolve_device(spec: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA if available, else CPU; a bare ``cuda`` -> ``cuda:LOCAL_RANK``."""
    if spec == "auto":
        spec = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        device = torch.device(spec)
    except RuntimeError as exc:
        raise RiotlogError(f"config train.device {spec!r}: not a torch device ({exc})") from exc
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise RiotlogError(f"config train.device {spec!r}: CUDA is not available here")
        if device.index is None:
            device = torch.device("cuda", local_rank)
    return device


# -- configs and resume checks ---------------------------------------------------------------------


def resolve_config(model_kind: str, config: RunConfig | Path | str | None) -> RunConfig:
    """``config``: a RunConfig, a JSON file, a built-in's name ("riot-small"), or None for
    ``<model_kind>-small``. Its model kind must be ``model_kind``."""
    if config is None:
        cfg, source = builtin_config(f"{model_kind}-small"), f"built-in {model_kind}-small"
    elif isinstance(config, RunConfig):
        cfg, source = config, "the given config"
    else:
        path = Path(config)
        if isinstance(config, Path) or path.suffix == ".json" or path.exists():
            cfg, source = load_config(path), str(path)
        else:
            cfg, source = builtin_config(str(config)), f"built-in {config}"
    if cfg.model.kind != model_kind:
        raise RiotlogError(f"{source}: a config for model {cfg.model.kind!r}, not {model_kind!r}")
    return cfg


def _first_difference(a: Any, b: Any, prefix: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b)):
            d = _first_difference(a.get(key), b.get(key), f"{prefix}{key}.")
            if d is not None:
                return d
        return None
    return None if a == b else (prefix[:-1], a, b)


def check_resumable(saved: RunConfig, new: RunConfig, done_cycles: list[int], where: Path) -> None:
    """A config may resume a run if only epochs, device or num_workers differ and its
    schedule starts with the cycles of the epochs already done."""
    old, now = saved.to_dict(), new.to_dict()
    for key in RESUMABLE_CHANGES:
        old["train"].pop(key, None)
        now["train"].pop(key, None)
    diff = _first_difference(old, now)
    if diff is not None:
        key, a, b = diff
        raise RiotlogError(f"{where}: cannot resume with this config: {key} is {b!r}, the run's is {a!r} "
                           f"(only {', '.join('train.' + k for k in RESUMABLE_CHANGES)} may change)")
    plan = schedule(new)
    if plan[: len(done_cycles)] != done_cycles:
        raise RiotlogError(f"{where}: cannot resume with this config: the run has done {len(done_cycles)} "
                           f"epochs of cycles {_runs_of(done_cycles)}, and the config's schedule is "
                           f"{_runs_of(plan)}")


def _runs_of(cycles: list[int]) -> str:
    """``[1, 1, 2]`` -> ``"[cycle 1 x 2, cycle 2 x 1]"``."""
    from itertools import groupby

    return "[" + ", ".join(f"cycle {c} x {len(list(g))}" for c, g in groupby(cycles)) + "]"


def git_commit() -> str | None:
    """The commit of the source tree riotlog is imported from, if git tracks it (an editable
    install of a checkout); None for an installed package, or where git is missing."""
    here = Path(riotlog.__file__).resolve().parent
    try:
        tracked = subprocess.run(["git", "ls-files", "--error-unmatch", "__init__.py"], cwd=here,
                                 capture_output=True, text=True, timeout=5, check=False)
        if tracked.returncode != 0:
            return None
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                           timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    out = r.stdout.strip()
    return out if r.returncode == 0 and out else None


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


# -- the run ---------------------------------------------------------------------------------------


def train_run(lake: Path | str, split: str, model_kind: str, *,
              config: RunConfig | Path | str | None = None, name: str | None = None,
              resume: bool = False, progress: Progress | None = None,
              log: Callable[[str], None] | None = print) -> RunSummary:
    """Train ``model_kind`` on ``split`` of ``lake`` into ``LAKE/runs/<name>/``; see the module docstring.

    ``config``: a RunConfig, a JSON file, a built-in's name, or None (``<model_kind>-small``;
    with ``resume``, the run's own config). ``name``: the run's version, default
    ``<model_kind>-<split>``. ``resume``: continue ``checkpoint.pt`` to the configured
    epochs. ``progress(steps_done, steps_total)`` is called after every training step
    (default: a rich bar on stderr when it is a terminal); ``log`` gets one line an epoch
    (None: quiet). Under torchrun only rank 0 logs, shows progress and writes.

    Raises :class:`RiotlogError`, having written nothing, for a missing lake or split, a lake
    whose tables changed since the split was made, an empty train or val part, an existing
    run (without ``resume``), or, with ``resume``, a run of another model kind or split or a
    config that cannot continue it.
    """
    lake = Path(lake)
    if model_kind not in MODEL_KINDS:
        raise RiotlogError(f"unknown model {model_kind!r} (known: {', '.join(MODEL_KINDS)})")
    version = runs.check_version(name or f"{model_kind}-{split}")
    rdir = runs.run_dir(lake, version)
    if not lake.is_dir():
        raise RiotlogError(f"{lake}: no such lake (make one with riotlog ingest ROOT --lake {lake})")

    ckpt: dict[str, Any] | None = None
    if resume:
        cpath = rdir / names.RUN_CHECKPOINT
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
        check_resumable(saved, cfg, [int(r["cycle"]) for r in ckpt["history"]], cpath)
    else:
        if rdir.exists():
            raise RiotlogError(f"run {version} exists ({rdir}); use --resume or another --name")
        cfg = resolve_config(model_kind, config)

    features = input_features(cfg)
    if n_features(features) != cfg.model.n_features:
        raise RiotlogError(f"config model.n_features is {cfg.model.n_features}, but input features "
                           f"{features!r} are {n_features(features)} a step")
    plan = schedule(cfg)
    if not any(c > 0 for c in plan):
        raise RiotlogError("nothing to train: config train.epochs_cycle1 + train.epochs_cycle2 is 0")

    from riotlog import splits

    meta = splits.verify_split(lake, split)
    labels, _ = splits.load_split(lake, split)
    n_train = part_labels(labels, names.SPLIT_TRAIN).num_rows
    n_val = part_labels(labels, names.SPLIT_VAL).num_rows
    for part, n in ((names.SPLIT_TRAIN, n_train), (names.SPLIT_VAL, n_val)):
        if n == 0:
            raise RiotlogError(f"split {split} of {lake}: no window is labelled {part!r}; "
                               f"training needs {names.SPLIT_TRAIN} and {names.SPLIT_VAL} windows")

    dist = _Dist.from_env(cfg.train.device)
    try:
        return _Trainer(lake, split, version, cfg, features, meta, labels, ckpt, dist,
                        progress, log).run()
    finally:
        dist.close()


class _Trainer:
    """The state of one train_run call once its inputs are checked."""

    def __init__(self, lake: Path, split: str, version: str, cfg: RunConfig, features: str,
                 meta: dict[str, Any], labels: Any, ckpt: dict[str, Any] | None, dist: _Dist,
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
        train = read_windows(lake, labels, names.SPLIT_TRAIN, features=features, quat=need_quat)
        val = read_windows(lake, labels, names.SPLIT_VAL, features=features, quat=need_quat)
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
            self.history = [dict(r) for r in ckpt["history"]]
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
                torch.manual_seed(t.seed + dist.rank + 1_000_003 * self.epoch)
        elif not dist.main:
            torch.manual_seed(t.seed + dist.rank)
        self.resumed_from = self.epoch
        self.commit = git_commit()

    # -- the loop --

    def run(self) -> RunSummary:
        steps_per_epoch = len(self.train_loader)
        total_steps = steps_per_epoch * (len(self.plan) - self.epoch)
        if self.epoch >= len(self.plan) and self.log:
            self.log(f"run {self.version}: all {len(self.plan)} epochs done already")
        if not self.dist.main:
            self._loop(None, total_steps)
        elif self.progress is not None:
            self._loop(self.progress, total_steps)
        else:
            from riotlog import console

            with console.progress(f"train {self.version}", "steps") as bar:
                self._loop(bar.update, total_steps)
        return self._summary()

    def _loop(self, report: Progress | None, total_steps: int) -> None:
        stage: str | None = None
        net: nn.Module = self.model
        opt: torch.optim.Optimizer | None = None
        done_steps = 0
        while self.epoch < len(self.plan):
            cycle = self.plan[self.epoch]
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
            for batch in self.train_loader.batches(self.epoch):
                inp = model_inputs(batch, self.norm)
                loss = train_step(net, self.model, opt, inp, cycle, grad_clip=self.cfg.train.grad_clip,
                                  frozen_attitude=self.frozen and cycle > 0)
                total += loss.double() * len(inp)
                count += len(inp)
                self.step += 1
                done_steps += 1
                if report is not None:
                    report(done_steps, total_steps)
            train_sum, train_n = self.dist.sum(total, torch.tensor(float(count)))
            v, v_true, v_n = self.dist.sum(*evaluate(self.model, self.val_loader, self.norm, cycle))
            self.epoch += 1
            seconds = time.perf_counter() - started
            self.seconds += seconds
            row = {"epoch": self.epoch, "cycle": cycle, "train_loss": train_sum / train_n,
                   "val_loss": v / v_n, "val_loss_true_prior": None if cycle == 0 else v_true / v_n,
                   "steps": self.step, "seconds": seconds}
            self.history.append(row)
            improved = cycle > 0 and math.isfinite(row["val_loss"]) and (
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
            body = (f"train {row['train_loss']:.5f} m2  val {row['val_loss']:.5f} m2 "
                    f"(true priors {row['val_loss_true_prior']:.5f})")
        return f"{head}  {body}  {row['seconds']:.1f} s{'  best' if improved else ''}"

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
        runs.write_json(self.rdir / names.RUN_INFO, self._info())

    def _info(self) -> dict[str, Any]:
        m = self.meta
        return {
            "version": self.version,
            "model": self.kind,
            "split": self.split,
            "split_sql_sha256": m.get("sql_sha256"),
            "table_hashes": m.get("table_hashes", m.get("tables")),
            "window": m.get("window"),
            "stride": m.get("stride"),
            "features": self.features,
            "config": self.cfg.to_dict(),
            "norm": self.norm.to_dict(),
            "n_train": self.n_train,
            "n_val": self.n_val,
            "code_version": riotlog.__version__,
            "git_commit": self.commit,
            "world_size": self.dist.world,
            "device": str(self.device),
            "epochs": self.epoch,
            "epochs_planned": len(self.plan),
            "cycle": self.plan[self.epoch - 1] if self.epoch else None,
            "steps": self.step,
            "best_val_loss": self.best_val,
            "best_epoch": self.best_epoch,
            "seconds": round(self.seconds, 3),
            "created": self.created,
            "updated": _now(),
        }

    def _summary(self) -> RunSummary:
        return RunSummary(self.version, self.rdir, self.kind, self.split, self.epoch, len(self.plan),
                          self.best_val, self.best_epoch, list(self.history), self.resumed_from,
                          self.dist.world, str(self.device), self.n_train, self.n_val)


# -- python -m riotlog.train.trainer (for torchrun) --------------------------------------------


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m riotlog.train.trainer",
                                description="Train a model on a split (torchrun-ready; see riotlog train).")
    p.add_argument("--lake", required=True)
    p.add_argument("--split", required=True)
    p.add_argument("--model", required=True, choices=list(MODEL_KINDS))
    p.add_argument("--config", default=None, help="a JSON config file or a built-in's name (riot-small)")
    p.add_argument("--name", default=None, help="the run's version (default MODEL-SPLIT)")
    p.add_argument("--resume", action="store_true", help="continue the run's checkpoint.pt")
    a = p.parse_args(argv)
    try:
        s = train_run(Path(a.lake), a.split, a.model, config=a.config, name=a.name, resume=a.resume)
    except RiotlogError as e:
        print(f"riotlog: error: {e}", file=sys.stderr)
        return 1
    if s.world_size == 1 or int(os.environ.get("RANK", "0")) == 0:
        best = "none" if s.best_val_loss is None else f"{s.best_val_loss:.5f} m2 (epoch {s.best_epoch})"
        print(f"run {s.version}: {s.epochs}/{s.epochs_planned} epochs, best val loss {best}, in {s.run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = [
    "RunSummary",
    "attitude_frozen",
    "check_resumable",
    "estimated_prior",
    "evaluate",
    "input_features",
    "make_optimizer",
    "resolve_config",
    "resolve_device",
    "schedule",
    "set_train_mode",
    "step_loss",
    "train_run",
    "train_step",
    "trainable",
]
