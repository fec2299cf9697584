"""Viewer layouts for riotlog logs, in the form Foxglove and Lichtblick import.

A layout file is the JSON the apps export and import ("Import from file..."):
``{configById, globalVariables, userNodes, playbackConfig, layout}``, where ``configById``
maps a panel id ``<PanelType>!<name>`` to the panel's settings and ``layout`` is the tree
of splits that places the panels. The layout built here has:

- a 3D panel in the ``world`` frame (or following the phone): the ground truth's trail
  (``/gt/trail``, drawn as a line), its pose (``/gt/pose``, an arrow) and transform
  (``/tf``), and each estimate version's trail, pose and transform in a colour of its own;
- a Plot panel of the IMU: rotation rate and specific force, x, y, z, the last 10 s;
- a Plot panel of each version's 2D position error (``/est/V/error.error_m``) over time;
- a Raw Messages panel on ``/gt/pose``;
- with ``attention`` versions, an Image panel a version on ``/est/V/attention`` (the maps
  ``riotlog attention V --into-log`` writes).

The panel settings keys are those of Lichtblick's panels (``ThreeDeeRender``: ``topics``
with ``visible``, ``type``, ``color``, ``gradient``, ``lineWidth``; ``Plot``: ``paths``
with ``value``, ``enabled``, ``timestampMethod``), which the Foxglove app shares.
``riotlog/view/layouts/default.json`` is :func:`build_layout` with no version.
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

from riotlog import atomic
from riotlog.errors import RiotlogError
from riotlog.schemas import names

#: colours: the ground truth, then one a version, in order (then again from the start)
GT_COLOR = "#2ca02c"
VERSION_COLORS = ("#1f77b4", "#ff7f0e", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                  "#17becf", "#bcbd22", "#7f7f7f")
#: the oldest pose of a trail is drawn with this opacity, the newest opaque
TRAIL_FADE = 0.25
TRAIL_WIDTH_M = 0.15  #: wide enough to see when the camera takes in estimates that drift
ARROW_SCALE = [1.2, 0.25, 0.25]  #: shaft length, head width and height, m
#: x, y, z of each IMU field in the IMU plot
IMU_COLORS = (("#e41a1c", "#4daf4a", "#377eb8"), ("#ff7f00", "#a65628", "#984ea3"))
IMU_WINDOW_S = 10  #: the IMU plot shows the last IMU_WINDOW_S seconds

#: fields of riotlog.Imu and riotlog.PositionError the plots draw
#: (schemas.channels.IMU_FIELDS and ERROR_FIELDS define them; a test checks they exist)
IMU_PLOT_FIELDS = (("angular_velocity", "rotation rate (rad/s)"),
                   ("linear_acceleration", "specific force (m/s²)"))
ERROR_FIELD = "error_m"

PANEL_3D = "3D!riotlog"
PANEL_IMU = "Plot!riotlog-imu"
PANEL_ERROR = "Plot!riotlog-error"
PANEL_RAW = "RawMessages!riotlog"
PANEL_IMAGE_PREFIX = "Image!riotlog-attention-"  #: + the version's index
#: the panel title key of each app (Lichtblick renamed Foxglove's)
TITLE_KEYS = ("foxglovePanelTitle", "lichtblickPanelTitle")
FOLLOW_FRAMES = (names.FRAME_WORLD, names.FRAME_GT)

_PLAIN_TOPIC = re.compile(r"^(/[A-Za-z0-9_-]*)+$")


def message_path(topic: str, *fields: str) -> str:
    """A message path (``/imu.angular_velocity.x``); a topic the path syntax cannot spell
    plainly (a version named ``v1.2``) is quoted."""
    if not _PLAIN_TOPIC.match(topic):
        topic = '"' + topic.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return ".".join((topic, *fields))


def version_color(i: int) -> str:
    return VERSION_COLORS[i % len(VERSION_COLORS)]


def _with_alpha(color: str, alpha: float) -> str:
    """``#rrggbb`` with an opacity: ``#rrggbbaa``."""
    return f"{color}{round(alpha * 255):02x}"


