"""The RIOT paper's losses, position MSE and the Quaternion Loss, and the Gaussian negative
log-likelihood a covariance head is trained on (TLIO's, not the paper's).

Quaternions are (w, x, y, z) here, as everywhere in riotlog; the inner product is the same
in any component order, so the losses do not depend on it.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor


def position_loss(pred: Tensor, target: Tensor) -> Tensor:
    """The paper's MSE (equation losspos): ``1/(N T) sum_n sum_t ||p^_nt - p_nt||^2``.

    Squared Euclidean norm over the last axis (x, y, z: *summed*, not averaged), then the
    mean over every leading axis (batch N and time T for (N, T, 3) inputs). So it is 3 x
    ``F.mse_loss``. Units: m².
    """
    if pred.shape != target.shape:
        raise ValueError(f"position_loss: pred {tuple(pred.shape)} and target {tuple(target.shape)} differ")
    return (pred - target).square().sum(dim=-1).mean()


def gaussian_nll(pred: Tensor, var: Tensor, target: Tensor) -> Tensor:
    """The Gaussian negative log-likelihood of ``target`` under N(``pred``, diag(``var``)):
    ``1/(N T) sum_n sum_t sum_xyz 0.5 (log(2 pi var) + (p^ - p)^2 / var)``.

    ``pred`` and ``target`` (N, T, 3) m, ``var`` (N, T, 3) m², > 0 (the covariance head's
    ``"pos_var"``, floored). Summed over x, y, z like :func:`position_loss` (so it is the NLL
    of each step's 3-vector), then the mean over every leading axis. Units: nats a step, of
    a density in m^-3; the constant (1.5 log 2 pi = 2.757 for three axes) is included, so
    the value is the true NLL (it changes no gradient). It is 3 x
    ``F.gaussian_nll_loss(pred, target, var, full=True)``; with ``var`` fixed at 1 m² it is
    ``position_loss / 2`` plus that constant. Gradients reach the mean and the variance
    both (TLIO trains them so). Lower is better; it goes below 0 once the variances are
    small (a 1 cm standard deviation an axis fitted exactly gives -9.6).
    """
    if not (pred.shape == target.shape == var.shape):
        raise ValueError(f"gaussian_nll: pred {tuple(pred.shape)}, var {tuple(var.shape)} and "
                         f"target {tuple(target.shape)} differ")
    nll = 0.5 * (torch.log(2.0 * math.pi * var) + (pred - target).square() / var)  # (N, T, 3)
    return nll.sum(dim=-1).mean()


def quaternion_loss(q1: Tensor, q2: Tensor, eps: float = 1e-7) -> Tensor:
    """The paper's Quaternion Loss: the mean of ``arccos(clamp(<q1, q2>, -1 + eps, 1 - eps))``.

    Both inputs are normalised first (the paper's cos(theta) divides by both norms; its
    loss formula then uses the bare inner product, which is the same for unit quaternions).
    The mean is over every leading axis (the paper's batch of N; batch and time for
    (N, T, 4) inputs). Radians.

    As written this is the angle between the two 4-vectors, which is HALF the rotation
    angle between the attitudes: identity against a 90° turn about z gives pi/4, not pi/2.
    And it is not sign-invariant: q and -q are the same attitude, yet
    ``quaternion_loss(q, -q)`` is pi - eps-ish, and in general -q scores pi - theta. The
    paper relies on quaternions with w >= 0 (riotlog canonicalises its ground truth so);
    see :func:`quaternion_loss_sign_invariant` for the version that does not care.

    The clamp keeps arccos finite, and it also zeroes the gradient where |<q1, q2>| is
    within eps of 1 (in float32, 1 - 1e-7 rounds to 1 - 1.19e-7); just inside, the
    gradient is large (1 / sqrt(1 - x²) ~ 2e3).
    """
    dot = _unit_dot(q1, q2)  # (...,)
    return torch.acos(dot.clamp(-1.0 + eps, 1.0 - eps)).mean()


def quaternion_loss_sign_invariant(q1: Tensor, q2: Tensor, eps: float = 1e-7) -> Tensor:
    """Like :func:`quaternion_loss` with ``|<q1, q2>|``: q and -q score the same.

    The mean of ``arccos(min(|<q1, q2>|, 1 - eps))``: still half the rotation angle, so in
    [0, pi/2]; twice it is the rotation angle between the two attitudes. Not the paper's.
    """
    dot = _unit_dot(q1, q2).abs()  # (...,)
    return torch.acos(dot.clamp(max=1.0 - eps)).mean()


def _unit_dot(q1: Tensor, q2: Tensor) -> Tensor:
    if q1.shape != q2.shape or q1.shape[-1] != 4:
        raise ValueError(
            f"quaternion loss: expected two (..., 4) tensors of one shape, got {tuple(q1.shape)} and {tuple(q2.shape)}"
        )
    return (F.normalize(q1, dim=-1) * F.normalize(q2, dim=-1)).sum(dim=-1)


__all__ = ["gaussian_nll", "position_loss", "quaternion_loss", "quaternion_loss_sign_invariant"]
