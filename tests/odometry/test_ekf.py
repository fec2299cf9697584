"""riotlog.odometry.ekf: on simulated walks with known truth, the filter follows exact
displacements, corrects a heading the magnetometer sees, estimates a gyro bias where the
field is steady and only there, and says how sure it is as often as it is right."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import ekf
from riotlog.odometry import heading as H
from tests.helpers.steps import FlatWalk, flat_walk, network

#: a magnetometer and a gyro much better than the defaults assume: "a good heading"
SHARP = dataclasses.replace(ekf.DEFAULT_NOISE, mag_deg=2.0, heading_rw_deg=0.05,
                            ref_self_deg=1.0)
STEP_COV = np.diag([0.2 ** 2, 0.2 ** 2, 0.05 ** 2])


def run(w: FlatWalk, est: np.ndarray, steps, noise: ekf.Noise = ekf.DEFAULT_NOISE) -> ekf.Filtered:
    return ekf.filter_sequence(*w.imu(), w.marker[0], w.pos[0], est, steps, noise=noise)


def ate(pos: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((pos - truth)[:, :2] ** 2, axis=1))))


def heading_err_deg(psi: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(geometry.wrap_angle(psi - truth)))


def unsteady(w: FlatWalk) -> FlatWalk:
    """The same walk in a building whose steel bends the field (its magnitude swings by
    ±20 µT): the heading filter's criterion rejects the magnetometer."""
    swing = 1.0 + 0.5 * np.sin(np.arange(w.t_ns.shape[0]) / 300.0)[:, None]
    return dataclasses.replace(w, mag=w.mag * swing)


def test_exact_displacements_and_a_good_heading_follow_the_truth() -> None:
    w = flat_walk(90.0, 3, noise=SHARP)
    est, steps = network(w.pos, w.psi, w.psi)
    assert ate(est, w.pos) < 1e-9  # the network is exact
    r = run(w, est, steps, SHARP)
    assert r.pos.shape == (w.pos.shape[0], 3) and r.cov.shape == (w.pos.shape[0], 3, 3)
    assert np.array_equal(r.pos[0], w.pos[0]) and not r.cov[0].any()
    assert ate(r.pos, w.pos) < 0.3  # 108 m walked
    assert np.abs(r.pos[:, 2] - w.pos[:, 2]).max() < 1e-9
    assert np.median(heading_err_deg(r.psi, w.psi)) < 1.0
    # the attitude: the filter's heading on the tilt, in the marker's terms
    np.testing.assert_allclose(geometry.heading(H.phone_from_marker(r.quat)),
                               geometry.wrap_angle(r.psi), atol=1e-9)
    assert r.info["ekf_heading_updates"].startswith("magnetometer")
    assert r.info["ekf_step_cov"] == "fixed"


def test_a_heading_error_the_magnetometer_sees_is_corrected() -> None:
    """The network's outputs turned by a gyro heading that drifts with a 0.4 °/s bias: the
    filter turns them again with its own heading, pulled to the magnetometer."""
    w = flat_walk(150.0, 4, noise=SHARP, bias=math.radians(0.4))
    gyro_psi = geometry.heading(H.phone_from_marker(H.marker_attitude(H.gyro_heading(
        w.t_ns, w.gyro, H.up_from_attitude(w.attitude), w.marker[0]))))
    assert np.median(heading_err_deg(gyro_psi, w.psi)[-3000:]) > 40
    est, steps = network(w.pos, w.psi, gyro_psi)
    r = run(w, est, steps, SHARP)
    assert np.median(heading_err_deg(r.psi, w.psi)[-3000:]) < 2.0
    assert ate(r.pos, w.pos) < 0.1 * ate(est, w.pos)
    # without a steady field nothing corrects it: the filter's heading is the gyro's
    u = unsteady(w)
    r = run(u, est, steps, SHARP)
    assert r.info["ekf_heading_updates"].startswith("none")
    assert "> 5.5" in r.info["heading_choice"]
    assert np.median(heading_err_deg(r.psi, w.psi)[-3000:]) > 40


