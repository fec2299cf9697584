"""The level frame: inputs that do not depend on the attitude's heading reference, targets
that turn back into the world, augmentations that keep the physics."""

from __future__ import annotations

import numpy as np
import torch
import pytest

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import heading
from riotlog.train import frames


def _windows(n: int = 5, T: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    att = geometry.unit(rng.normal(size=(n, T, 4)))
    inputs = rng.normal(size=(n, T, 9)).astype(np.float32)
    pos = np.cumsum(rng.normal(0, 0.01, (n, T, 3)), axis=1) + rng.normal(size=(n, 1, 3))
    quat = geometry.canonical(geometry.unit(rng.normal(size=(n, T, 4))))[0]
    return inputs, att, pos.astype(np.float32), quat.astype(np.float32)


def test_targets_turn_back_into_the_world_relative_positions():
    inputs, att, pos, quat = _windows()
    _, rel, _ = frames.level_windows(inputs, att, pos, quat)
    psi = frames.phone_heading(quat[:, 0])
    back = frames.rotate_z(rel.astype(np.float64), psi[:, None])
    np.testing.assert_allclose(back, pos - pos[:, :1], atol=1e-5)


def test_inputs_do_not_depend_on_the_attitude_heading_reference():
    inputs, att, pos, quat = _windows(seed=1)
    turned = geometry.quat_mul(geometry.axis_angle_quat("z", 1.234), att)  # another yaw origin
    a, _, _ = frames.level_windows(inputs, att, pos, quat)
    b, _, _ = frames.level_windows(inputs, turned, pos, quat)
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_a_walk_turned_in_the_world_gives_the_same_targets():
    inputs, att, pos, quat = _windows(seed=2)
    rz = geometry.axis_angle_quat("z", -0.7)
    pos2 = frames.rotate_z(pos.astype(np.float64), np.full(pos.shape[:2], -0.7)).astype(np.float32)
    quat2 = geometry.quat_mul(np.broadcast_to(rz, quat.shape), quat).astype(np.float32)
    _, a, qa = frames.level_windows(inputs, att, pos, quat)
    _, b, qb = frames.level_windows(inputs, att, pos2, quat2)
    np.testing.assert_allclose(a, b, atol=1e-4)
    np.testing.assert_allclose(np.abs((qa * qb).sum(-1)), 1.0, atol=1e-4)  # same attitudes


def test_the_walk_frame_is_the_level_frame_turned_by_the_walk_angle():
    inputs, att, pos, quat = _windows(seed=3)
    a = np.linspace(-2.0, 2.5, inputs.shape[0])
    x0, rel0, q0 = frames.level_windows(inputs, att, pos, quat)
    x1, rel1, q1 = frames.level_windows(inputs, att, pos, quat, a)
    turn = np.broadcast_to(-a[:, None], x0.shape[:2])
    np.testing.assert_allclose(x1, frames.rotate_z(x0.astype(np.float64), turn), atol=1e-4)
    np.testing.assert_allclose(rel1, frames.rotate_z(rel0.astype(np.float64), turn), atol=1e-4)
    rz = geometry.axis_angle_quat("z", -a)[:, None, :]
    np.testing.assert_allclose(np.abs((geometry.quat_mul(np.broadcast_to(rz, q0.shape), q0)
                                       * q1).sum(-1)), 1.0, atol=1e-4)
    # and the targets turn back into the world by the phone's heading plus the angle
    back = frames.rotate_z(rel1.astype(np.float64), (frames.phone_heading(quat[:, 0]) + a)[:, None])
    np.testing.assert_allclose(back, pos - pos[:, :1], atol=1e-5)


def test_the_walk_hint_is_a_level_frame_vector_turned_like_the_imu():
    inputs, att, pos, quat = _windows(seed=4)
    a = np.linspace(-1.0, 3.0, inputs.shape[0])
    x0, rel0, _ = frames.level_windows(inputs[..., :6], att, pos, quat)
    x1, rel1, _ = frames.level_windows(inputs[..., :6], att, pos, quat, hint=a)
    assert x1.shape[-1] == 9
    np.testing.assert_allclose(x1[..., :6], x0, atol=1e-6)
    np.testing.assert_allclose(rel1, rel0, atol=1e-6)
    np.testing.assert_allclose(x1[:, 0, 6:], np.c_[np.cos(a), np.sin(a), np.zeros_like(a)], atol=1e-5)
    # later samples: turned by the phone's heading change since the window's start
    u, h = frames.tilted(inputs[..., :6], att)
    d = a[:, None] + h - h[:, :1]
    np.testing.assert_allclose(x1[..., 6], np.cos(d), atol=1e-4)
    np.testing.assert_allclose(x1[..., 7], np.sin(d), atol=1e-4)


def test_the_walk_angle_points_where_a_synthetic_walker_goes():
    """A phone held level, turned 60° from the walking direction: the body bobs forwards and
    back along the walk at the step rate (decelerating after the vertical peak), the walk
    angle finds the walking direction in the phone's frame."""
    t = np.arange(3000) * 0.01
    f = 2.0 * np.pi * 1.8 * t
    fwd, up_ = 1.5 * np.sin(f - 0.9), 9.81 + 2.0 * np.sin(f)  # forward lags the vertical
    walk = np.radians(60.0)  # the walking direction in the phone's level frame
    accel = np.column_stack([fwd * np.cos(walk), fwd * np.sin(walk), up_])
    att = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))  # level, no tilt
    a = frames.walk_angle((t * 1e9).astype(np.int64), accel, att)
    err = np.degrees(np.angle(np.exp(1j * (a - walk))))
    assert abs(err) < 5.0 or abs(abs(err) - 180.0) < 5.0  # the axis, whatever the sign rule


