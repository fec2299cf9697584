"""riotlog.odometry.baselines: honesty (the first pose and the IMU are all they use), the world
alignment, strapdown against the analytic answer, PDR's steps and step lengths on the
synthetic generator, and the three on the real sample (PDR's step length the real room's).
PDR on the real large-scale walks: tests/odometry/test_pdr_large_scale.py."""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np
import pytest

from riotlog.odometry import baselines as B
from riotlog import geometry
from riotlog.eval import metrics
from riotlog.errors import RiotlogError
from riotlog.ingest import convert, oxiod
from riotlog.lake.recording import Recording
from riotlog.schemas import names
from tests.helpers.motion import (HANDBAG, HANDHELD, POCKET, RUNNING, SLOW_WALKING, TROLLEY, WALKING,
                                  Walk, simulate)

SIGNATURE = ["t_ns", "gyro", "accel", "mag", "attitude", "pos0", "quat0"]


@pytest.fixture(scope="module")
def walk() -> Walk:
    return simulate(HANDHELD, WALKING, 40.0, [11, 1])


def rz(angle: float) -> np.ndarray:
    return geometry.axis_angle_quat("z", angle)


def run(name: str, w: Walk, pos0: np.ndarray | None = None,
        quat0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    return B.BASELINES[name](*w.imu(), w.pos[0] if pos0 is None else pos0,
                             w.quat[0] if quat0 is None else quat0)


# --- honesty ----------------------------------------------------------------------------------
def test_every_baseline_has_the_honest_signature() -> None:
    assert set(B.BASELINES) == {"stationary", "strapdown", "pdr"}
    for name, fn in B.BASELINES.items():
        assert list(inspect.signature(fn).parameters) == SIGNATURE, name


@pytest.mark.parametrize("name", sorted(B.BASELINES))
def test_outputs_depend_on_the_imu_and_the_first_pose_only(name: str, walk: Walk) -> None:
    inputs = [a.copy() for a in walk.imu()]
    pos, quat = run(name, walk)
    assert pos.shape == (len(walk.t_ns), 3) and quat.shape == (len(walk.t_ns), 4)
    assert np.isfinite(pos).all() and np.allclose(np.linalg.norm(quat, axis=1), 1.0)
    assert (quat[:, 0] >= 0).all()
    for a, b in zip(walk.imu(), inputs):
        assert np.array_equal(a, b)  # inputs untouched
    # the ground truth after t0 goes wrong: nothing can change, there is no way to pass it
    corrupted = Walk(*walk.imu(), walk.pos.copy(), walk.quat.copy(), walk.steps)
    corrupted.pos[1:] = np.random.default_rng(0).normal(0, 50, corrupted.pos[1:].shape)
    corrupted.quat[1:] = corrupted.quat[1:, [3, 2, 1, 0]]
    pos2, quat2 = run(name, corrupted)
    assert np.array_equal(pos, pos2) and np.array_equal(quat, quat2)


@pytest.mark.parametrize("name", sorted(B.BASELINES))
def test_the_first_pose_places_the_estimate(name: str, walk: Walk) -> None:
    pos, quat = run(name, walk)
    shift = np.array([1.5, -0.7, 0.2])
    moved, quat_moved = run(name, walk, pos0=walk.pos[0] + shift)
    assert np.allclose(moved - pos, shift, atol=1e-9) and np.array_equal(quat, quat_moved)
    # turning the first pose about z turns the whole estimate about the first position
    alpha = 0.8
    turned, quat_turned = run(name, walk, quat0=geometry.quat_mul(rz(alpha), walk.quat[0]))
    c, s = math.cos(alpha), math.sin(alpha)
    rel = pos[:, :2] - walk.pos[0, :2]
    expect = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], 1)
    assert np.allclose(turned[:, :2] - walk.pos[0, :2], expect, atol=1e-6)
    assert np.allclose(turned[:, 2], pos[:, 2], atol=1e-9)
    d = np.abs(np.sum(quat_turned * geometry.quat_mul(rz(alpha), quat), axis=1))
    assert np.allclose(d, 1.0, atol=1e-9)


