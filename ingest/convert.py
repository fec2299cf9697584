"""From the two ``syn/`` CSV arrays to a :class:`~riotlog.lake.recording.Recording` in SI units.

Units are converted here and nowhere else: G to m/s^2 (x 9.80665), the iOS specific force
-(gravity + user acceleration), row index to nanoseconds, Vicon (x, y, z, w) quaternions to
(w, x, y, z) with w >= 0.
"""

from __future__ import annotations

import numpy as np

from riotlog import geometry
from riotlog.errors import InputError
from riotlog.lake.recording import Recording
from riotlog.schemas import names

from . import format as fmt
from . import quality
from .oxiod import SequenceSource


def to_recording(src: SequenceSource, imu: np.ndarray, vicon: np.ndarray) -> Recording:
    """``imu`` (n, 16) and ``vicon`` (n, 9) as read from the files."""
    if imu.shape[0] != vicon.shape[0]:
        raise InputError(
            src.vicon_path, min(imu.shape[0], vicon.shape[0]) + 1,
            f"{vicon.shape[0]} rows but {src.imu_path.name} has {imu.shape[0]}: in syn/ row k "
            "of one file is row k of the other, so they must be equally long (not trimmed)")
    n = imu.shape[0]
    f32 = np.float32
    rpy = imu[:, fmt.IMU_ATTITUDE]
    gravity_g = imu[:, fmt.IMU_GRAVITY]
    user_g = imu[:, fmt.IMU_USER_ACCEL]
    pos = vicon[:, fmt.VICON_POSITION].copy()
    stored = np.roll(vicon[:, fmt.VICON_QUAT_XYZW], 1, axis=1)  # (w, x, y, z) from (x, y, z, w)
    flags, counts = quality.check(imu, pos, stored)
    quat, _ = geometry.canonical(stored)
    return Recording(
        seq_id=src.seq_id,
        metadata=src.metadata(),
        t_ns=np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS,
        attitude_rpy=rpy.astype(f32),
        attitude=geometry.canonical(geometry.coremotion_quat(rpy[:, 0], rpy[:, 1], rpy[:, 2]))[0]
        .astype(f32),
        gyro=imu[:, fmt.IMU_ROTATION_RATE].astype(f32),
        accel=(-(gravity_g + user_g) * names.G).astype(f32),
        gravity=(gravity_g * names.G).astype(f32),
        user_accel=(user_g * names.G).astype(f32),
        mag=imu[:, fmt.IMU_MAGNETIC].astype(f32),
        vicon_frame=np.rint(vicon[:, fmt.VICON_FRAME]).astype(np.int64),
        pos=pos,
        quat=quat,
        flags=flags,
        quality=counts,
    )
