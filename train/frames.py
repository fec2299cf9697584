"""The frame a model sees its inputs and predicts its outputs in.

``body`` (the paper's, literal): the IMU as the phone measures it, positions in the world
(Vicon) frame, re-referenced to the window's first one. The network must find the world
heading from phone-frame IMU alone.

``level`` (heading-agnostic): window w, starting at sample s, is expressed in ``F_s``, the
gravity-aligned frame that keeps the phone's own heading at s (z up, x-y turned with the
phone about z). Each IMU vector v(t) of the window becomes ``Rz(h(t) - h(s)) T(t) v(t)``,
where ``A(t) = Rz(h(t)) T(t)`` splits the attitude A (CoreMotion's, or one derived from the
sensors) into heading h (the twist about z, :func:`riotlog.geometry.heading`) and tilt T:
the relative heading within one window comes from A, whose absolute heading (arbitrary for
CoreMotion) cancels. The targets and the priors are the window's positions relative to its
first, turned by ``Rz(-psi(s))``, psi the phone's world heading at s: from the ground truth
in training (the marker's attitude less the phone-to-marker rotation), from a heading
source at inference (:mod:`riotlog.odometry.heading`), which turns the outputs back into
the world with ``Rz(psi(s))``. The network learns speed and the walking direction relative
to the phone (the placement), not the room.

``walk``: the level frame turned further about z by ``a``, the sequence's walking direction
in the phone's level frame (:func:`walk_angle`: the principal axis of the horizontal specific
force with its sign from the gait phase, one angle a sequence, from the IMU alone), so that x
points roughly where the walker goes however the phone is carried. Inputs become
``Rz(h(t) - h(s) - a) T(t) v(t)``, targets and priors are turned by ``Rz(-psi(s) - a)`` and
outputs back by ``Rz(psi(s) + a)``. In the level frame the network must remember which way
the phone is carried (on the real corpus the walking direction relative to the phone is
-62° to 178° from recording to recording, two holdings of the same iPhone 95° and -50°); in
the walk frame it learns what is left (within ±10° of x for hand, trolley and device
recordings; 16-45° for handbags, whose gait sign can flip).
"""

from __future__ import annotations

import math

import numpy as np

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import heading as headings
from riotlog.schemas import names

FRAMES = (names.FRAME_INPUT_BODY, names.FRAME_INPUT_LEVEL, names.FRAME_INPUT_WALK)


def rotate_z(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Vectors (..., 3k) turned about z by ``angle`` (...,) rad, each 3-vector alike."""
    v = np.asarray(v)
    c = np.cos(angle)[..., None]
    s = np.sin(angle)[..., None]
    out = v.copy()
    x, y = v[..., 0::3], v[..., 1::3]
    out[..., 0::3] = c * x - s * y
    out[..., 1::3] = s * x + c * y
    return out


def tilted(vectors: np.ndarray, attitude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``T v`` (..., 3k) float32, h (...,) rad): the body vectors (gyro, accel, ...: 3k
    columns) rotated by the tilt of ``attitude`` (..., 4) (w, x, y, z) body -> its reference
    frame, and that attitude's heading h."""
    att = geometry.unit(np.asarray(attitude, dtype=np.float64))
    h = geometry.heading(att)
    tilt = geometry.quat_mul(geometry.axis_angle_quat("z", -h), att)  # Rz(-h) A = T
    v = np.asarray(vectors, dtype=np.float64)
    k = v.shape[-1] // 3
    parts = [geometry.rotate(tilt, v[..., 3 * i:3 * i + 3]) for i in range(k)]
    return np.concatenate(parts, axis=-1).astype(np.float32), h


def phone_heading(quat_marker: np.ndarray) -> np.ndarray:
    """(...,) rad: the phone's world heading from the marker's attitude (w, x, y, z)."""
    return geometry.heading(headings.phone_from_marker(np.asarray(quat_marker, np.float64)))


def walk_angle(t_ns: np.ndarray, accel: np.ndarray, attitude: np.ndarray | None,
               gyro: np.ndarray | None = None) -> float:
    """rad: the walk frame's turn for one sequence, its walking direction in the phone's level
    frame (:func:`riotlog.odometry.baselines.walking_direction`), tilt from CoreMotion's
    attitude (or, without one, from the accelerometer). IMU only: the same in training and at
    inference."""
    from riotlog.odometry import baselines

    acc = np.asarray(accel, dtype=np.float64)
    g = np.zeros_like(acc) if gyro is None else gyro
    up, _ = headings.body_up(t_ns, g, acc, attitude)
    return float(baselines.walking_direction(t_ns, acc, up))


def walk_vectors(angles: np.ndarray) -> np.ndarray:
    """(m, 3) float32: walking directions ``angles`` (m,) rad (:func:`walk_angle`) as unit
    vectors in the phone's level frame: the ``imu6+walk`` features' last three columns,
    appended after the tilt and turned into each window's frame like the IMU's."""
    a = np.asarray(angles, dtype=np.float64)
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1).astype(np.float32)


