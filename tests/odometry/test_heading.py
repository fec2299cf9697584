"""riotlog.odometry.heading: each source on motion with a known heading, the filter's
alignment (self and learned field), tilt without CoreMotion, and honesty."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.odometry import heading as H
from riotlog.schemas import names
from tests.helpers.motion import HANDHELD, POCKET, WALKING, simulate

FIELD_WORLD = np.array([15.0, -8.0, -38.0])  #: µT, world frame (x, y horizontal, z up)


def spin(seconds: float = 240.0, bias: float = 0.004, tilt_deg: float = 20.0,
         seed: int = 0) -> dict[str, np.ndarray]:
    """A phone tilted ``tilt_deg`` about its x axis, turning about world z by a sum of
    sines (known heading psi(t)); its gyro has a constant ``bias`` (rad/s, body z)."""
    n = int(seconds * names.SYN_RATE_HZ) + 1
    t = np.arange(n) / names.SYN_RATE_HZ
    psi = 0.3 + 1.5 * np.sin(0.11 * t) + 0.8 * np.sin(0.37 * t + 1.0) + 0.02 * t
    rate = 1.5 * 0.11 * np.cos(0.11 * t) + 0.8 * 0.37 * np.cos(0.37 * t + 1.0) + 0.02
    lean = geometry.axis_angle_quat("x", np.radians(tilt_deg))
    q = geometry.quat_mul(geometry.axis_angle_quat("z", psi), np.broadcast_to(lean, (n, 4)))
    # body rate of q = Rz(psi) L: w_body = L* (0, 0, psi') L
    w = geometry.rotate(geometry.quat_conj(np.broadcast_to(lean, (n, 4))),
                        np.stack([np.zeros(n), np.zeros(n), rate], 1))
    rng = np.random.default_rng(seed)
    gyro = w + [0.0, 0.0, bias] + rng.normal(0, 0.002, (n, 3))
    mag = geometry.rotate(geometry.quat_conj(q), np.broadcast_to(FIELD_WORLD, (n, 3)))
    mag = mag + rng.normal(0, 0.5, (n, 3))
    accel = geometry.rotate(geometry.quat_conj(q), np.broadcast_to([0, 0, names.G], (n, 3)))
    cm_yaw = 1.1 + 0.004 * t  # CoreMotion: its own yaw reference, drifting
    att = geometry.quat_mul(geometry.axis_angle_quat("z", cm_yaw), q)
    marker = H.marker_attitude(q)
    return {"t_ns": np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS, "gyro": gyro,
            "accel": accel, "mag": mag, "attitude": att, "q_phone": q, "marker": marker}


def heading_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(geometry.wrap_angle(geometry.heading(q_est)
                                                 - geometry.heading(q_true))))


def run(m: dict, source: str, **kw) -> H.Heading:
    return H.estimate(m["t_ns"], m["gyro"], m["accel"], m["mag"], m.get("attitude"),
                      m["marker"][0], source=source, **kw)


@pytest.fixture(scope="module")
def moving() -> dict[str, np.ndarray]:
    return spin()


def test_heading_is_the_twist_about_z_and_has_no_gimbal_lock() -> None:
    for psi in (-3.0, -1.0, 0.0, 0.5, 2.9):
        for pitch in (0.0, 0.7, np.pi / 2, 1.55):  # upright: Euler yaw is in gimbal lock
            q = geometry.quat_mul(geometry.axis_angle_quat("z", psi),
                                  geometry.axis_angle_quat("x", pitch))
            assert geometry.heading(q) == pytest.approx(psi, abs=1e-12)
            up = geometry.rotate(geometry.quat_conj(q), np.array([0.0, 0.0, 1.0]))
            tilted = geometry.quat_mul(geometry.axis_angle_quat("z", psi), geometry.tilt(up))
            assert abs(np.dot(tilted, q)) == pytest.approx(1.0, abs=1e-9)


def test_every_source_starts_at_the_first_pose(moving: dict) -> None:
    for source in H.SOURCES:
        q = run(moving, source).quat
        assert q.shape == (moving["t_ns"].shape[0], 4)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
        assert heading_error_deg(q[:1], moving["q_phone"][:1])[0] < 1e-6, source


def test_the_filter_tracks_a_known_heading_where_gyro_and_coremotion_drift(moving: dict) -> None:
    err = {s: heading_error_deg(run(moving, s).quat, moving["q_phone"]) for s in H.SOURCES}
    end = slice(-2000, None)  # the last 20 s
    assert np.median(err["gyro"][end]) > 40  # 0.23 °/s of bias over 4 minutes: ~50°
    assert np.median(err["coremotion"][end]) > 40  # its yaw drifts 0.004 rad/s
    # self-aligned, the filter keeps the gyro's drift over the alignment window (~2°)
    assert np.median(err["filter"]) < 4.0
    assert np.percentile(err["filter"][end], 90) < 4.0
    # and the filter's tilt is gravity's: the up vector is exact
    up_true = geometry.rotate(geometry.quat_conj(moving["q_phone"]), np.array([0.0, 0.0, 1.0]))
    q = run(moving, "filter").quat
    up = geometry.rotate(geometry.quat_conj(q), np.array([0.0, 0.0, 1.0]))
    assert np.abs(up - up_true).max() < 1e-6


def test_a_learned_field_aligns_the_filter_to_the_room(moving: dict) -> None:
    field = H.learn_field([(moving["attitude"], moving["mag"], moving["marker"])])
    assert field.direction == pytest.approx(math.atan2(FIELD_WORLD[1], FIELD_WORLD[0]), abs=0.02)
    assert field.strength_ut == pytest.approx(math.hypot(*FIELD_WORLD[:2]), rel=0.03)
    assert H.MagneticField.parse(field.text()).direction == pytest.approx(field.direction, abs=1e-3)
    h = run(moving, "filter", field=field)
    assert h.info["alignment"] == H.ALIGN_FIELD and h.info["field_ut"] == field.text()
    err = heading_error_deg(h.quat, moving["q_phone"])
    assert np.median(err) < 2.0 and np.median(err[-2000:]) < 1.0
    # a first heading off by 8.6 deg: self-alignment inherits it, the learned field corrects it
    late = slice(-3000, None)
    off = dict(moving, marker=geometry.quat_mul(geometry.axis_angle_quat("z", 0.15),
                                                moving["marker"]))
    assert np.median(heading_error_deg(run(off, "filter").quat, moving["q_phone"])[late]) > 6
    h = run(off, "filter", field=field)
    assert h.info["alignment"] == H.ALIGN_FIELD and "<= 15" in h.info["field_check"]
    assert np.median(heading_error_deg(h.quat, moving["q_phone"])[late]) < 3.0
    # a world frame turned by 29 deg (another room, another ground-truth system): the field
    # disagrees with the sequence's own first seconds and is not used
    other = dict(moving, marker=geometry.quat_mul(geometry.axis_angle_quat("z", 0.5),
                                                  moving["marker"]))
    h = run(other, "filter", field=field)
    assert h.info["alignment"] == H.ALIGN_SELF and "self-aligned" in h.info["field_check"]
    assert "field_ut" not in h.info
    np.testing.assert_allclose(h.quat, run(other, "filter").quat)
    off_deg = math.degrees(H.field_offset(moving["t_ns"], moving["gyro"],
                                          H.up_from_attitude(moving["attitude"]),
                                          moving["mag"], other["marker"][0], field))
    assert off_deg == pytest.approx(-28.6, abs=3.0)


def test_without_coremotion_the_tilt_comes_from_the_accelerometer(moving: dict) -> None:
    bare = dict(moving, attitude=np.zeros_like(moving["attitude"]))
    assert not H.has_attitude(bare["attitude"]) and H.has_attitude(moving["attitude"])
    h = run(bare, "filter")
    assert h.info["tilt"] == H.TILT_ACCEL and run(moving, "filter").info["tilt"] == H.TILT_COREMOTION
    assert np.median(heading_error_deg(h.quat, moving["q_phone"])) < 4.0
    with pytest.raises(RiotlogError, match="no CoreMotion attitude"):
        run(bare, "coremotion")


def test_the_filter_on_a_synthetic_walk() -> None:
    """The generator's walks: a magnetic field bent by the building, sensor biases,
    CoreMotion's own drift; the filter's heading beats CoreMotion's and the gyro's."""
    for attachment in (HANDHELD, POCKET):
        w = simulate(attachment, WALKING, 120.0, [7, 3])
        m = {"t_ns": w.t_ns, "gyro": w.gyro, "accel": w.accel, "mag": w.mag,
             "attitude": w.attitude, "marker": w.quat}
        q_true = H.phone_from_marker(w.quat)
        med = {s: float(np.median(heading_error_deg(run(m, s).quat, q_true))) for s in H.SOURCES}
        print(attachment, {k: round(v, 2) for k, v in med.items()})
        assert med["filter"] < 10.0, attachment
        assert med["filter"] < med["gyro"] < med["coremotion"], attachment


def test_the_sources_see_the_first_pose_only(moving: dict) -> None:
    params = list(inspect.signature(H.estimate).parameters)
    assert params[:6] == ["t_ns", "gyro", "accel", "mag", "attitude", "quat0"]
    before = [a.copy() for a in (moving["gyro"], moving["mag"], moving["attitude"])]
    base = {s: run(moving, s).quat for s in H.SOURCES}
    corrupted = dict(moving, marker=moving["marker"].copy())
    corrupted["marker"][1:] = np.random.default_rng(1).normal(size=corrupted["marker"][1:].shape)
    for s in H.SOURCES:
        assert np.array_equal(run(corrupted, s).quat, base[s]), s
    for a, b in zip((moving["gyro"], moving["mag"], moving["attitude"]), before):
        assert np.array_equal(a, b)  # inputs untouched


def test_unknown_source_is_a_one_line_error(moving: dict) -> None:
    with pytest.raises(RiotlogError, match="unknown heading source 'vicon'") as e:
        run(moving, "vicon")
    assert "\n" not in str(e.value)


def test_auto_trusts_a_steady_magnetometer_and_falls_back_to_the_gyro_in_a_disturbed_one() -> None:
    """``auto``: the filter where the field's magnitude is steady (the room), the gyro where
    steel disturbs it (large scale); the choice is read from the IMU alone and recorded."""
    steady = spin(bias=0.0)
    h = run(steady, H.SOURCE_AUTO)
    assert h.info["heading"] == H.SOURCE_FILTER and h.info["heading_choice"].startswith("auto")
    disturbed = dict(steady)
    n = steady["mag"].shape[0]
    wobble = 1.0 + 0.5 * np.sin(np.arange(n) / 300.0)  # the field's magnitude swings ±50%
    disturbed["mag"] = steady["mag"] * wobble[:, None]
    assert not H.magnetometer_steady(disturbed["mag"])[0]
    h = run(disturbed, H.SOURCE_AUTO)
    assert h.info["heading"] == H.SOURCE_GYRO and "> 5.5" in h.info["heading_choice"]
    np.testing.assert_allclose(h.quat, run(disturbed, H.SOURCE_GYRO).quat)
    # the distorted field pulls the filter off the true heading; the gyro (no bias) is not
    err_filter = np.median(heading_error_deg(run(disturbed, H.SOURCE_FILTER).quat, steady["q_phone"]))
    err_auto = np.median(heading_error_deg(h.quat, steady["q_phone"]))
    assert err_auto < err_filter
