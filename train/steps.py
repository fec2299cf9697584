"""The steps of training: losses of a batch in each cycle, one optimizer step, the module a
stage trains, validation. See :mod:`riotlog.train.trainer` for the schedule they run in.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from riotlog.train.config import RunConfig
from riotlog.train.data import ModelInputs, NormStats, WindowLoader, model_inputs, shift_prior
from riotlog.train.losses import gaussian_nll, position_loss, quaternion_loss_sign_invariant
from riotlog.train.models import OdometryModel

STAGE_ATTITUDE = "attitude"  #: cycle 0: ARIOT's attitude network on the quaternion loss
STAGE_POSITION = "position"  #: cycles 1 and 2: the position loss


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
              frozen_attitude: bool = False, nll: bool = False) -> Tensor:
    """The training loss of one batch. ``net`` is what the gradient flows through (``model``,
    ``model.attitude`` in cycle 0, or a DDP wrapper of either); ``model`` the bare model.
    ``nll`` (cycles 1 and 2, a model with a covariance head): the Gaussian NLL of the
    positions under the predicted variance, which trains mean and variance, instead of the
    position MSE."""
    if cycle == 0:
        assert inp.quat is not None, "cycle 0 needs the ground-truth attitude"
        return quaternion_loss_sign_invariant(net(inp.imu), inp.quat)  # rad
    prior = inp.prior if cycle == 1 else estimated_prior(model, inp, frozen_attitude)
    out = net(inp.imu, prior)
    if nll:
        return gaussian_nll(out["pos"], out["pos_var"], inp.target)  # nats a step
    return position_loss(out["pos"], inp.target)  # m^2


def train_step(net: nn.Module, model: OdometryModel, opt: torch.optim.Optimizer, inp: ModelInputs,
               cycle: int, *, grad_clip: float = 0.0, frozen_attitude: bool = False,
               nll: bool = False) -> Tensor:
    """One optimizer step; returns the batch's loss, detached (no host sync)."""
    loss = step_loss(net, model, inp, cycle, frozen_attitude, nll)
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
def evaluate(model: OdometryModel, loader: WindowLoader, norm: NormStats,
             cycle: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Sums over this rank's batches: (loss x windows, true-prior loss x windows, NLL x
    windows, windows).

    Cycle 0: the quaternion loss (and NaN for the second and third). Cycles 1 and 2: the
    position loss with estimated priors, then with true priors, and the Gaussian NLL with
    estimated priors of a model with a covariance head (NaN for one without).
    """
    was_training = model.training
    model.eval()
    device = loader.device
    total = torch.zeros((), dtype=torch.float64, device=device)
    total_true = torch.zeros((), dtype=torch.float64, device=device)
    total_nll = torch.zeros((), dtype=torch.float64, device=device)
    count = 0
    for batch in loader.batches(0):
        inp = model_inputs(batch, norm)
        b = len(inp)
        if cycle == 0:
            assert inp.quat is not None
            total += quaternion_loss_sign_invariant(model.attitude(inp.imu), inp.quat).double() * b  # type: ignore[operator]
            total_true += float("nan")
            total_nll += float("nan")
        else:
            est = model(inp.imu, inp.prior)["pos"]  # (B, T, 3)
            total_true += position_loss(est, inp.target).double() * b
            out = model(inp.imu, shift_prior(est))
            total += position_loss(out["pos"], inp.target).double() * b
            total_nll += (gaussian_nll(out["pos"], out["pos_var"], inp.target).double() * b
                          if "pos_var" in out else float("nan"))
        count += b
    if was_training:
        model.train()
    return total, total_true, total_nll, torch.tensor(float(count), dtype=torch.float64, device=device)
