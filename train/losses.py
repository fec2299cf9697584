"""The RIOT paper's losses: position MSE and the Quaternion Loss.

Quaternions are (w, x, y, z) here, as everywhere in riotlog; the inner product is the same
in any component order, so the losses do not depend on it.
"""

from __future__ import annotations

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


__all__ = ["position_loss", "quaternion_loss", "quaternion_loss_sign_invariant"]
