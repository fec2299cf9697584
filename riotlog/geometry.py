"""Quaternion and rotation helpers on numpy arrays. Quaternions are (w, x, y, z)."""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) arrays."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def axis_angle_quat(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the x, y or z axis, (..., 4)."""
    half = np.asarray(angle, dtype=np.float64) / 2.0
    q = np.zeros(half.shape + (4,))
    q[..., 0] = np.cos(half)
    q[..., "xyz".index(axis) + 1] = np.sin(half)
    return q


def coremotion_quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """CoreMotion attitude as a quaternion: R = Rz(yaw) Rx(pitch) Ry(roll) (see OXIOD.md)."""
    return quat_mul(quat_mul(axis_angle_quat("z", yaw), axis_angle_quat("x", pitch)),
                    axis_angle_quat("y", roll))


def canonical(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions with w >= 0 (q and -q are the same rotation), and which were negated."""
    neg = q[..., 0] < 0
    return np.where(neg[..., None], -q, q), neg


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4): q v q*."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading (rad) of the body x axis in the world x-y plane."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors or quaternions (..., k) scaled to unit norm."""
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped into [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def heading(q: np.ndarray) -> np.ndarray:
    """(...,) rad in [-pi, pi): the heading of attitudes q (..., 4) body -> world (z up), the
    angle of the twist about world z in the swing-twist split ``q = Rz(heading) * S`` where
    S turns about a horizontal axis (the tilt: it takes the body's up vector to world z).

    No Euler angles: it is well defined with the body upright (pitch 90°, where Euler yaw
    is in gimbal lock) and singular only for the body exactly upside down. For two attitudes
    with the same tilt, the difference of their headings is the rotation about z between them.
    """
    q = np.asarray(q, dtype=np.float64)
    return wrap_angle(2.0 * np.arctan2(q[..., 3], q[..., 0]))


def tilt(up_body: np.ndarray) -> np.ndarray:
    """(..., 4) the shortest-arc rotation T with ``T up_body = world z``, for the body's up
    vectors (..., 3) (any positive length): the attitude with the given tilt and heading 0.
    With the body exactly upside down, a half turn about x."""
    u = unit(up_body)
    q = np.stack([1.0 + u[..., 2], u[..., 1], -u[..., 0], np.zeros(u.shape[:-1])], axis=-1)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    flip = n[..., 0] < 1e-9
    return np.where(flip[..., None], np.array([0.0, 1.0, 0.0, 0.0]), q / np.where(n > 0, n, 1.0))
