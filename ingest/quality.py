"""Quality checks of OxIOD's quirks: each is flagged per sample and counted per sequence.

Nothing is repaired or dropped here: the flags let later stages choose a policy (metrics
repair single-frame Vicon jumps; see riotlog.eval.metrics) while the log keeps the original.
"""

from __future__ import annotations

import numpy as np

from riotlog.lake.recording import Quality
from riotlog.schemas import names


def check(imu: np.ndarray, pos: np.ndarray, quat_stored: np.ndarray) -> tuple[np.ndarray, Quality]:
    """Flags (n,) uint16 and counts for IMU rows (n, 16), positions (n, 3) and the stored
    quaternions (n, 4) as they are in the file (before canonicalisation)."""
    n = imu.shape[0]
    flags = np.zeros(n, dtype=np.uint16)
    if n > 1:
        dup = np.zeros(n, dtype=bool)
        dup[1:] = (imu[1:, 1:] == imu[:-1, 1:]).all(axis=1)
        rep = np.zeros(n, dtype=bool)
        rep[1:] = (pos[1:] == pos[:-1]).all(axis=1)
        jump = np.zeros(n, dtype=bool)
        jump[1:] = np.linalg.norm(np.diff(pos, axis=0), axis=1) > names.VICON_JUMP_M
        flip = np.zeros(n, dtype=bool)
        flip[1:] = (quat_stored[1:] * quat_stored[:-1]).sum(axis=1) < 0
        flags |= np.where(dup, names.FLAG_IMU_DUPLICATE, 0).astype(np.uint16)
        flags |= np.where(rep, names.FLAG_VICON_REPEAT, 0).astype(np.uint16)
        flags |= np.where(jump, names.FLAG_VICON_JUMP, 0).astype(np.uint16)
        flags |= np.where(flip, names.FLAG_QUAT_FLIP, 0).astype(np.uint16)
        counts = Quality(int(dup.sum()), int(rep.sum()), int(jump.sum()), int(flip.sum()))
    else:
        counts = Quality()
    return flags, counts