def test_bad_input_is_a_one_line_error(walk: Walk) -> None:
    t, gyro, accel, mag, att = walk.imu()
    for fn in B.BASELINES.values():
        with pytest.raises(RiotlogError, match="accel") as e:
            fn(t, gyro, accel[:-1], mag, att, walk.pos[0], walk.quat[0])
        assert "\n" not in str(e.value)
        with pytest.raises(RiotlogError, match="pos0") as e:
            fn(t, gyro, accel, mag, att, walk.pos[:2], walk.quat[0])
        assert "\n" not in str(e.value)
        back = t.copy()
        back[50] = back[48]  # time going back: refused, naming the sample
        with pytest.raises(RiotlogError, match="must not decrease .sample 50") as e:
            fn(back, gyro, accel, mag, att, walk.pos[0], walk.quat[0])
        assert "\n" not in str(e.value)


def test_repeated_time_stamps_are_estimated_and_change_the_estimate_little(walk: Walk) -> None:
    """Large-scale IMU files repeat a time stamp now and then (3 in floor1's imu1.csv): every
    baseline estimates such a stream. Under a constant acceleration a repeat changes
    strapdown's estimate only locally: the repeated sample alone moves, to the closed-form
    position of the time it is stamped with. On a walk, stationary's estimate is unchanged
    bit for bit and strapdown's before the repeat; after it, strapdown's velocity keeps the
    one stamp's error as a constant (the position difference grows linearly, millimetres
    in 40 s) and PDR's (a zero-phase filter and one walking direction a sequence, so not
    local) moves by micrometres."""
    t, gyro, accel, mag, att = walk.imu()
    rep = t.copy()
    rep[100] = rep[99]
    for name, fn in B.BASELINES.items():
        pos, quat = fn(rep, gyro, accel, mag, att, walk.pos[0], walk.quat[0])[:2]
        assert np.isfinite(pos).all() and np.isfinite(quat).all(), name
        assert pos.shape == (t.shape[0], 3), name
        before, quat_before = run(name, walk)
        dp = pos - before
        if name == "stationary":
            assert np.array_equal(pos, before) and np.array_equal(quat, quat_before)
        elif name == "strapdown":
            assert np.array_equal(pos[:100], before[:100])
            assert np.array_equal(quat, quat_before)  # CoreMotion's attitude, no time in it
            assert np.allclose(np.diff(dp[101:], n=2, axis=0), 0.0, rtol=0, atol=1e-12)
            assert 0 < np.abs(dp).max() < 0.01
        else:
            assert np.abs(dp).max() < 1e-4 and np.abs(quat - quat_before).max() < 1e-3
    # the known motion: constant acceleration from rest, p(t) = p0 + a t^2 / 2
    n = 400
    seconds = np.arange(n) / names.SYN_RATE_HZ
    a = np.array([0.3, -0.2, 0.05])
    _, gyro, accel, mag, att, quat0 = strapdown_case(
        n, np.tile(geometry.coremotion_quat(0.1, 0.3, 1.0), (n, 1)), np.tile(a, (n, 1)), 0.7)
    rep = np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS
    rep[100] = rep[99]
    pos = B.strapdown(rep, gyro, accel, mag, att, np.zeros(3), quat0)[0]
    exact = 0.5 * a * seconds[:, None] ** 2
    exact[100] = exact[99]  # the repeated sample is where its stamp says
    assert np.allclose(pos, exact, rtol=0, atol=1e-9)


