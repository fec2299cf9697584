"""What the honesty tests share: a log's ground truth corrupted after its first pose, and an
estimate read back, so that a test can show the estimate did not change."""

from __future__ import annotations

import numpy as np

from riotlog.lake import channels as enc
from riotlog.lake import logs
from riotlog.schemas import names


def estimated_poses(version, log):
    """(pos, quat) of the estimate ``version`` in the log."""
    return logs.decode_poses(logs.read_all(log).topic(names.topic_est_pose(version)))[1:]


def corrupt_ground_truth_after_t0(log, seed):
    """Replace every ground-truth pose but the first with nonsense drawn from ``seed``:
    positions tens of metres off, attitudes at random."""
    contents = logs.read_all(log)
    gt = contents.topic(names.TOPIC_GT_POSE)
    t, pos, quat = logs.decode_poses(gt)
    rng = np.random.default_rng(seed)
    pos[1:] = rng.normal(0, 50, pos[1:].shape)
    q = rng.normal(size=quat[1:].shape)
    quat[1:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    gt.data = enc.encode_pose_in_frame(t, pos, quat).messages()
    logs.rewrite(contents)
