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
        "3D", "Plot", "Plot", "Plot", "Plot", "RawMessages"]

    (three_d,) = panels(data, "3D")
    topics = three_d["topics"]
    trails = [names.TOPIC_GT_TRAIL] + [names.topic_est_trail(v) for v in VERSIONS]
    paths = [names.TOPIC_GT_PATH] + [names.topic_est_path(v) for v in VERSIONS]
    travels = [names.TOPIC_GT_TRAVEL] + [names.topic_est_travel(v) for v in VERSIONS]
    poses = [names.TOPIC_GT_POSE] + [names.topic_est_pose(v) for v in VERSIONS]
    tfs = [names.TOPIC_TF] + [names.topic_est_tf(v) for v in VERSIONS]
    ellipses = [names.topic_est_ellipse(v) for v in VERSIONS]
    # no extent known: it may be a long walk, so the paths so far are there too
    assert sorted(topics) == sorted(trails + paths + travels + poses + tfs + ellipses
                                    + [names.TOPIC_GT_STATUS])
    assert all(topics[t]["visible"] for t in topics if t not in poses)
    assert not any(topics[t]["visible"] for t in poses)  # the default arrow: travel
    assert all(topics[t]["type"] == "line" and len(topics[t]["gradient"]) == 2
               for t in trails + paths)
    assert all(topics[t]["type"] == "arrow" for t in travels + poses)
    colors = [topics[t]["color"] for t in travels]
    assert len(set(colors)) == len(colors)  # the ground truth and each version: its own
    assert [topics[t]["gradient"][1] for t in trails] == [f"{c}ff" for c in colors]
    assert [topics[t]["color"] for t in poses] == colors
    assert f"frame:{names.frame_est(VERSIONS[0])}" in three_d["transforms"]
    tf = three_d["scene"]["transforms"]
    assert tf["enablePreloading"] and tf["maxPreloadMessages"] >= layout.PRELOAD_MIN
    assert tf["showLabel"]  # the layout draws versions: their labels show

    # one unit an axis: rotation rate and specific force in plots of their own
    plots = _by_title(data)
    gyro, accel = (plots[title] for _, title in layout.IMU_PLOT_FIELDS)
    models = plots[layout.ERROR_TITLES[layout.PANEL_ERROR]]
    baselines = plots[layout.ERROR_TITLES[layout.PANEL_ERROR_BASELINES]]
    assert [p["value"] for p in gyro["paths"]] == [
        f"{names.TOPIC_IMU}.angular_velocity.{axis}" for axis in "xyz"]
    assert [p["value"] for p in accel["paths"]] == [
        f"{names.TOPIC_IMU}.linear_acceleration.{axis}" for axis in "xyz"]
    assert [p["value"] for p in models["paths"] + baselines["paths"]] == [
        f"{names.topic_est_error(v)}.error_m" for v in VERSIONS]
    for plot in (gyro, accel, models, baselines):
        # a column beside the traces, as wide as the longest label needs
        assert plot["legendDisplay"] == "left"
        longest = max(len(p["label"]) for p in plot["paths"])
        assert longest * layout.LEGEND_CHAR_PX <= plot["sidebarDimension"] <= layout.LEGEND_MAX_PX
        # from a file Lichtblick's follow window stays on its first range: the whole log
        # with the moving cursor instead
        assert "followingViewWidth" not in plot
        for p in plot["paths"]:
            assert p["enabled"] and p["timestampMethod"] == "receiveTime"
    # as in the 3D panel
    assert [p["color"] for p in models["paths"] + baselines["paths"]] == colors[1:]

    (raw,) = panels(data, "RawMessages")
    assert raw["topicPath"] == names.TOPIC_GT_POSE


def _arrows(three_d: dict, pose: str, travel: str) -> dict[str, dict]:
    """The visible arrow topics of one trajectory, by what they show."""
    topics = three_d["topics"]
    return {what: topics[t] for what, t in (("attitude", pose), ("travel", travel))
            if topics[t]["visible"]}


