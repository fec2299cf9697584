"""riotlog.view.layout: the layouts are what Foxglove and Lichtblick import, with the panels and
topics of the versions asked for; the shipped one loads."""

from __future__ import annotations

import json
from pathlib import Path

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


def test_the_layout_has_a_3d_panel_plots_and_raw_messages_for_the_versions(tmp_path):
    out = tmp_path / "layout.json"
    assert layout.write_layout(out, VERSIONS) == out
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left
    data = validate(json.loads(out.read_text(encoding="utf-8")))
    assert sorted(pid.split("!")[0] for pid in data["configById"]) == [
        "3D", "Plot", "Plot", "RawMessages"]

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

    imu, error = sorted(panels(data, "Plot"), key=lambda c: c["foxglovePanelTitle"])[::-1]
    assert [p["value"] for p in imu["paths"]] == [
        f"{names.TOPIC_IMU}.{field}.{axis}"
        for field in ("angular_velocity", "linear_acceleration") for axis in "xyz"]
    assert [p["value"] for p in error["paths"]] == [
        f"{names.topic_est_error(v)}.error_m" for v in VERSIONS]
    for p in imu["paths"] + error["paths"]:
        assert p["enabled"] and p["timestampMethod"] == "receiveTime"
    assert [p["color"] for p in error["paths"]] == colors[1:]  # as in the 3D panel

    (raw,) = panels(data, "RawMessages")
    assert raw["topicPath"] == names.TOPIC_GT_POSE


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
        "riotlog/layouts/default.json is stale: regenerate it with "
        "layout.write_layout(Path('riotlog/layouts/default.json'), [])")
    (three_d,) = panels(data, "3D")
    assert sorted(three_d["topics"]) == sorted([names.TOPIC_GT_TRAIL, names.TOPIC_GT_POSE,
                                                names.TOPIC_TF])
