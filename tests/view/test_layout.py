"""riotlog.view.layout: the layouts are what Foxglove and Lichtblick import, with the panels and
topics of the versions asked for; the shipped one loads."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from riotlog.view import layout
from riotlog.errors import RiotlogError
from riotlog.schemas import channels as ch
from riotlog.schemas import names

VERSIONS = ["riot-by-sequence", "gru", names.VERSION_STATIONARY]


def validate(data: object) -> dict:
    """What Lichtblick's ``validateLayoutData`` checks on import, and that the panel tree and
    the panel settings name the same panels."""
    assert isinstance(data, dict)
    for key in ("configById", "globalVariables", "userNodes"):
        assert isinstance(data[key], dict), key
    assert isinstance(data["playbackConfig"]["speed"], (int, float))
    assert isinstance(data["layout"], (str, dict))

    def leaves(node) -> list[str]:
        if isinstance(node, str):
            return [node]
        assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
        return leaves(node["first"]) + leaves(node["second"])

    placed = leaves(data["layout"])
    assert sorted(placed) == sorted(data["configById"])
    assert all(pid.count("!") == 1 and pid.split("!")[1] for pid in placed)
    return data


def panels(data: dict, kind: str) -> list[dict]:
    return [c for pid, c in data["configById"].items() if pid.split("!")[0] == kind]


def _by_title(data: dict) -> dict[str, dict]:
    return {c["foxglovePanelTitle"]: c for c in panels(data, "Plot")}


def test_the_layout_has_a_3d_panel_plots_and_raw_messages_for_the_versions(tmp_path):
    out = tmp_path / "layout.json"
    assert layout.write_layout(out, VERSIONS) == out
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left
    data = validate(json.loads(out.read_text(encoding="utf-8")))
    assert sorted(pid.split("!")[0] for pid in data["configById"]) == [
        "3D", "Plot", "Plot", "Plot", "RawMessages"]

    (three_d,) = panels(data, "3D")
    assert three_d["followTf"] == names.FRAME_WORLD
    topics = three_d["topics"]
    trails = [names.TOPIC_GT_TRAIL] + [names.topic_est_trail(v) for v in VERSIONS]
    poses = [names.TOPIC_GT_POSE] + [names.topic_est_pose(v) for v in VERSIONS]
    tfs = [names.TOPIC_TF] + [names.topic_est_tf(v) for v in VERSIONS]
    assert sorted(topics) == sorted(trails + poses + tfs)
    assert all(topics[t]["visible"] for t in topics)
    assert all(topics[t]["type"] == "line" and len(topics[t]["gradient"]) == 2 for t in trails)
    assert all(topics[t]["type"] == "arrow" for t in poses)
    colors = [topics[t]["color"] for t in poses]
    assert len(set(colors)) == len(colors)  # the ground truth and each version: its own
    assert [topics[t]["gradient"][1] for t in trails] == [f"{c}ff" for c in colors]
    assert f"frame:{names.frame_est(VERSIONS[0])}" in three_d["transforms"]
    tf = three_d["scene"]["transforms"]
    assert tf["enablePreloading"] and tf["maxPreloadMessages"] >= layout.PRELOAD_MIN

    # one unit an axis: rotation rate and specific force in plots of their own
    plots = _by_title(data)
    gyro, accel = (plots[title] for _, title in layout.IMU_PLOT_FIELDS)
    error = plots["2D position error (m)"]
    assert [p["value"] for p in gyro["paths"]] == [
        f"{names.TOPIC_IMU}.angular_velocity.{axis}" for axis in "xyz"]
    assert [p["value"] for p in accel["paths"]] == [
        f"{names.TOPIC_IMU}.linear_acceleration.{axis}" for axis in "xyz"]
    assert [p["value"] for p in error["paths"]] == [
        f"{names.topic_est_error(v)}.error_m" for v in VERSIONS]
    for plot in (gyro, accel, error):
        # a column beside the traces, as wide as the longest label needs
        assert plot["legendDisplay"] == "left"
        longest = max(len(p["label"]) for p in plot["paths"])
        assert longest * layout.LEGEND_CHAR_PX <= plot["sidebarDimension"] <= layout.LEGEND_MAX_PX
        # from a file Lichtblick's follow window stays on its first range: the whole log
        # with the moving cursor instead
        assert "followingViewWidth" not in plot
        for p in plot["paths"]:
            assert p["enabled"] and p["timestampMethod"] == "receiveTime"
    assert [p["color"] for p in error["paths"]] == colors[1:]  # as in the 3D panel

    (raw,) = panels(data, "RawMessages")
    assert raw["topicPath"] == names.TOPIC_GT_POSE


def test_live_plots_follow_the_last_seconds():
    plots = _by_title(layout.build_layout(VERSIONS, live=True))
    assert [plots[t].get("followingViewWidth") for _, t in layout.IMU_PLOT_FIELDS] == [
        layout.IMU_WINDOW_S] * 2


def _visible_half_width(cam: dict) -> float:
    """Half the width of ground the camera sees at its target (looking down)."""
    return cam["distance"] * math.tan(math.radians(cam["fovy"] / 2))


@pytest.mark.parametrize("extent", [layout.OXIOD_ROOM, layout.Extent(10, 40, -46, 0, 160.0)],
                         ids=["vicon-room", "large-scale"])
def test_the_camera_frames_the_extent(extent):
    (three_d,) = panels(layout.build_layout(["a"], extent=extent), "3D")
    cam = three_d["cameraState"]
    cx, cy = extent.center
    assert cam["targetOffset"][:2] == pytest.approx([cx, cy], abs=0.01)
    half = _visible_half_width(cam)
    assert extent.size / 2 <= half <= extent.size  # all of it, and it fills most of the view
    grid = three_d["layers"]["riotlog-grid"]
    assert grid["size"] >= extent.size and grid["position"][:2] == pytest.approx([cx, cy], abs=0.01)
    # sizes follow the extent: a label a fortieth of it, readable from the camera's distance
    assert three_d["scene"]["transforms"]["labelSize"] == pytest.approx(
        min(max(extent.size / 40, 0.08), 1.0), abs=1e-3)


def test_follow_the_phone(tmp_path):
    data = layout.build_layout([], follow=names.FRAME_GT)
    (three_d,) = panels(data, "3D")
    assert (three_d["followTf"], three_d["followMode"]) == (names.FRAME_GT, "follow-position")


@pytest.mark.parametrize("versions, follow, message", [
    (["a", "a"], names.FRAME_WORLD, "version given twice: a"),
    ([""], names.FRAME_WORLD, "not a version name"),
    (["a"], "map", "follow frame 'map'"),
], ids=["duplicate", "empty", "unknown-frame"])
def test_bad_arguments_are_errors(tmp_path, versions, follow, message):
    out = tmp_path / "layout.json"
    with pytest.raises(RiotlogError, match=message):
        layout.write_layout(out, versions, follow=follow)
    assert not out.exists()


def test_a_folder_is_not_a_layout_file(tmp_path):
    with pytest.raises(RiotlogError, match="is a folder"):
        layout.write_layout(tmp_path, [])


def test_a_topic_the_path_syntax_cannot_spell_is_quoted():
    assert layout.message_path("/est/riot-1_a/error", "error_m") == "/est/riot-1_a/error.error_m"
    assert layout.message_path("/est/v1.2/error", "error_m") == '"/est/v1.2/error".error_m'
    assert layout.message_path('/est/a"b/error', "error_m") == '"/est/a\\"b/error".error_m'


def test_the_plotted_fields_are_fields_of_the_schemas():
    imu = ch.decoder(names.SCHEMA_IMU, ch.imu_schema().data)(b"")
    for field, _ in layout.IMU_PLOT_FIELDS:
        vector = imu.DESCRIPTOR.fields_by_name[field].message_type
        assert {f.name for f in vector.fields} >= set("xyz")
    err = ch.decoder(names.SCHEMA_ERROR, ch.error_schema().data)(b"")
    assert layout.ERROR_FIELD in err.DESCRIPTOR.fields_by_name


def test_the_shipped_layout_loads_and_is_the_layout_without_versions():
    shipped = Path(layout.__file__).parent / names.LAYOUTS_PACKAGE_DIR / names.LAYOUT_DEFAULT
    data = validate(json.loads(shipped.read_text(encoding="utf-8")))
    assert layout.default_layout() == data
    assert data == layout.build_layout([]), (
        "riotlog/view/layouts/default.json is stale: regenerate it with "
        "layout.write_layout(Path('riotlog/view/layouts/default.json'), [])")
    # useful on a freshly ingested log: no plot without series, the Vicon room framed
    assert all(p["paths"] for p in panels(data, "Plot"))
    assert layout.PANEL_ERROR not in data["configById"]
    (three_d,) = panels(data, "3D")
    assert _visible_half_width(three_d["cameraState"]) >= layout.OXIOD_ROOM.size / 2
    (three_d,) = panels(data, "3D")
    assert sorted(three_d["topics"]) == sorted([names.TOPIC_GT_TRAIL, names.TOPIC_GT_POSE,
                                                names.TOPIC_TF])


# --- on logs -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from riotlog.ingest import pipeline
    from riotlog.lake import logs
    from tests.helpers.raw import write_pair

    base = tmp_path_factory.mktemp("layout")
    write_pair(base / "root", "handheld/data1", 1, n=2000, seed=1)
    pipeline.ingest(base / "root", base / "lake")
    path = base / "lake" / "logs" / "handheld-data1-1.mcap"
    for v in ("model-1", "model-2"):
        t, gt, q = logs.decode_poses(logs.read_all(path).topic(names.TOPIC_GT_POSE))
        logs.write_estimates(logs.read_all(path), v, t, gt + 0.5, q, {"run": "test"}, gt=gt)
    return base / "lake"


def test_a_layout_for_a_log_frames_its_ground_truth_and_preloads_all_its_transforms(lake, tmp_path):
    from riotlog.lake import logs

    log = lake / "logs" / "handheld-data1-1.mcap"
    out = layout.write_layout(tmp_path / "l.json", None, log=log)
    data = validate(json.loads(out.read_text(encoding="utf-8")))
    (three_d,) = panels(data, "3D")
    # the log's versions, when none is asked for
    assert sorted(_by_title(data)["2D position error (m)"]["paths"][i]["label"]
                  for i in range(2)) == ["model-1", "model-2"]
    _, pos, _ = logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))
    cam = three_d["cameraState"]
    assert cam["targetOffset"][:2] == pytest.approx(
        [(pos[:, 0].min() + pos[:, 0].max()) / 2, (pos[:, 1].min() + pos[:, 1].max()) / 2], abs=0.2)
    assert _visible_half_width(cam) >= (np.ptp(pos[:, :2], axis=0).max() / 2) * 0.95
    # every transform message of the log fits the preload budget: labels stay on their arrows
    tf_topics = [names.TOPIC_TF] + [names.topic_est_tf(v) for v in ("model-1", "model-2")]
    counts = {c.topic: c.messages for c in logs.info(log).channels}
    assert sum(counts[t] for t in tf_topics) <= three_d["scene"]["transforms"]["maxPreloadMessages"]
    # and the lake's extent is the same room
    lake_out = layout.write_layout(tmp_path / "k.json", ["model-1"], lake=lake)
    (three_d_lake,) = panels(json.loads(lake_out.read_text()), "3D")
    assert three_d_lake["cameraState"]["targetOffset"] == pytest.approx(cam["targetOffset"], abs=0.01)


def test_framing_a_lake_or_a_log_that_is_not_there_is_one_line(tmp_path):
    with pytest.raises(RiotlogError, match="not a lake") as e:
        layout.write_layout(tmp_path / "l.json", [], lake=tmp_path)
    assert str(tmp_path) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="not both") as e:
        layout.write_layout(tmp_path / "l.json", [], lake=tmp_path, log=tmp_path / "x.mcap")
    assert "\n" not in str(e.value)
    assert not (tmp_path / "l.json").exists()


def test_every_frame_has_its_transform_first_at_the_log_start(lake):
    """No message placed in ``world`` comes before the transforms at the log's first time:
    a viewer opening the log finds every frame at once."""
    from mcap.reader import make_reader

    log = lake / "logs" / "handheld-data1-1.mcap"
    with open(log, "rb") as f:
        r = make_reader(f)
        t0 = r.get_summary().statistics.message_start_time
        first: dict[str, str] = {}  # per trajectory prefix: the first schema at t0
        seen_tf = set()
        for schema, channel, m in r.iter_messages(log_time_order=False):
            if m.log_time != t0:
                continue
            if schema.name == names.SCHEMA_TF:
                seen_tf.add(channel.topic)
            elif schema.name in (names.SCHEMA_POSE, names.SCHEMA_POSES):
                owner = names.TOPIC_TF if channel.topic.startswith("/gt") else \
                    channel.topic.rsplit("/", 1)[0] + "/tf"
                assert owner in seen_tf, f"{channel.topic} at t0 before {owner}"
                first.setdefault(owner, channel.topic)
    assert seen_tf == {names.TOPIC_TF, names.topic_est_tf("model-1"), names.topic_est_tf("model-2")}
    assert set(first) == seen_tf  # and each of those frames has its poses at t0, after it
