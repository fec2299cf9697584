"""riotlog.train.losses: the paper's position MSE and Quaternion Loss, and the Gaussian NLL,
against known values."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from riotlog.train.losses import gaussian_nll, position_loss, quaternion_loss, quaternion_loss_sign_invariant


def about_z(angle: float) -> torch.Tensor:
    """Unit quaternion (w, x, y, z) of a rotation by ``angle`` radians about z."""
    return torch.tensor([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)], dtype=torch.float64)


IDENTITY = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
EPS_ANGLE = math.sqrt(2e-7)  # arccos(1 - 1e-7): what the clamp leaves at zero angle


# -- position ---------------------------------------------------------------------------------


def test_gaussian_nll_by_hand() -> None:
    """Two steps: errors (0, 0, 0) under variances (1, 1, 1) m², errors (1, 2, 3) m under
    (1, 4, 9) m²: 0.5 sum (log 2 pi var + e² / var) a step, the mean of the two."""
    pred = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]], dtype=torch.float64)
    target = torch.zeros_like(pred)
    var = torch.tensor([[[1.0, 1.0, 1.0], [1.0, 4.0, 9.0]]], dtype=torch.float64)
    step0 = 1.5 * math.log(2 * math.pi)
    step1 = 1.5 * math.log(2 * math.pi) + 0.5 * (math.log(1 * 4 * 9) + 1 / 1 + 4 / 4 + 9 / 9)
    assert gaussian_nll(pred, var, target).item() == pytest.approx((step0 + step1) / 2, rel=1e-12)
    # three times torch's element mean with the constant (full=True)
    assert gaussian_nll(pred, var, target).item() == pytest.approx(
        3 * F.gaussian_nll_loss(pred, target, var, full=True).item(), rel=1e-12)
    # with unit variance: half the position MSE plus the constant
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(4, 7, 3, generator=g), torch.randn(4, 7, 3, generator=g)
    assert gaussian_nll(a, torch.ones_like(a), b).item() == pytest.approx(
        position_loss(a, b).item() / 2 + 1.5 * math.log(2 * math.pi), rel=1e-6)


def test_gaussian_nll_trains_mean_and_variance_and_is_least_at_the_squared_error() -> None:
    pred = torch.tensor([[[0.5, -1.0, 2.0]]], requires_grad=True)
    var = torch.tensor([[[0.1, 2.0, 3.0]]], requires_grad=True)
    target = torch.zeros(1, 1, 3)
    gaussian_nll(pred, var, target).backward()
    assert (pred.grad != 0).all() and (var.grad != 0).all()
    # d/dvar 0.5 (log var + e²/var) = 0.5 (1/var - e²/var²): 0 where var = e²
    e2 = torch.tensor([[[0.25, 1.0, 4.0]]], requires_grad=True)
    gaussian_nll(pred.detach(), e2, target).backward()
    assert torch.allclose(e2.grad, torch.zeros(1, 1, 3), atol=1e-7)
    with pytest.raises(ValueError, match="differ"):
        gaussian_nll(torch.zeros(2, 3, 3), torch.ones(2, 3, 1), torch.zeros(2, 3, 3))


def test_position_loss_sums_xyz_and_averages_batch_and_time() -> None:
    pred = torch.zeros(2, 5, 3)
    target = torch.ones(2, 5, 3)
    assert position_loss(pred, target).item() == pytest.approx(3.0)
    target = torch.zeros(2, 5, 3)
    target[0, 0] = torch.tensor([3.0, 4.0, 0.0])  # one error of 5 m among 10 steps
    assert position_loss(pred, target).item() == pytest.approx(25.0 / 10)


def test_position_loss_is_three_times_torch_mse() -> None:
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(4, 7, 3, generator=g), torch.randn(4, 7, 3, generator=g)
    assert position_loss(a, b).item() == pytest.approx(3 * F.mse_loss(a, b).item(), rel=1e-6)


def test_position_loss_refuses_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="differ"):
        position_loss(torch.zeros(2, 5, 3), torch.zeros(2, 4, 3))


# -- quaternion ---------------------------------------------------------------------------------


def test_quarter_turn_about_z_is_half_the_angle() -> None:
    """The paper's formula gives the angle between 4-vectors: 45°, for a 90° rotation."""
    loss = quaternion_loss(IDENTITY[None], about_z(math.pi / 2)[None])
    assert loss.item() == pytest.approx(math.pi / 4, abs=1e-9)


def test_identical_quaternions_score_about_zero() -> None:
    q = F.normalize(torch.tensor([[0.3, -0.5, 0.7, 0.2]], dtype=torch.float64), dim=-1)
    assert quaternion_loss(q, q).item() == pytest.approx(EPS_ANGLE, abs=1e-6)
    assert quaternion_loss(q, q).item() < 1e-3
    q32 = q.float()
    assert quaternion_loss(q32, q32).item() < 1e-3


def test_q_and_minus_q_score_pi_minus_the_angle() -> None:
    """Same attitude, yet the paper's loss is not sign-invariant."""
    q = about_z(0.4)[None]
    assert quaternion_loss(q, -q).item() == pytest.approx(math.pi - EPS_ANGLE, abs=1e-6)
    theta = quaternion_loss(IDENTITY[None], q).item()
    assert theta == pytest.approx(0.2, abs=1e-9)
    assert quaternion_loss(IDENTITY[None], -q).item() == pytest.approx(math.pi - theta, abs=1e-9)


def test_inputs_are_normalised_first() -> None:
    a, b = IDENTITY[None] * 3.0, about_z(math.pi / 2)[None] * 0.1
    assert quaternion_loss(a, b).item() == pytest.approx(math.pi / 4, abs=1e-9)


def test_mean_over_batch_and_time() -> None:
    angles = torch.tensor([[0.2, 0.6], [1.0, 1.4], [0.0, 2.0]], dtype=torch.float64)  # rotation angles
    q2 = torch.stack([torch.stack([about_z(a.item()) for a in row]) for row in angles])  # (3, 2, 4)
    q1 = IDENTITY.expand(3, 2, 4)
    half = (angles / 2).clamp(min=EPS_ANGLE)
    assert quaternion_loss(q1, q2).item() == pytest.approx(half.mean().item(), abs=1e-6)


def test_sign_invariant_variant() -> None:
    q = about_z(0.4)[None]
    assert quaternion_loss_sign_invariant(q, -q).item() == pytest.approx(EPS_ANGLE, abs=1e-6)
    quarter = about_z(math.pi / 2)[None]
    assert quaternion_loss_sign_invariant(IDENTITY[None], -quarter).item() == pytest.approx(math.pi / 4, abs=1e-9)


@pytest.mark.parametrize("loss_fn", [quaternion_loss, quaternion_loss_sign_invariant])
def test_gradients_stay_finite(loss_fn) -> None:  # type: ignore[no-untyped-def]
    q1 = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5], [0.0, 0.0, 0.0, 1.0]], requires_grad=True)
    q2 = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5001], [0.0, 0.0, 0.0, -1.0]])
    loss_fn(q1, q2).backward()
    assert q1.grad is not None and torch.isfinite(q1.grad).all()


def test_quaternion_loss_refuses_bad_shapes() -> None:
    with pytest.raises(ValueError, match="4"):
        quaternion_loss(torch.zeros(2, 3), torch.zeros(2, 3))
    with pytest.raises(ValueError):
        quaternion_loss(torch.zeros(2, 4), torch.zeros(3, 4))