# --- alignment and stationary -----------------------------------------------------------------
def test_alignment_gives_back_the_first_pose() -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        att0 = geometry.coremotion_quat(*rng.uniform(-1.2, 1.2, 3))
        psi = rng.uniform(-np.pi, np.pi)
        quat0 = geometry.quat_mul(geometry.quat_mul(rz(psi), att0), B.phone_to_marker())
        yaw = B.world_yaw(att0, quat0)
        assert math.remainder(yaw - psi, 2 * np.pi) == pytest.approx(0, abs=1e-9)
        q = B.marker_attitude(B.world_attitude(att0[None], quat0))[0]
        assert abs(np.dot(q, quat0)) == pytest.approx(1.0, abs=1e-12)


def test_stationary_never_moves(walk: Walk) -> None:
    pos, quat = run("stationary", walk)
    assert (pos == walk.pos[0]).all() and (quat == walk.quat[0]).all()  # w >= 0 already
    flipped = run("stationary", walk, quat0=-walk.quat[0])[1]
    assert (flipped == walk.quat[0]).all()


# --- strapdown --------------------------------------------------------------------------------
def strapdown_case(n: int, att: np.ndarray, a_world: np.ndarray, psi: float):
    """IMU of a phone with attitude ``att`` (n, 4) in CoreMotion's frame, which is the world
    turned by -psi about z, accelerating at ``a_world`` (n, 3) m/s^2 from rest."""
    world = geometry.quat_mul(rz(psi), att)
    accel = geometry.rotate(geometry.quat_conj(world), a_world + [0.0, 0.0, names.G])
    quat0 = geometry.quat_mul(world[0], B.phone_to_marker())
    z3 = np.zeros((n, 3))
    return np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS, z3, accel, z3, att, quat0


def test_strapdown_recovers_constant_acceleration() -> None:
    n = 1001  # 10 s
    t = np.arange(n) / names.SYN_RATE_HZ
    # a tilted phone turning slowly about z and rolling a little; CoreMotion's yaw is 2 rad off
    att = geometry.coremotion_quat(0.2 * np.sin(t), np.full(n, 0.4), 0.3 * t)
    a = np.array([0.3, -0.2, 0.05])
    t_ns, gyro, accel, mag, att, quat0 = strapdown_case(n, att, np.tile(a, (n, 1)), 2.0)
    pos0 = np.array([0.4, -1.2, 1.1])
    pos, quat = B.strapdown(t_ns, gyro, accel, mag, att, pos0, quat0)
    assert np.allclose(pos, pos0 + 0.5 * a * t[:, None] ** 2, rtol=0, atol=1e-9)
    assert abs(np.dot(quat[0], quat0)) == pytest.approx(1.0, abs=1e-12)


def test_strapdown_at_rest_stays_put() -> None:
    n = 500
    att = np.tile(geometry.coremotion_quat(0.1, 1.3, -2.0), (n, 1))
    t_ns, gyro, accel, mag, att, quat0 = strapdown_case(n, att, np.zeros((n, 3)), -0.6)
    pos, _ = B.strapdown(t_ns, gyro, accel, mag, att, np.zeros(3), quat0)
    assert np.abs(pos).max() < 1e-9


# --- PDR --------------------------------------------------------------------------------------
def test_heading_comes_from_the_rotation_not_euler_yaw() -> None:
    flat = geometry.coremotion_quat(0.0, 0.0, 0.5)  # screen up, top at 0.5 + 90° from x
    upright = geometry.coremotion_quat(0.0, np.pi / 2, 0.5)  # top up, back ahead
    facing_up = geometry.coremotion_quat(0.0, np.radians(89.9), 0.5)
    h = B.heading(np.stack([flat, upright, facing_up]))
    assert h == pytest.approx([0.5 + np.pi / 2] * 3, abs=1e-9)


@pytest.mark.parametrize(("attachment", "activity"), [
    (HANDHELD, WALKING), (POCKET, WALKING), (HANDBAG, WALKING), (HANDHELD, SLOW_WALKING),
    (HANDHELD, RUNNING)])