def walk_hint(angle: float, n: int) -> np.ndarray:
    """(n, 3) float32: one sequence's walking direction (:func:`walk_vectors`), a row a sample."""
    return np.repeat(walk_vectors(np.array([angle])), n, axis=0)


def level_windows(inputs: np.ndarray, att: np.ndarray, pos: np.ndarray,
                  quat: np.ndarray, walk: np.ndarray | None = None, *,
                  hint: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training windows in the level frame: ``inputs`` (n, T, 3k) body vectors, ``att``
    (n, T, 4) the phone's attitude, ``pos`` (n, T, 3) and ``quat`` (n, T, 4) the ground
    truth (world). Returns inputs (n, T, 3k), positions relative to the window's first
    (n, T, 3) and the marker's attitude (n, T, 4), all in each window's F_s; with ``walk``
    (n,) rad, each window's walk-frame turn (:func:`walk_angle` of its sequence), in the walk
    frame instead; with ``hint`` (n,) rad, each window's sequence's walking direction appended
    to the tilted inputs (:func:`walk_hint`) before they are turned."""
    u, h = tilted(inputs, att)
    if hint is not None:
        vec = walk_vectors(hint)[:, None, :]  # (n, 1, 3): constant over each window
        u = np.concatenate([u, np.broadcast_to(vec, (*u.shape[:2], 3))], axis=-1)
    a = np.zeros(h.shape[0]) if walk is None else np.asarray(walk, dtype=np.float64)
    x = rotate_z(u, h - h[:, :1] - a[:, None])
    psi = phone_heading(quat[:, 0]) + a  # (n,)
    rel = pos - pos[:, :1]
    turn = geometry.axis_angle_quat("z", -psi)[:, None, :]  # (n, 1, 4)
    q = geometry.canonical(geometry.quat_mul(np.broadcast_to(turn, quat.shape), quat))[0]
    return (x.astype(np.float32), rotate_z(rel, -psi[:, None]).astype(np.float32),
            q.astype(np.float32))


def augment(inputs, pos, quat, *, yaw: bool, gyro_bias_dps: float, generator,
            lag_samples: int = 0, hard_iron_ut: float = 0.0):
    """A training batch (torch tensors (B, T, F), (B, T, 3), (B, T, 4) | None) with, per window:

    - a random constant gyro bias (deg/s an axis, standard deviation ``gyro_bias_dps``) and
      a random constant hard-iron offset of the magnetometer (µT, ``hard_iron_ut``; the
      columns 6:9 of imu9 inputs), both approximated as constant in the level frame over
      one window (exact in the body frame);
    - the inputs shifted against the targets by a random whole number of samples in
      ``[-lag_samples, lag_samples]`` (the edge sample repeated): an IMU-ground-truth lag;
    - with ``yaw``, a turn about z by a random angle (the inputs' 3-vectors, the positions
      and the attitude alike: the same motion, the phone headed otherwise).

    The inputs are the raw features, before standardisation."""
    import torch

    b, steps = inputs.shape[0], inputs.shape[1]
    if gyro_bias_dps > 0.0:
        bias = torch.randn((b, 1, 3), generator=generator, device=inputs.device,
                           dtype=inputs.dtype) * math.radians(gyro_bias_dps)
        inputs = torch.cat([inputs[..., :3] + bias, inputs[..., 3:]], dim=-1)
    if hard_iron_ut > 0.0:
        if inputs.shape[-1] < 9:
            raise RiotlogError("augment_hard_iron_ut: the inputs have no magnetometer columns")
        off = torch.randn((b, 1, 3), generator=generator, device=inputs.device,
                          dtype=inputs.dtype) * hard_iron_ut
        inputs = torch.cat([inputs[..., :6], inputs[..., 6:9] + off, inputs[..., 9:]], dim=-1)
    if lag_samples > 0:
        k = torch.randint(-lag_samples, lag_samples + 1, (b, 1), generator=generator,
                          device=inputs.device)
        idx = (torch.arange(steps, device=inputs.device)[None, :] + k).clamp(0, steps - 1)
        inputs = torch.gather(inputs, 1, idx[:, :, None].expand(-1, -1, inputs.shape[-1]))
    if yaw:
        a = torch.rand((b,), generator=generator, device=inputs.device) * (2 * math.pi)
        c, s = torch.cos(a)[:, None, None], torch.sin(a)[:, None, None]

        def turn(v):
            x, y = v[..., 0::3], v[..., 1::3]
            out = v.clone()
            out[..., 0::3] = (c * x - s * y).to(v.dtype)
            out[..., 1::3] = (s * x + c * y).to(v.dtype)
            return out

        inputs, pos = turn(inputs), turn(pos)
        if quat is not None:
            half = (a / 2)[:, None, None]
            rz = torch.cat([torch.cos(half), torch.zeros_like(half), torch.zeros_like(half),
                            torch.sin(half)], dim=-1).to(quat.dtype)  # (B, 1, 4)
            quat = geometry.quat_mul(rz.expand_as(quat), quat, stack=torch.stack)
    return inputs, pos, quat
