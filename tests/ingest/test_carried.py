"""The phone's attitude turned onto a ground truth that tracks another body (ingest.carried):
recovered on a known path whatever CoreMotion's yaw reference does, NaN where the ground
truth is, and what large-scale ingest stores (synth's Tango, held unlike the phone)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog import geometry
from riotlog.ingest import carried, pipeline, synth, synth_variants
from riotlog.lake import tables
from riotlog.schemas import names

RATE = names.SYN_RATE_HZ


def _walk(seconds: float = 150.0, seed: int = 0):
    """A walker on a wandering path with a gait bounce; the phone held ahead, 25° off the
    walking direction, tilted; returns the true attitude, CoreMotion's (its yaw reference
    off by 70° and drifting 0.2°/s), the IMU's user acceleration and the positions."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    turn = np.cumsum(0.35 * np.sin(2 * np.pi * t / 23.0) + 0.2 * np.sin(2 * np.pi * t / 9.0)) / RATE
    speed = 1.2 + 0.15 * np.sin(2 * np.pi * 1.8 * t)
    vel = speed[:, None] * np.column_stack([np.cos(turn), np.sin(turn), 0.03 * np.sin(2 * np.pi * 1.8 * t)])
    pos = np.cumsum(vel, axis=0) / RATE
    acc = np.gradient(np.gradient(pos, 1 / RATE, axis=0), 1 / RATE, axis=0)
    yaw = geometry.axis_angle_quat("z", turn + np.radians(25.0))
    tilt = geometry.axis_angle_quat("x", np.full(t.shape, np.radians(35.0)))
    q_true = geometry.quat_mul(yaw, tilt)
    reference = geometry.axis_angle_quat("z", -np.radians(70.0 + 0.2 * t))
    q_coremotion = geometry.quat_mul(reference, q_true)
    user = -geometry.rotate(geometry.quat_conj(q_true), acc)  # the file's sign: negated
    user += rng.normal(0.0, 0.05, user.shape)
    return q_true, q_coremotion, user, pos


def _heading_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(geometry.wrap_angle(geometry.heading(a) - geometry.heading(b))))


def test_the_phones_heading_is_recovered_whatever_coremotions_yaw_reference():
    q_true, q_cm, user, pos = _walk()
    gt_quat = geometry.quat_mul(q_true, geometry.axis_angle_quat("z", np.radians(-120.0)))
    fit = carried.phone_attitude(q_cm, user, pos, gt_quat)
    inner = slice(5 * RATE, -5 * RATE)
    err = _heading_error_deg(fit.quat[inner], q_true[inner])
    # measured 0.23° median, 5.0° at most: near the ends the window is one-sided and
    # CoreMotion's drift within it biases the fit
    assert np.median(err) < 1.0 and err.max() < 6.0, (np.median(err), err.max())
    # CoreMotion's own heading is 70-100° off: the fit does the work
    assert np.median(_heading_error_deg(q_cm[inner], q_true[inner])) > 60.0
    # the tilt is CoreMotion's, untouched: the phone's up vector is where it was
    up = geometry.rotate(geometry.quat_conj(fit.quat), np.array([0.0, 0.0, 1.0]))
    assert np.allclose(up, geometry.rotate(geometry.quat_conj(q_true), np.array([0.0, 0.0, 1.0])),
                       atol=1e-6)
    assert fit.r > 0.8  # measured 0.85: CoreMotion's drift spreads the angle over the file
    assert fit.turn_deg == pytest.approx(-120.0, abs=2.0)
    # the marker convention the samples table stores: the phone's again through the mounting
    mount = geometry.axis_angle_quat("z", np.radians(names.PHONE_TO_MARKER_YAW_DEG))
    back = geometry.quat_mul(fit.marker(), geometry.quat_conj(mount))
    assert np.allclose(geometry.canonical(back)[0], geometry.canonical(fit.quat)[0], atol=1e-9)