def test_pdr_counts_the_steps_of_synthetic_walks(attachment: str, activity: str) -> None:
    w = simulate(attachment, activity, 60.0, [5, 2])
    peaks, swing = B.detect_steps(w.t_ns, w.accel)
    assert w.steps > 50
    assert len(peaks) == pytest.approx(w.steps, rel=0.10)
    assert (swing >= B.PDR_SWING_MIN).all()
    assert np.diff(w.t_ns[peaks]).min() >= B.PDR_MIN_STEP_S * names.NS_PER_S


def test_pdr_takes_no_steps_on_a_trolley() -> None:
    trolley = simulate(TROLLEY, WALKING, 60.0, [5, 2])  # its vibration is above the low-pass
    assert B.detect_steps(trolley.t_ns, trolley.accel)[0].size == 0
    pos, _ = run("pdr", trolley)
    assert (pos == trolley.pos[0]).all()


def test_pdr_on_a_synthetic_handheld_walk(walk: Walk) -> None:
    """PDR walks its steps: as many as the walk takes, each about PDR_STEP_M long (the
    real room's step, not the generator's walker's: this one steps 0.67 m), the direction
    averaged over a step taking little off."""
    pos, _ = run("pdr", walk)
    peaks = B.detect_steps(walk.t_ns, walk.accel)[0]
    assert len(peaks) == pytest.approx(walk.steps, rel=0.05)
    assert metrics.distance(pos) == pytest.approx(walk.steps * B.PDR_STEP_M, rel=0.10)
    assert np.isfinite(metrics.rte(pos, walk.pos, walk.t_ns))
    # between steps and while standing the estimate holds: no motion before the first step
    still = max(0, peaks[0] - int(B.PDR_MAX_STEP_S * names.SYN_RATE_HZ))
    assert (pos[:still + 1] == walk.pos[0]).all()


def test_step_lengths_follow_the_swing_about_the_walks_own_median() -> None:
    """Weinberg's swing^(1/4) within a walk, PDR_STEP_M at the walk's median swing: a
    placement that bounces more (every swing scaled) takes the same steps."""
    swing = np.array([1.0, 2.0, 2.0, 4.0, 16.0])
    lengths = B.step_lengths(swing)
    assert lengths == pytest.approx(B.PDR_STEP_M * (swing / 2.0) ** 0.25)
    assert np.median(lengths) == pytest.approx(B.PDR_STEP_M)
    assert B.step_lengths(3.0 * swing) == pytest.approx(lengths)
    assert B.step_lengths(np.zeros(0)).shape == (0,)


def test_pdr_steps_do_not_follow_the_placements_bounce() -> None:
    """A pocket bounces about 1.5 times a hand on the generator (swing 5.8 against 3.9 m/s^2)
    and on real pockets; the steps PDR takes are as long in both."""
    mean_step = {}
    for attachment in (HANDHELD, POCKET):
        w = simulate(attachment, WALKING, 60.0, [5, 2])
        pos, _ = run("pdr", w)
        mean_step[attachment] = metrics.distance(pos) / len(B.detect_steps(w.t_ns, w.accel)[0])
    assert mean_step[POCKET] == pytest.approx(mean_step[HANDHELD], rel=0.05)
    assert mean_step[HANDHELD] == pytest.approx(B.PDR_STEP_M, rel=0.10)


# --- the real sample --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real(oxiod_sample: Path) -> list[Recording]:
    recs = []
    for src in oxiod.discover(oxiod_sample).sequences:
        imu = oxiod.read_csv(src.imu_path, oxiod.IMU_COLUMNS)
        vicon = oxiod.read_csv(src.vicon_path, oxiod.VICON_COLUMNS)
        recs.append(convert.to_recording(src, imu, vicon))
    assert recs
    return recs


def evaluate(rec: Recording, name: str) -> tuple[metrics.SequenceMetrics, float]:
    pos, _ = B.BASELINES[name](rec.t_ns, rec.gyro, rec.accel, rec.mag, rec.attitude,
                               rec.pos[0], rec.quat[0])
    m = metrics.evaluate_sequence(rec.seq_id, name, rec.t_ns, pos, rec.pos, rec.flags)
    print(f"{rec.seq_id} {name}: ATE {m.ate_m:.3f} m, RTE {m.rte_m:.3f} m, drift "
          f"{m.drift:.2%}, path {metrics.distance(pos):.1f} m of {m.distance_m:.1f} m")
    return m, metrics.distance(pos)


