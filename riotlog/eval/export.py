"""Export a trajectory of a log for other tools.

TUM format (the TUM RGB-D benchmark's, read by evo and most SLAM tools): one line a pose,
``timestamp tx ty tz qx qy qz qw``, separated by single spaces; the timestamp in seconds
(the log's time: the recording's unix time) with 9 decimals, exact to the
nanosecond; positions in metres in the world frame; the quaternion x, y, z, w. Numbers are
written so that they read back to the same doubles.

Two options make evo's figures those of ``riotlog eval`` (docs/evaluation-with-evo in the
README): ``repaired`` writes the ground truth as the metrics see it (Vicon outliers repaired,
:func:`riotlog.eval.metrics.repair_jumps`), and ``positions_only`` writes the identity
orientation on every line. evo's RPE takes each displacement in the frame of the pose it
starts from, so the orientations enter it; riotlog's RTE compares displacements in the world
frame, which is evo's RPE of trajectories whose orientations are all the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from riotlog import atomic
from riotlog.lake import logs
from riotlog.errors import RiotlogError
from riotlog.schemas import names


def _seconds(t_ns: int) -> str:
    sign = "-" if t_ns < 0 else ""
    s, ns = divmod(abs(int(t_ns)), names.NS_PER_S)
    return f"{sign}{s}.{ns:09d}"


def tum_lines(t_ns: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray) -> list[str]:
    """TUM lines of poses: ``t_ns`` (n,) int64 ns, ``pos`` (n, 3) m, ``quat_wxyz`` (n, 4)."""
    lines = []
    for t, p, q in zip(t_ns.tolist(), pos.tolist(), quat_wxyz.tolist()):
        w, x, y, z = q
        lines.append(" ".join([_seconds(t), *(repr(float(v)) for v in (*p, x, y, z, w))]))
    return lines


def export_tum(log: Path, version: str, out: Path, *, repaired: bool = False,
               positions_only: bool = False) -> int:
    """Write ``version``'s poses in ``log`` (``names.EXPORT_GT``: the ground truth) to
    ``out`` as TUM text, atomically; returns the number of poses. ``repaired``: the ground
    truth with its Vicon outliers repaired, as the metrics use it; ``positions_only``: the
    identity orientation on every line."""
    log = Path(log)
    if repaired and version != names.EXPORT_GT:
        raise RiotlogError(f"--repaired applies to the ground truth ({names.EXPORT_GT!r}) only, "
                           f"not to version {version!r}")
    contents = logs.open_bulk(log)
    if version == names.EXPORT_GT:
        topic = names.TOPIC_GT_POSE
        poses = logs.read_poses(contents, topic)
        if poses is None:
            raise RiotlogError(f"{log}: no ground truth ({topic}) to export")
    else:
        topic = names.topic_est_pose(version)
        poses = logs.read_poses(contents, topic)
        if poses is None:
            have = ", ".join(logs.versions(contents.topics)) or "none"
            gt = f" (and {names.EXPORT_GT!r}, the ground truth)" \
                if contents.channel_id(names.TOPIC_GT_POSE) is not None else ""
            raise RiotlogError(f"{log}: no estimate version {version!r} ({topic}); the log "
                               f"has versions: {have}{gt}")
    t, pos, quat = poses
    order = np.argsort(t, kind="stable")
    t, pos, quat = t[order], pos[order], quat[order]
    if repaired:
        from riotlog.eval import evaluate, metrics

        flags, _ = evaluate.imu_flags(contents, t)
        pos = metrics.repair_jumps(pos, flags).pos
    if positions_only:
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (t.shape[0], 1))
    lines = tum_lines(t, pos, quat)
    atomic.write_bytes(Path(out), ("".join(line + "\n" for line in lines)).encode())
    return len(lines)