def test_a_gyro_bias_is_estimated_where_the_field_is_steady() -> None:
    bias = math.radians(0.3)
    w = flat_walk(240.0, 5, bias=bias)
    est, steps = network(w.pos, w.psi, w.psi, cov=STEP_COV, rng=np.random.default_rng(5))
    r = run(w, est, steps)
    assert math.degrees(abs(r.bias[-1] - bias)) < 0.06
    assert float(r.info["ekf_bias_deg_s"]) == pytest.approx(math.degrees(r.bias[-1]), abs=1e-3)
    # the gyro alone cannot tell its bias: it stays where it started, and so does its variance
    r = run(unsteady(w), est, steps)
    assert np.all(r.bias == 0.0)
    assert r.psi_var[-1] > r.psi_var[100]


def test_the_covariance_is_as_sure_as_the_filter_is_right() -> None:
    """Walks whose gyro, magnetometer and network have exactly the filter's noises: the true
    x-y position lies inside the 2-sigma ellipse (Mahalanobis² <= 6.18) on about 95% of the
    samples, and the mean Mahalanobis² is about 2 (its degrees of freedom)."""
    inside, d2s, psi_n = [], [], []
    for seed in range(16):
        w = flat_walk(60.0, seed)
        est, steps = network(w.pos, w.psi, w.psi, cov=STEP_COV,
                             rng=np.random.default_rng(100 + seed))
        r = run(w, est, steps)
        e = (r.pos - w.pos)[1:, :2]
        d2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(r.cov[1:, :2, :2]), e)
        inside.append(np.mean(d2 <= 6.18))
        d2s.append(d2.mean())
        psi_n.append(np.mean(geometry.wrap_angle(r.psi - w.psi) ** 2 / r.psi_var))
    print("coverage", np.mean(inside), "NEES", np.mean(d2s), "heading NEES", np.mean(psi_n))
    assert 0.90 <= np.mean(inside) <= 0.99
    assert 1.4 <= np.mean(d2s) <= 2.8
    assert 0.6 <= np.mean(psi_n) <= 1.8


def test_the_network_covariance_is_the_steps_own_and_a_fixed_one_otherwise() -> None:
    w = flat_walk(30.0, 6)
    est, steps = network(w.pos, w.psi, w.psi, cov=STEP_COV, rng=np.random.default_rng(6))
    r = run(w, est, steps)
    assert r.info["ekf_step_cov"] == "network"
    # the first window's last sample: the step's own covariance turned into the world (the
    # first pose is given, its heading nearly so)
    b = int(steps.b[0])
    assert np.trace(r.cov[b, :2, :2]) == pytest.approx(2 * 0.2 ** 2, rel=0.1)
    big = dataclasses.replace(steps, cov=steps.cov * 4)
    assert np.trace(run(w, est, big).cov[-1]) > 3 * np.trace(r.cov[-1])
    fixed = run(w, est, dataclasses.replace(steps, cov=None))
    assert fixed.info["ekf_step_cov"] == "fixed"
    noise = ekf.DEFAULT_NOISE
    assert fixed.cov[b, 2, 2] == pytest.approx(noise.fixed_step_z_m ** 2, rel=1e-6)
    assert np.all(np.linalg.eigvalsh(fixed.cov[1:, :2, :2]) > 0)


def test_steps_that_do_not_chain_from_the_first_pose_are_refused() -> None:
    w = flat_walk(5.0, 7)
    est, steps = network(w.pos, w.psi, w.psi)
    with pytest.raises(RiotlogError, match="window steps from sample 0"):
        run(w, est, dataclasses.replace(steps, a=steps.a + 1))
    with pytest.raises(RiotlogError, match="expected"):
        run(w, est[:-1], steps)
