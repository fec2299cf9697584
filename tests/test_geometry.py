"""riotlog.geometry: CoreMotion's Euler angles as a quaternion, against the definition."""

from __future__ import annotations

import numpy as np
import pytest

from riotlog import geometry


def _matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of one unit quaternion (w, x, y, z): columns are the images of the axes."""
    return np.column_stack([geometry.rotate(q[None, :], e[None, :])[0] for e in np.eye(3)])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_coremotion_quat_is_the_product_of_its_axis_rotations() -> None:
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.uniform(-4.0, 4.0, (3, 1000))
    q = geometry.coremotion_quat(roll, pitch, yaw)
    product = geometry.quat_mul(geometry.quat_mul(geometry.axis_angle_quat("z", yaw),
                                                  geometry.axis_angle_quat("x", pitch)),
                                geometry.axis_angle_quat("y", roll))
    np.testing.assert_allclose(q, product, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    for i in range(0, 1000, 97):  # R = Rz(yaw) Rx(pitch) Ry(roll), as OXIOD.md has it
        np.testing.assert_allclose(_matrix(q[i]), _rz(yaw[i]) @ _rx(pitch[i]) @ _ry(roll[i]),
                                   atol=1e-12)


def test_coremotion_quat_takes_scalars() -> None:
    q = geometry.coremotion_quat(0.0, 0.0, np.pi / 2)
    assert q.shape == (4,)
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)], atol=1e-15)


def _random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4): unit quaternions, some scaled (the product is bilinear, not only for unit ones)."""
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True) * rng.uniform(0.5, 2.0, (n, 1))


def test_quat_mul_composes_rotations_as_their_matrices_do() -> None:
    rng = np.random.default_rng(1)
    a, b = _random_quats(rng, 200), _random_quats(rng, 200)
    a, b = a / np.linalg.norm(a, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True)
    ab = geometry.quat_mul(a, b)
    for i in range(0, 200, 7):
        np.testing.assert_allclose(_matrix(ab[i]), _matrix(a[i]) @ _matrix(b[i]), atol=1e-12)


def test_synth_motions_component_major_products_agree_with_quat_mul() -> None:
    """ingest.synth_motion keeps its own in-place qmul (and qmul_z, a turn about z) for speed:
    the same products, bit for bit, on many random draws, in each shape it accepts."""
    from riotlog.ingest import synth_motion as sm

    rng = np.random.default_rng(2)
    for n in (1, 2, 17, 5000):
        a, b = _random_quats(rng, n), _random_quats(rng, n)
        want = geometry.quat_mul(a, b)
        np.testing.assert_array_equal(sm.qmul(a.T, b.T), want.T)
        np.testing.assert_array_equal(sm.qmul(a[0], b.T), geometry.quat_mul(a[:1], b).T)
        np.testing.assert_array_equal(sm.qmul(a.T, b[0]), geometry.quat_mul(a, b[:1]).T)
        np.testing.assert_array_equal(sm.qmul(a[0], b[0]), want[0])
        angle = rng.uniform(-4.0, 4.0, n)
        turned = sm.qmul_z(np.sin(angle / 2), np.cos(angle / 2), b.T)
        np.testing.assert_allclose(turned, geometry.quat_mul(geometry.axis_angle_quat("z", angle), b).T,
                                   rtol=0, atol=1e-15)


# --- the direction of travel ------------------------------------------------------------------
def _walk(yaw_deg: float, n: int = 500, speed: float = 1.0):
    t = np.arange(n, dtype=np.int64) * 10_000_000
    d = np.radians(yaw_deg)
    s = speed * t / 1e9
    return t, np.column_stack([s * np.cos(d), s * np.sin(d), np.full(n, 1.2)])


def test_travel_yaw_defaults_are_the_names():
    from riotlog.schemas import names

    assert geometry.TRAVEL_WINDOW_S == names.TRAVEL_WINDOW_S
    assert geometry.TRAVEL_MIN_SPEED_M_S == names.TRAVEL_MIN_SPEED_M_S


def test_travel_yaw_of_a_straight_walk_and_its_quaternion():
    t, pos = _walk(120.0)
    yaw = geometry.travel_yaw(t, pos)
    assert np.allclose(yaw, np.radians(120.0))
    q = geometry.yaw_quat(yaw)
    assert q.shape == (500, 4)
    x = geometry.rotate(q, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(x, [np.cos(np.radians(120)), np.sin(np.radians(120)), 0.0])


def test_travel_yaw_is_the_last_second_and_holds_when_standing():
    # 2 s east, a 90° turn, 2 s north, then standing 3 s
    t = np.arange(700, dtype=np.int64) * 10_000_000
    pos = np.zeros((700, 3))
    pos[:200, 0] = np.arange(200) / 100.0
    pos[200:400, 0] = 2.0
    pos[200:400, 1] = np.arange(200) / 100.0
    pos[400:] = pos[399]
    yaw = np.degrees(geometry.travel_yaw(t, pos))
    assert np.allclose(yaw[:200], 0.0)
    # 0.5 s after the turn: half a second each way over the last second: 45°
    assert yaw[250] == pytest.approx(45.0, abs=1.0)
    assert np.allclose(yaw[300:400], 90.0)
    # standing: the displacement over the last second falls under 0.2 m/s, the last kept
    assert np.allclose(yaw[400:], yaw[479]) and yaw[479] == pytest.approx(90.0, abs=1e-9)


def test_travel_yaw_before_the_first_movement_and_never_moving():
    t, pos = _walk(-30.0, n=600)
    pos[:300] = pos[0]  # standing for 3 s, then walking
    pos[300:] -= pos[300] - pos[0]
    yaw = np.degrees(geometry.travel_yaw(t, pos))
    assert np.allclose(yaw, -30.0)  # before the first movement: its direction
    still = np.tile([1.0, 2.0, 1.0], (300, 1))
    q0 = geometry.axis_angle_quat("z", np.radians(70.0))
    assert np.allclose(geometry.travel_yaw(t[:300], still, np.tile(q0, (300, 1))),
                       np.radians(70.0))
    assert np.allclose(geometry.travel_yaw(t[:300], still), 0.0)  # no attitude: x
    assert geometry.travel_yaw(t[:0], still[:0]).shape == (0,)


def test_travel_yaw_ignores_height_and_nan():
    t, pos = _walk(10.0)
    pos[:, 2] = np.sin(np.arange(500))  # bobbing up and down
    pos[250:260] = np.nan
    yaw = np.degrees(geometry.travel_yaw(t, pos))
    assert np.isfinite(yaw).all() and np.allclose(yaw, 10.0)