def test_stationary_on_the_real_sample(real: list[Recording]) -> None:
    """OXIOD.md: standing still scores an ATE of about 3 m, an RTE at 1 s of about the
    walking speed (0.75 m) and a final drift near 0% in this small looped arena."""
    for rec in real:
        m, _ = evaluate(rec, "stationary")
        assert 2.0 < m.ate_m < 4.0, rec.seq_id
        assert 0.5 < m.rte_m < 1.0, rec.seq_id
        assert m.drift < 0.05, rec.seq_id


def test_pdr_and_strapdown_on_the_real_sample(real: list[Recording]) -> None:
    """PDR walks about the true path length. Strapdown starts on the ground truth and
    leaves it as it should, quadratically, with CoreMotion's attitude: aligned at t0 within
    the phone's tilt (a few degrees) and within 5° over the first 10 s; through the real
    attitudes, an IMU made from a known motion gives back its closed form."""
    for rec in real:
        m, path = evaluate(rec, "pdr")
        assert np.isfinite(m.rte_m) and np.isfinite(m.ate_m), rec.seq_id
        if rec.metadata.get("attachment") != TROLLEY:  # a trolley takes no steps
            assert m.distance_m / 2 < path < 2 * m.distance_m, rec.seq_id
        m, _ = evaluate(rec, "strapdown")
        assert np.isfinite(m.rte_m) and np.isfinite(m.ate_m), rec.seq_id
        pos, quat = B.strapdown(rec.t_ns, rec.gyro, rec.accel, rec.mag, rec.attitude,
                                rec.pos[0], rec.quat[0])
        error = np.linalg.norm(pos - rec.pos, axis=1)
        assert error[0] == 0 and error[names.SYN_RATE_HZ] < 0.1, rec.seq_id  # 1 s from rest
        assert m.ate_m > 10.0, rec.seq_id  # bias and attitude error, never corrected
        angle = np.degrees(2 * np.arccos(np.abs(np.sum(quat * rec.quat, axis=1)).clip(0, 1)))
        assert angle[0] < 4.0 and np.median(angle[:10 * names.SYN_RATE_HZ]) < 5.0, rec.seq_id
        n = len(rec.t_ns)
        seconds = (rec.t_ns - rec.t_ns[0]) / names.NS_PER_S
        a = np.array([0.3, -0.2, 0.05])
        _, gyro, accel, mag, att, quat0 = strapdown_case(n, rec.attitude, np.tile(a, (n, 1)), 2.0)
        known = B.strapdown(rec.t_ns, gyro, accel, mag, att, rec.pos[0], quat0)[0]
        assert np.allclose(known, rec.pos[0] + 0.5 * a * seconds[:, None] ** 2, rtol=1e-8,
                           atol=1e-6), rec.seq_id


def test_pdr_step_length_is_the_real_rooms(real: list[Recording]) -> None:
    """PDR_STEP_M was measured on the real walking Vicon sequences (its comment): the two
    handheld ones of the sample step 0.557 and 0.561 m (path every 0.5 s over the steps
    found), and PDR walks their path within 5%."""
    walked = [r for r in real if r.metadata.get("attachment") == HANDHELD]
    assert walked
    for rec in walked:
        path = metrics.distance(rec.pos[::names.SYN_RATE_HZ // 2])
        steps = B.detect_steps(rec.t_ns, rec.accel)[0]
        assert path / len(steps) == pytest.approx(B.PDR_STEP_M, rel=0.05), rec.seq_id
        _, walked_m = evaluate(rec, "pdr")
        assert walked_m == pytest.approx(path, rel=0.05), rec.seq_id