def _titled(title: str, config: dict) -> dict:
    return {**{k: title for k in TITLE_KEYS}, **config}


def _trajectory_topics(pose: str, trail: str, tf: str, color: str) -> dict:
    return {
        trail: {"visible": True, "type": "line", "lineWidth": TRAIL_WIDTH_M,
                "gradient": [_with_alpha(color, TRAIL_FADE), _with_alpha(color, 1)]},
        pose: {"visible": True, "type": "arrow", "color": color,
               "arrowScale": ARROW_SCALE, "showCovariance": False},
        tf: {"visible": True},
    }


def _panel_3d(versions: list[str], follow: str) -> dict:
    topics = _trajectory_topics(names.TOPIC_GT_POSE, names.TOPIC_GT_TRAIL, names.TOPIC_TF,
                                GT_COLOR)
    frames = {f"frame:{names.FRAME_WORLD}": {"visible": True},
              f"frame:{names.FRAME_GT}": {"visible": True}}
    for i, v in enumerate(versions):
        topics.update(_trajectory_topics(names.topic_est_pose(v), names.topic_est_trail(v),
                                         names.topic_est_tf(v), version_color(i)))
        frames[f"frame:{names.frame_est(v)}"] = {"visible": True}
    grid = "riotlog-grid"
    return _titled("trajectories", {
        # far enough to take in estimates that drift well out of the 3 x 5.5 m room
        "cameraState": {"perspective": True, "distance": 40, "phi": 25, "thetaOffset": 0,
                        "targetOffset": [0, 0, 0], "target": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 5000},
        "followMode": "follow-pose" if follow == names.FRAME_WORLD else "follow-position",
        "followTf": follow,
        # no frame-to-parent lines (they look like trajectories), readable frame labels
        "scene": {"transforms": {"axisScale": 0.3, "labelSize": 0.6, "lineWidth": 0,
                                 "enablePreloading": True}},
        "transforms": frames,
        "topics": topics,
        "layers": {grid: {"visible": True, "frameLocked": True, "label": "Grid",
                          "instanceId": grid, "layerId": "foxglove.Grid",
                          "frameId": names.FRAME_WORLD, "size": 40, "divisions": 40,
                          "lineWidth": 1, "color": "#a0a0a080", "position": [0, 0, 0],
                          "rotation": [0, 0, 0], "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal",
                    "pointTopic": "/clicked_point", "poseEstimateTopic": "/initialpose",
                    "poseEstimateXDeviation": 0.5, "poseEstimateYDeviation": 0.5,
                    "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    })


def _plot(title: str, paths: list[dict], **extra) -> dict:
    return _titled(title, {
        "paths": paths, "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
        "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
        "xAxisVal": "timestamp", "sidebarDimension": 240, **extra,
    })


def _series(value: str, label: str, color: str) -> dict:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime",
            "label": label, "color": color}


def _panel_imu() -> dict:
    paths = [_series(message_path(names.TOPIC_IMU, field, axis), f"{what} {axis}", color)
             for (field, what), colors in zip(IMU_PLOT_FIELDS, IMU_COLORS)
             for axis, color in zip("xyz", colors)]
    return _plot("IMU: " + ", ".join(what for _, what in IMU_PLOT_FIELDS), paths,
                 followingViewWidth=IMU_WINDOW_S)


def _panel_error(versions: list[str]) -> dict:
    paths = [_series(message_path(names.topic_est_error(v), ERROR_FIELD), v, version_color(i))
             for i, v in enumerate(versions)]
    return _plot("2D position error (m)", paths, minYValue=0, yAxisLabel="m")


def _panel_image(version: str) -> dict:
    return _titled(f"{version}: self-attention (encoder layers down, heads across)", {
        "cameraState": {"distance": 20, "perspective": True, "phi": 60, "target": [0, 0, 0],
                        "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                        "thetaOffset": 45, "fovy": 45, "near": 0.5, "far": 5000},
        "followMode": "follow-pose", "scene": {}, "transforms": {}, "topics": {},
        "layers": {}, "publish": {"type": "point"},
        "imageMode": {"imageTopic": names.topic_est_attention(version), "colorMode": "rgb",
                      "calibrationTopic": None, "synchronize": False, "rotation": 0,
                      "flipHorizontal": False, "flipVertical": False, "minValue": 0,
                      "maxValue": 1},
    })


def _check(versions: list[str], follow: str) -> list[str]:
    versions = list(versions)
    for v in versions:
        if not isinstance(v, str) or not v.strip() or v != v.strip():
            raise RiotlogError(f"not a version name: {v!r}")
    dup = sorted({v for v in versions if versions.count(v) > 1})
    if dup:
        raise RiotlogError(f"version given twice: {', '.join(dup)}")
    if follow not in FOLLOW_FRAMES:
        raise RiotlogError(f"follow frame {follow!r}: expected one of {', '.join(FOLLOW_FRAMES)}")
    return versions


def build_layout(versions: list[str], *, follow: str = names.FRAME_WORLD,
                 attention: list[str] | None = None) -> dict:
    """The layout of a log holding estimate versions ``versions`` (in colour order);
    ``follow``: the 3D panel's frame, ``world`` or ``phone_gt``; ``attention``: versions
    whose ``/est/V/attention`` image channel gets an Image panel."""
    versions = _check(versions, follow)
    attention = _check(list(attention or []), follow)
    layout = {
        "configById": {
            PANEL_3D: _panel_3d(versions, follow),
            PANEL_IMU: _panel_imu(),
            PANEL_ERROR: _panel_error(versions),
            PANEL_RAW: {"topicPath": names.TOPIC_GT_POSE, "diffEnabled": False,
                        "diffMethod": "custom", "diffTopicPath": "",
                        "showFullMessageForDiff": False},
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {
            "direction": "row", "splitPercentage": 55, "first": PANEL_3D,
            "second": {"direction": "column", "splitPercentage": 40, "first": PANEL_IMU,
                       "second": {"direction": "column", "splitPercentage": 60,
                                  "first": PANEL_ERROR, "second": PANEL_RAW}},
        },
    }
    if attention:
        images = [f"{PANEL_IMAGE_PREFIX}{i}" for i in range(len(attention))]
        for panel, v in zip(images, attention):
            layout["configById"][panel] = _panel_image(v)
        tree: str | dict = images[-1]
        for panel in reversed(images[:-1]):
            tree = {"direction": "column", "first": panel, "second": tree}
        layout["layout"] = {"direction": "row", "splitPercentage": 70,
                            "first": layout["layout"], "second": tree}
    return layout


def dumps(layout: dict) -> str:
    return json.dumps(layout, indent=2, ensure_ascii=False) + "\n"


def write_layout(out: Path, versions: list[str], *, follow: str = names.FRAME_WORLD,
                 attention: list[str] | None = None) -> Path:
    """Write :func:`build_layout` to ``out`` (atomically, replacing it); returns ``out``."""
    out = Path(out)
    text = dumps(build_layout(versions, follow=follow, attention=attention))
    if out.is_dir():
        raise RiotlogError(f"{out}: is a folder, expected a layout file name (layout.json)")
    try:
        atomic.write_bytes(out, text.encode("utf-8"))
    except OSError as e:
        raise RiotlogError(f"{out}: cannot write it ({e.strerror or e})") from e
    return out


def default_layout() -> dict:
    """The layout shipped with the package (``riotlog/view/layouts/default.json``)."""
    f = resources.files("riotlog.view").joinpath(names.LAYOUTS_PACKAGE_DIR, names.LAYOUT_DEFAULT)
    return json.loads(f.read_text(encoding="utf-8"))