@pytest.mark.parametrize("arrow", layout.ARROWS)
def test_the_arrow_chosen_reaches_every_trajectory(arrow, tmp_path):
    out = layout.write_layout(tmp_path / "l.json", VERSIONS, arrow=arrow)
    (three_d,) = panels(json.loads(out.read_text(encoding="utf-8")), "3D")
    trajectories = [(names.TOPIC_GT_POSE, names.TOPIC_GT_TRAVEL)] + [
        (names.topic_est_pose(v), names.topic_est_travel(v)) for v in VERSIONS]
    expected = {"travel": ["travel"], "attitude": ["attitude"], "both": ["attitude", "travel"]}
    axes = three_d["scene"]["transforms"]["axisScale"]
    for pose, travel in trajectories:
        shown = _arrows(three_d, pose, travel)
        assert sorted(shown) == expected[arrow], pose
        if arrow == "both":  # the attitude thinner and fainter than the direction of travel
            att, tr = shown["attitude"], shown["travel"]
            assert att["arrowScale"][1] < tr["arrowScale"][1]
            assert len(att["color"]) == 9 and int(att["color"][7:], 16) < 255
            assert att["color"][:7] == tr["color"]
    # beside a travel arrow the frame axes (the phone's raw attitude) are small
    alone = panels(layout.build_layout(VERSIONS, arrow="attitude"), "3D")[0]
    small = axes < alone["scene"]["transforms"]["axisScale"]
    assert small == (arrow != "attitude")


def test_an_unknown_arrow_is_an_error(tmp_path):
    with pytest.raises(RiotlogError, match="arrow 'up': expected one of travel, attitude, both"):
        layout.write_layout(tmp_path / "l.json", [], arrow="up")
    assert not (tmp_path / "l.json").exists()


def test_the_cli_passes_the_arrow(tmp_path, capsys):
    from riotlog.app import cli

    for arrow in layout.ARROWS:
        out = tmp_path / f"{arrow}.json"
        assert cli.main(["layout", "--version", "v", "--arrow", arrow, str(out)]) == 0
        (three_d,) = panels(json.loads(out.read_text(encoding="utf-8")), "3D")
        assert three_d["topics"][names.topic_est_pose("v")]["visible"] == (arrow != "travel")
        assert three_d["topics"][names.topic_est_travel("v")]["visible"] == (arrow != "attitude")
    out = tmp_path / "default.json"
    assert cli.main(["layout", "--version", "v", str(out)]) == 0  # travel, by default
    (three_d,) = panels(json.loads(out.read_text(encoding="utf-8")), "3D")
    assert not three_d["topics"][names.topic_est_pose("v")]["visible"]


def test_live_plots_follow_the_last_seconds():
    plots = _by_title(layout.build_layout(VERSIONS, live=True))
    assert [plots[t].get("followingViewWidth") for _, t in layout.IMU_PLOT_FIELDS] == [
        layout.IMU_WINDOW_S] * 2


def _visible_half_width(cam: dict) -> float:
    """Half the width of ground the camera sees at its target (looking down)."""
    return cam["distance"] * math.tan(math.radians(cam["fovy"] / 2))


def _label_stack_m(three_d: dict) -> float:
    """How far below a frame's point its lowest label slot reaches, m, from the layout."""
    size = three_d["scene"]["transforms"]["labelSize"]
    return max(-f.get("xyzOffset", [0, 0, 0])[1] for f in three_d["transforms"].values()) + size


@pytest.mark.parametrize("extent", [layout.OXIOD_ROOM, layout.Extent(10, 40, -46, 0, 160.0)],
                         ids=["vicon-room", "large-scale"])
def test_the_camera_frames_the_extent(extent):
    (three_d,) = panels(layout.build_layout(["a"], extent=extent), "3D")
    cam = three_d["cameraState"]
    # the extent and, below it, room for the labels' stack of a frame at its lowest point
    stack = _label_stack_m(three_d)
    assert 0 < stack < extent.size / 5
    framed = layout.Extent(extent.x0, extent.x1, extent.y0 - stack, extent.y1)
    cx, cy = framed.center
    assert cam["targetOffset"][:2] == pytest.approx([cx, cy], abs=0.01)
    half = _visible_half_width(cam)
    assert framed.size / 2 <= half <= framed.size  # all of it, and it fills most of the view
    grid = three_d["layers"]["riotlog-grid"]
    assert grid["size"] >= extent.size and grid["position"][:2] == pytest.approx([cx, cy], abs=0.01)
    # sizes follow the extent: a label a fortieth of it, readable from the camera's distance
    assert three_d["scene"]["transforms"]["labelSize"] == pytest.approx(
        min(max(extent.size / 40, 0.08), 1.0), abs=1e-3)