def test_the_first_input_vector_is_the_tilted_body_vector():
    """At the window's start the frame is the phone's own heading: only the tilt is removed."""
    inputs, att, pos, quat = _windows(seed=3)
    x, _, _ = frames.level_windows(inputs, att, pos, quat)
    h = geometry.heading(att[:, 0])
    tilt = geometry.quat_mul(geometry.axis_angle_quat("z", -h), att[:, 0])
    np.testing.assert_allclose(x[:, 0, :3], geometry.rotate(tilt, inputs[:, 0, :3]), atol=1e-5)


def test_heading_of_the_phone_comes_from_the_marker_less_its_rotation():
    q_phone = geometry.axis_angle_quat("z", np.array([0.3]))
    q_marker = heading.marker_attitude(q_phone)
    np.testing.assert_allclose(frames.phone_heading(q_marker), [0.3], atol=1e-9)


def test_yaw_augmentation_turns_inputs_and_targets_alike():
    g = torch.Generator().manual_seed(0)
    inputs = torch.randn(4, 10, 9)
    pos = torch.randn(4, 10, 3)
    x, p, _ = frames.augment(inputs, pos, None, yaw=True, gyro_bias_dps=0.0, generator=g)
    # lengths of every 3-vector kept, and the angle between gyro and position vectors too
    np.testing.assert_allclose(x.reshape(4, 10, 3, 3).norm(dim=-1), inputs.reshape(4, 10, 3, 3).norm(dim=-1),
                               rtol=1e-5)
    dot = lambda a, b: (a[..., :2] * b[..., :2]).sum(-1)  # noqa: E731
    np.testing.assert_allclose(dot(x[..., :3], p), dot(inputs[..., :3], pos), rtol=1e-4, atol=1e-5)
    assert not torch.allclose(x, inputs)
    x2, _, _ = frames.augment(inputs, pos, None, yaw=False, gyro_bias_dps=1.0,
                              generator=torch.Generator().manual_seed(0))
    bias = x2[..., :3] - inputs[..., :3]
    assert torch.allclose(bias, bias[:, :1].expand_as(bias), atol=1e-6)  # one bias a window
    assert torch.equal(x2[..., 3:], inputs[..., 3:])


def test_lag_and_hard_iron_augmentations():
    """The lag shifts a window's inputs as a whole against its targets by a whole number of
    samples within the bound; the hard-iron offset moves the magnetometer columns only, by
    one constant vector a window."""
    g = torch.Generator().manual_seed(1)
    steps = torch.arange(20, dtype=torch.float32)
    inputs = steps[None, :, None].expand(64, 20, 9).clone()  # every column = the step index
    pos = torch.randn(64, 20, 3)
    x, p, _ = frames.augment(inputs, pos, None, yaw=False, gyro_bias_dps=0.0, generator=g,
                             lag_samples=3)
    assert torch.equal(p, pos)
    middle = x[:, 5:15, 0] - steps[5:15]  # away from the clamped edges: the shift itself
    shift = middle[:, :1]
    assert torch.equal(middle, shift.expand_as(middle))
    assert set(shift.flatten().tolist()) <= {-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0}
    assert len(set(shift.flatten().tolist())) > 3  # the lag varies between windows
    assert x.min() >= 0 and x.max() <= 19  # the edge sample repeated, nothing from outside

    inputs = torch.randn(8, 20, 9)
    x, _, _ = frames.augment(inputs, pos[:8], None, yaw=False, gyro_bias_dps=0.0,
                             generator=torch.Generator().manual_seed(2), hard_iron_ut=10.0)
    assert torch.equal(x[..., :6], inputs[..., :6])
    off = x[..., 6:9] - inputs[..., 6:9]
    assert torch.allclose(off, off[:, :1].expand_as(off), atol=1e-5)
    assert 3.0 < off[:, 0].std().item() < 20.0
    with pytest.raises(RiotlogError, match="no magnetometer"):
        frames.augment(inputs[..., :6], pos[:8], None, yaw=False, gyro_bias_dps=0.0,
                       generator=g, hard_iron_ut=1.0)


def test_the_augmentations_quaternion_product_is_geometrys_on_tensors():
    """augment turns the attitudes with geometry.quat_mul on torch tensors (stack=torch.stack):
    the numpy product's values, on many random draws, in float64 and float32."""
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(2, 64, 50, 4))
    want = geometry.quat_mul(a, b)
    got = geometry.quat_mul(torch.from_numpy(a), torch.from_numpy(b), stack=torch.stack)
    assert isinstance(got, torch.Tensor)
    np.testing.assert_array_equal(got.numpy(), want)
    got32 = geometry.quat_mul(torch.from_numpy(a).float()[:, :1].expand(-1, 50, -1),
                              torch.from_numpy(b).float(), stack=torch.stack)
    np.testing.assert_allclose(got32.numpy(), geometry.quat_mul(np.broadcast_to(a[:, :1], a.shape), b),
                               rtol=1e-5, atol=1e-5)
