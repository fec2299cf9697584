"""From the two ``syn/`` CSV arrays to a :class:`~riotlog.lake.recording.Recording` in SI units.

Units are converted here and nowhere else: G to m/s^2 (x 9.80665), the iOS specific force
-(gravity + user acceleration), row index to nanoseconds, Vicon (x, y, z, w) quaternions to
(w, x, y, z) with w >= 0.
"""

from __future__ import annotations

import numpy as np

from riotlog.odometry import geometry
from riotlog.errors import InputError
from riotlog.lake.recording import Recording
from riotlog.schemas import names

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
    rpy = imu[:, 1:4]
    gravity_g = imu[:, 7:10]
    user_g = imu[:, 10:13]
    pos = vicon[:, 2:5].copy()
    stored = vicon[:, [8, 5, 6, 7]]  # (w, x, y, z) from the file's (x, y, z, w)
    flags, counts = quality.check(imu, pos, stored)
    quat, _ = geometry.canonical(stored)
    return Recording(
        seq_id=src.seq_id,
        metadata=src.metadata(),
        t_ns=np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS,
        attitude_rpy=rpy.astype(f32),
        attitude=geometry.canonical(geometry.coremotion_quat(rpy[:, 0], rpy[:, 1], rpy[:, 2]))[0]
        .astype(f32),
        gyro=imu[:, 4:7].astype(f32),
        accel=(-(gravity_g + user_g) * names.G).astype(f32),
        gravity=(gravity_g * names.G).astype(f32),
        user_accel=(user_g * names.G).astype(f32),
        mag=imu[:, 13:16].astype(f32),
        vicon_frame=np.rint(vicon[:, 1]).astype(np.int64),
        pos=pos,
        quat=quat,
        flags=flags,
        quality=counts,
    )