@pytest.mark.parametrize("extent, long_walk", [
    (layout.OXIOD_ROOM, False), (layout.Extent(0, 14.9, 0, 3), False),
    (layout.Extent(0, 15.1, 0, 3), True), (layout.Extent(10, 40, -46, 0, 160.0), True),
    (None, True)], ids=["vicon-room", "under-15m", "over-15m", "large-scale", "not-known"])
def test_a_long_walk_draws_the_whole_path_so_far_under_the_trail(extent, long_walk):
    (three_d,) = panels(layout.build_layout(["a", "b"], extent=extent), "3D")
    topics = three_d["topics"]
    paths = [names.TOPIC_GT_PATH, names.topic_est_path("a"), names.topic_est_path("b")]
    trails = [names.TOPIC_GT_TRAIL, names.topic_est_trail("a"), names.topic_est_trail("b")]
    assert all((p in topics) == long_walk for p in paths)
    for path, trail in zip(paths, trails) if long_walk else ():
        p, t = topics[path], topics[trail]
        assert p["visible"] and p["type"] == "line"
        # the trail stays on top: wider, and opaque where the path is faint
        assert p["lineWidth"] < t["lineWidth"]
        assert p["gradient"][0][:7] == t["gradient"][1][:7]  # the trajectory's colour
        assert all(int(g[7:], 16) < 255 for g in p["gradient"])


def test_the_framed_extent_holds_the_estimates_that_stay_near_the_ground_truth():
    gt = layout.Extent(0, 4, 0, 6, 100.0)  # size 6
    near = layout.Extent(-5, 3, 1, 11)  # within 6 m of every side
    far = layout.Extent(20, 30, 0, 6)  # 16 m beyond the right side
    edge = layout.Extent(-6, 10, -6, 12)  # exactly one size beyond each side: held
    extent, held = layout.union_extent(gt, {"near": near, "far": far, "edge": edge})
    assert held == ["near", "edge"]
    assert (extent.x0, extent.x1, extent.y0, extent.y1, extent.duration_s) == (
        -6, 10, -6, 12, 100.0)
    extent, held = layout.union_extent(gt, {"far": far})
    assert held == [] and extent == gt
    just_out = layout.Extent(0, 10.01, 0, 6)
    assert layout.union_extent(gt, {"x": just_out})[1] == []


def test_the_ellipses_and_the_ground_truth_status_are_drawn():
    (three_d,) = panels(layout.build_layout(VERSIONS, extent=layout.OXIOD_ROOM), "3D")
    topics = three_d["topics"]
    for i, v in enumerate(VERSIONS):
        e = topics[names.topic_est_ellipse(v)]
        # the version's colour, a little transparent, over the message's grey
        assert e["visible"] and e["color"][:7] == layout.version_color(i)
        assert 0 < int(e["color"][7:], 16) < 255
        assert e["color"][:7] == topics[names.topic_est_travel(v)]["color"]
    assert topics[names.TOPIC_GT_STATUS]["visible"]
    assert "color" not in topics[names.TOPIC_GT_STATUS]  # its own colours


def _label_boxes(three_d: dict) -> dict[str, tuple[float, float, float, float]]:
    """Each frame's label box (x0, x1, y0, y1 in world, m) when every frame is at one point:
    a label is labelSize high and LABEL_CHAR_WIDTH x labelSize a character wide, centred on
    its frame's position plus the frame's xyzOffset (where ``editable`` is on)."""
    tf = three_d["scene"]["transforms"]
    size = tf["labelSize"]
    boxes = {}
    for key, frame in three_d["transforms"].items():
        name = key.removeprefix("frame:")
        # the root takes no offset (Lichtblick offsets a frame's transform to its parent);
        # a large-scale walk starts at its origin
        assert name != names.FRAME_WORLD or "xyzOffset" not in frame
        dx, dy, _ = frame.get("xyzOffset", [0, 0, 0]) if tf.get("editable") else [0, 0, 0]
        half_w = layout.LABEL_CHAR_WIDTH * size * len(name) / 2
        boxes[name] = (dx - half_w, dx + half_w, dy - size / 2, dy + size / 2)
    return boxes


@pytest.mark.parametrize("extent", [layout.OXIOD_ROOM, layout.Extent(10, 40, -46, 0, 160.0),
                                    None], ids=["vicon-room", "large-scale", "not-known"])
