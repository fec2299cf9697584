"""riotlog.geometry: CoreMotion's Euler angles as a quaternion, against the definition."""

from __future__ import annotations

import numpy as np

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
