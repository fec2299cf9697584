"""PDR on the real large-scale walks (RIOTLOG_OXIOD_ROOT: its ``large scale/`` folder, ten
Tango walks of 105-160 m): the steps a pedometer would count, the heading and the walking
direction it takes, the distance it walks, and the bar: its sample-weighted ATE at most half
of standing still's. docs/odometry.md, section "PDR on the long walks", has the figures.

Ingesting the ten walks and running PDR on them takes about 15 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riotlog import geometry
from riotlog.eval import metrics
from riotlog.ingest import pipeline
from riotlog.lake import logs
from riotlog.odometry import baselines as B
from riotlog.odometry import heading as H
from riotlog.odometry import infer
from riotlog.odometry.estimator import SequenceInput
from riotlog.schemas import names
from tests.helpers.raw import ROOT_ENV, env_folder

LARGE_SCALE = "large scale"


@pytest.fixture(scope="module")
def walks(tmp_path_factory) -> list[tuple[SequenceInput, np.ndarray, np.ndarray]]:
    """Each large-scale walk's inputs, its ground truth (n, 3) and its attitude (n, 4, the
    marker's convention), NaN where the Tango has none."""
    root = env_folder(ROOT_ENV, "real OxIOD corpus")
    found = [p for p in (root / LARGE_SCALE, *root.glob(f"*/{LARGE_SCALE}")) if p.is_dir()]
    if not found:
        pytest.skip(f"{ROOT_ENV}={root} has no {LARGE_SCALE!r} folder")
    tree = tmp_path_factory.mktemp("large-scale") / "Oxford Inertial Odometry Dataset"
    for csv in sorted(found[0].glob("*/syn/*.csv")):  # the walks alone, linked, not copied
        link = tree / LARGE_SCALE / csv.relative_to(found[0])
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(csv)
    lake = tree.parent / "lake"
    report = pipeline.ingest(tree, lake, jobs=1)
    assert not report.failed, [r.error for r in report.failed]
    out = []
    for log in sorted((lake / "logs").glob("*.mcap")):
        seq, gt = infer.read_sequence(log)
        assert gt is not None, log
        bulk = logs.open_bulk(log)
        got = bulk.topics_messages([names.TOPIC_GT_POSE])[names.TOPIC_GT_POSE]
        t_gt, _, q_gt = logs.read_poses(bulk, names.TOPIC_GT_POSE, got)
        order = np.argsort(t_gt, kind="stable")
        at = infer._subset(t_gt[order], seq.t_ns)
        quat = np.full((seq.n, 4), np.nan)
        quat[at] = q_gt[order]
        out.append((seq, gt, quat))
    assert len(out) >= 4
    return out


def spectral_cadence(seq: SequenceInput) -> float:
    """Hz: the strongest frequency of the specific force's magnitude between 0.8 and 3.5 Hz,
    the walk's step rate, found without any step detector."""
    a = np.linalg.norm(seq.accel, axis=1)
    a = (a - a.mean()) * np.hanning(a.shape[0])
    f = np.fft.rfftfreq(4 * a.shape[0], 0.01)
    power = np.abs(np.fft.rfft(a, 4 * a.shape[0]))
    band = (f > 0.8) & (f < 3.5)
    return float(f[band][np.argmax(power[band])])


def test_pdr_counts_the_steps_a_pedometer_would(walks) -> None:
    """Measured: the steps come at the walk's own cadence (1.45-1.57 Hz, within 1-3%) and
    hardly one is missed (0-3 gaps of 1.5 step periods a walk of 167-243 steps)."""
    for seq, _, _ in walks:
        peaks, _ = B.detect_steps(seq.t_ns, seq.accel)
        interval = np.diff(seq.t_ns[peaks]) / 1e9
        cadence = spectral_cadence(seq)
        assert 1.0 / np.median(interval) == pytest.approx(cadence, rel=0.05), seq.seq_id
        assert (interval > 1.5 / cadence).sum() <= 0.02 * peaks.size, seq.seq_id


def test_pdr_walks_the_tango_path(walks) -> None:
    """The distance PDR walks while the Tango tracks, against the Tango's path (every 0.5 s):
    86-88% measured. The walker of these walks steps 0.61-0.64 m, PDR_STEP_M is the Vicon
    room's 0.547 (chosen there only, never on these walks)."""
    for seq, gt, _ in walks:
        ok = np.isfinite(gt[:, 0])
        pos, _ = B.pdr(seq.t_ns, seq.gyro, seq.accel, seq.mag, seq.attitude, seq.pos0, seq.quat0)
        walked = metrics.distance(pos[ok])
        path = metrics.distance(gt[ok][::50])
        assert 0.80 * path < walked < 1.0 * path, (seq.seq_id, walked, path)


def test_pdr_heading_and_walking_direction_on_the_long_walks(walks) -> None:
    """The ``auto`` heading against the phone heading fitted onto the Tango at ingest (good
    to about 7°): median error 4-16° measured. The walking direction PDR finds in the phone's
    level frame against the truth's (1 s steps of the Tango path against that heading):
    within 1-14°."""
    for seq, gt, quat in walks:
        ok = np.isfinite(quat[:, 0])
        h = H.estimate(seq.t_ns, seq.gyro, seq.accel, seq.mag, seq.attitude, seq.quat0,
                       source=H.SOURCE_AUTO)
        err = metrics.heading_errors(B.marker_attitude(h.quat)[ok], quat[ok])
        assert np.median(err) < 20.0, seq.seq_id
        up, _ = H.body_up(seq.t_ns, seq.gyro, seq.accel, seq.attitude)
        alpha = B.walking_direction(seq.t_ns, seq.accel, up)
        phone = geometry.heading(H.phone_from_marker(np.where(ok[:, None], quat, [1, 0, 0, 0])))
        a = np.flatnonzero(ok[:-100] & ok[100:])
        step = gt[a + 100, :2] - gt[a, :2]
        moving = np.linalg.norm(step, axis=1) > 0.3
        rel = np.arctan2(step[moving, 1], step[moving, 0]) - phone[a[moving]]
        truth = float(np.arctan2(np.sin(rel).sum(), np.cos(rel).sum()))
        off = np.degrees(abs(geometry.wrap_angle(np.array(alpha - truth))))
        assert off < 15.0, (seq.seq_id, off)


def test_pdr_is_at_most_half_of_standing_still_on_the_long_walks(walks) -> None:
    """The bar: sample-weighted ATE over the walks at most half of standing still's (measured
    5.9 against 30.4 m on the ten: 0.19), and on every walk below half of it."""
    ate, still, weight = [], [], []
    for seq, gt, _ in walks:
        ok = np.isfinite(gt[:, 0])
        pos, _ = B.pdr(seq.t_ns, seq.gyro, seq.accel, seq.mag, seq.attitude, seq.pos0, seq.quat0)
        ate.append(metrics.ate(pos[ok], gt[ok]))
        still.append(metrics.ate(np.tile(seq.pos0, (int(ok.sum()), 1)), gt[ok]))
        weight.append(int(ok.sum()))
        print(f"{seq.seq_id}: pdr ATE {ate[-1]:.2f} m, standing still {still[-1]:.2f} m")
        assert ate[-1] < 0.5 * still[-1], seq.seq_id
    w = np.asarray(weight, dtype=np.float64)
    assert np.dot(w, ate) <= 0.5 * np.dot(w, still)