def test_the_labels_of_frames_at_one_point_do_not_overlap(extent):
    versions = VERSIONS + ["pdr", "a-much-longer-version-name", "x"]
    (three_d,) = panels(layout.build_layout(versions, extent=extent), "3D")
    boxes = _label_boxes(three_d)
    assert sorted(boxes) == sorted([names.FRAME_WORLD, names.FRAME_GT]
                                   + [names.frame_est(v) for v in versions])
    items = list(boxes.items())
    for i, (a, (ax0, ax1, ay0, ay1)) in enumerate(items):
        for b, (bx0, bx1, by0, by1) in items[i + 1:]:
            apart = ax1 <= bx0 or bx1 <= ax0 or ay1 <= by0 or by1 <= ay0
            assert apart, f"labels {a} and {b} overlap"
    # slot k a step of LABEL_SLOT_STEP label sizes below slot k - 1, in world -y
    size = three_d["scene"]["transforms"]["labelSize"]
    ys = [three_d["transforms"][f"frame:{f}"]["xyzOffset"][1]
          for f in [names.FRAME_GT] + [names.frame_est(v) for v in versions]]
    assert np.diff([0.0] + ys) == pytest.approx(-layout.LABEL_SLOT_STEP * size, abs=2e-3)


def test_the_error_plots_keep_models_and_baselines_apart_each_on_its_own_scale():
    versions = ["riot-small", "pdr", "gru-small", "stationary"]
    data = layout.build_layout(versions)
    plots = _by_title(data)
    models = plots[layout.ERROR_TITLES[layout.PANEL_ERROR]]
    baselines = plots[layout.ERROR_TITLES[layout.PANEL_ERROR_BASELINES]]
    assert [p["label"] for p in models["paths"]] == ["riot-small", "gru-small"]
    assert [p["label"] for p in baselines["paths"]] == ["pdr", "stationary"]
    for plot in (models, baselines):
        assert plot["minYValue"] == 0 and "maxYValue" not in plot  # automatic top
        widths = [p["lineSize"] for p in plot["paths"]]
        # coincident lines show: each its own width, the last listed (drawn first) widest
        assert widths == sorted(widths) and len(set(widths)) == len(widths)
        assert widths[0] >= 1 and all(p["showLine"] for p in plot["paths"])
    # the colours are the versions' own, as in the 3D panel
    assert [p["color"] for p in baselines["paths"]] == [layout.version_color(1),
                                                        layout.version_color(3)]
    # only panels with series
    only_models = layout.build_layout(["riot-small"])["configById"]
    assert layout.PANEL_ERROR in only_models and layout.PANEL_ERROR_BASELINES not in only_models
    only_baselines = layout.build_layout(["pdr"])["configById"]
    assert layout.PANEL_ERROR not in only_baselines
    assert layout.PANEL_ERROR_BASELINES in only_baselines
    validate(layout.build_layout(["pdr"]))


def test_many_series_stay_within_the_widest_line():
    assert layout.line_sizes(1) == [layout.LINE_SIZE_MIN]
    assert layout.line_sizes(3) == [1.0, 3.5, 6.0]
    widths = layout.line_sizes(12)
    assert widths[0] == layout.LINE_SIZE_MIN and widths[-1] == pytest.approx(layout.LINE_SIZE_MAX)
    assert all(b > a for a, b in zip(widths, widths[1:]))


def test_a_log_s_records_say_which_versions_are_baselines():
    assert layout.split_baselines(["a", "pdr", "b"]) == (["a", "b"], ["pdr"])
    # a record's kind wins over the name
    assert layout.split_baselines(["a", "pdr", "b"], {"a": "baseline", "pdr": "model"}) == (
        ["pdr", "b"], ["a"])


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
    # useful on a freshly ingested log: no plot without series
    assert all(p["paths"] for p in panels(data, "Plot"))
    assert layout.PANEL_ERROR not in data["configById"]
    assert layout.PANEL_ERROR_BASELINES not in data["configById"]
    (three_d,) = panels(data, "3D")
    # a log it has never seen: it follows the ground truth, at a distance that holds the
    # whole Vicon room from any point of it (half the view at least the room's larger side)
    # and a walk's surroundings, with the path so far of a long walk
    assert (three_d["followTf"], three_d["followMode"]) == (names.FRAME_GT, "follow-position")
    assert three_d["cameraState"]["targetOffset"] == [0, 0, 0]
    assert _visible_half_width(three_d["cameraState"]) >= layout.OXIOD_ROOM.size
    assert sorted(three_d["topics"]) == sorted([
        names.TOPIC_GT_TRAIL, names.TOPIC_GT_PATH, names.TOPIC_GT_TRAVEL, names.TOPIC_GT_POSE,
        names.TOPIC_TF, names.TOPIC_GT_STATUS])
    # every frame of a log shows, also of versions it does not draw: no labels
    assert three_d["scene"]["transforms"]["showLabel"] is False
    # the budget: 10 /tf topics over 900 s, as the docs say
    assert three_d["scene"]["transforms"]["maxPreloadMessages"] == 230_000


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
    t, gt, q = logs.decode_poses(logs.read_all(path).topic(names.TOPIC_GT_POSE))
    # near the ground truth, and one far off; "steady" is a baseline by its record alone
    for v, shift, meta in (("model-1", 0.5, {"run": "test"}), ("model-2", 0.5, {"run": "test"}),
                           ("drifter", 100.0, {"run": "test"}),
                           ("steady", 0.0, {names.ESTIMATE_KIND_KEY: names.ESTIMATE_KIND_BASELINE})):
        logs.write_estimates(logs.read_all(path), v, t, gt + shift, q, meta, gt=gt)
    return base / "lake"