def test_the_wrong_sign_of_the_user_acceleration_turns_it_half_round():
    """The file's user acceleration is the negated acceleration: read the other way, the
    heading is 180° off (the test above would not catch a fit that ignores the sign)."""
    q_true, q_cm, user, pos = _walk(seed=1)
    fit = carried.phone_attitude(q_cm, -user, pos, q_true)
    err = _heading_error_deg(fit.quat[500:-500], q_true[500:-500])
    assert np.median(err) > 175.0


def test_no_ground_truth_no_attitude():
    q_true, q_cm, user, pos = _walk(seconds=90.0, seed=2)
    pos = pos.copy()
    pos[3000:3400] = np.nan  # a drop-out of 4 s
    fit = carried.phone_attitude(q_cm, user, pos, q_true)
    assert np.isnan(fit.quat[3000:3400]).all()
    assert np.isfinite(fit.quat[:3000]).all() and np.isfinite(fit.quat[3400:]).all()
    err = _heading_error_deg(fit.quat[600:2900], q_true[600:2900])
    assert np.median(err) < 2.0


def test_too_little_ground_truth_gives_none():
    q_true, q_cm, user, pos = _walk(seconds=20.0, seed=3)
    for keep in (0, 1):
        few = np.full_like(pos, np.nan)
        few[:keep] = pos[:keep]
        fit = carried.phone_attitude(q_cm, user, few, q_true)
        assert np.isnan(fit.quat).all() and fit.r == 0.0 and np.isnan(fit.turn_deg)


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    out = tmp_path_factory.mktemp("carried")
    synth.synthesize(out / "tree", seed=5, sequences=1, minutes=1.5, large_scale=2)
    report = pipeline.ingest(out / "tree", out / "lake")
    assert not report.failed, [r.error for r in report.failed]
    return out / "tree", out / "lake"


def test_large_scale_stores_the_phones_attitude_not_the_tangos(variants):
    """synth holds its Tango upright and 15° off the phone's heading, not as the Vicon marker
    is mounted (172°): the stored attitude is the marker's, recovered; the Tango's own, taken
    for the marker's, would be 157° off."""
    tree, lake = variants
    rows = {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}
    errors = []
    for seq_id in ("large_scale-floor1-1", "large_scale-floor1-2"):
        r = rows[seq_id]
        s = pq.read_table(tables.samples_path(lake, seq_id))
        k = seq_id[-1]
        tango = np.loadtxt(next(tree.rglob(f"floor1/syn/tango{k}.csv")), delimiter=",")
        row = s.column("vicon_frame").to_numpy()
        stored = np.column_stack([s.column(f"quat_{c}").to_numpy() for c in "wxyz"])
        ok = (row >= 0) & np.isfinite(stored).all(axis=1)
        ok[ok] &= tango[row[ok], 2] != 0  # not a placeholder row
        q_tango = geometry.unit(np.column_stack([tango[:, 8], tango[:, 5:8]])[row[ok]])
        q_phone = geometry.quat_mul(
            geometry.axis_angle_quat("z", np.full(q_tango.shape[0], np.radians(-synth_variants.TANGO_TURN_DEG))),
            geometry.quat_mul(q_tango, geometry.axis_angle_quat("x", np.full(q_tango.shape[0], np.radians(-80.0)))))
        q_marker = geometry.quat_mul(q_phone, geometry.axis_angle_quat(
            "z", np.full(q_tango.shape[0], np.radians(names.PHONE_TO_MARKER_YAW_DEG))))
        errors.append(np.median(_heading_error_deg(stored[ok], q_marker)))
        assert np.median(_heading_error_deg(q_tango, q_marker)) > 150.0  # what it replaced
        assert 0.2 < r["carried_r"] <= 1.0
        assert r["carried_turn_deg"] == pytest.approx(synth_variants.TANGO_TURN_DEG, abs=20.0)
    # measured 10.6° and 6.3° (carried_r 0.92 and 0.98)
    assert max(errors) < 15.0, errors
    vicon = [r for r in rows.values() if r["gt_source"] == names.GT_VICON]
    assert vicon and all(r["carried_r"] is None for r in vicon)