LOG_VERSIONS = ["drifter", "model-1", "model-2", "steady"]


def test_a_layout_for_a_log_frames_its_ground_truth_and_the_estimates_near_it(lake, tmp_path):
    from riotlog.lake import logs

    log = lake / "logs" / "handheld-data1-1.mcap"
    out = layout.write_layout(tmp_path / "l.json", None, log=log)
    data = validate(json.loads(out.read_text(encoding="utf-8")))
    (three_d,) = panels(data, "3D")
    # the log's versions, when none is asked for; its record makes "steady" a baseline
    plots = _by_title(data)
    assert [p["label"] for p in plots[layout.ERROR_TITLES[layout.PANEL_ERROR]]["paths"]] == [
        "drifter", "model-1", "model-2"]
    assert [p["label"] for p in
            plots[layout.ERROR_TITLES[layout.PANEL_ERROR_BASELINES]]["paths"]] == ["steady"]
    framing = layout.log_framing(log)
    assert framing.versions == LOG_VERSIONS
    assert framing.framed == ["model-1", "model-2", "steady"]  # not the one 100 m off
    assert framing.kinds == {"steady": names.ESTIMATE_KIND_BASELINE}
    _, pos, _ = logs.decode_poses(logs.read_all(log).topic(names.TOPIC_GT_POSE))
    lo, hi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0) + 0.5  # and the estimates 0.5 m off
    lo[1] -= _label_stack_m(three_d)  # and the labels' stack below
    cam = three_d["cameraState"]
    assert cam["targetOffset"][:2] == pytest.approx(list((lo + hi) / 2), abs=0.2)
    assert _visible_half_width(cam) >= (hi - lo).max() / 2 * 0.95
    assert three_d["scene"]["transforms"]["showLabel"]
    # every transform message of the log fits the preload budget: labels stay on their arrows
    tf_topics = [names.TOPIC_TF] + [names.topic_est_tf(v) for v in LOG_VERSIONS]
    counts = {c.topic: c.messages for c in logs.info(log).channels}
    assert sum(counts[t] for t in tf_topics) <= three_d["scene"]["transforms"]["maxPreloadMessages"]
    # the lake's extent is the room of its ground truth alone
    lake_out = layout.write_layout(tmp_path / "k.json", ["model-1"], lake=lake)
    (three_d_lake,) = panels(json.loads(lake_out.read_text()), "3D")
    glo, ghi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0)
    glo[1] -= _label_stack_m(three_d_lake)
    assert three_d_lake["cameraState"]["targetOffset"][:2] == pytest.approx(
        list((glo + ghi) / 2), abs=0.2)
    # a layout asked for the log's arrows by the CLI: the same log, its attitude arrows
    from riotlog.app import cli

    att = tmp_path / "att.json"
    assert cli.main(["layout", "--log", str(log), "--arrow", "attitude", str(att)]) == 0
    (three_d_att,) = panels(json.loads(att.read_text()), "3D")
    assert all(three_d_att["topics"][names.topic_est_pose(v)]["visible"] for v in LOG_VERSIONS)
    assert not any(three_d_att["topics"][names.topic_est_travel(v)]["visible"]
                   for v in LOG_VERSIONS)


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
    assert seen_tf == {names.TOPIC_TF, *(names.topic_est_tf(v) for v in LOG_VERSIONS)}
    assert set(first) == seen_tf  # and each of those frames has its poses at t0, after it
