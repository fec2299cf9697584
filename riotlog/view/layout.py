"""Viewer layouts for riotlog logs, in the form Foxglove and Lichtblick import.

A layout file is the JSON the apps export and import ("Import from file..."):
``{configById, globalVariables, userNodes, playbackConfig, layout}``, where ``configById``
maps a panel id ``<PanelType>!<name>`` to the panel's settings and ``layout`` is the tree
of splits that places the panels. The layout built here has:

- a 3D panel in the ``world`` frame (or following the phone): the ground truth's trail
  (``/gt/trail``, drawn as a line), its pose (``/gt/pose``, an arrow) and transform
  (``/tf``), and each estimate version's trail, pose and transform in a colour of its own;
  the camera frames the ground truth's extent (:class:`Extent`: the lake's, a log's, or
  OxIOD's Vicon room), sizes of lines, arrows and labels follow that extent, and the
  transform preload budget covers the whole log;
- a Plot panel of the rotation rate (rad/s) and one of the specific force (m/s²): one unit
  an axis;
- with versions, a Plot panel of each version's 2D position error (``/est/V/error.error_m``);
- a Raw Messages panel on ``/gt/pose``;
- with ``attention`` versions, an Image panel a version on ``/est/V/attention`` (the maps
  ``riotlog attention V --into-log`` writes).

Plots show the whole log with the playback cursor moving over it. From a file, Lichtblick's
Plot panel does not re-render when only the playback time changes (its PlotCoordinator
renders when the data range or the datasets change, and a file's range is the whole log
from the start), so a ``followingViewWidth`` window stays on its first range; live, data
arrives with the time and the window follows. ``live=True`` writes the following window
(the last IMU_WINDOW_S seconds) for ``riotlog replay``.

The panel settings keys are those of Lichtblick's panels (``ThreeDeeRender``: ``topics``
with ``visible``, ``type``, ``color``, ``gradient``, ``lineWidth``, ``scene.transforms``
with ``maxPreloadMessages``; ``Plot``: ``paths`` with ``value``, ``enabled``,
``timestampMethod``, ``legendDisplay``), which the Foxglove app shares.
``riotlog/view/layouts/default.json`` is :func:`build_layout` with no version and
:data:`OXIOD_ROOM`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from riotlog import atomic
from riotlog.errors import RiotlogError
from riotlog.schemas import names

#: colours: the ground truth, then one a version, in order (then again from the start)
GT_COLOR = "#2ca02c"
VERSION_COLORS = ("#1f77b4", "#ff7f0e", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                  "#17becf", "#bcbd22", "#7f7f7f")
#: the oldest pose of a trail is drawn with this opacity, the newest opaque
TRAIL_FADE = 0.25
#: x, y, z of each IMU field in its plot
IMU_COLORS = (("#e41a1c", "#4daf4a", "#377eb8"), ("#ff7f00", "#a65628", "#984ea3"))
IMU_WINDOW_S = 10  #: live, the IMU plots show the last IMU_WINDOW_S seconds

#: fields of riotlog.Imu and riotlog.PositionError the plots draw, each with its plot's title
#: (schemas.channels.IMU_FIELDS and ERROR_FIELDS define them; a test checks they exist)
IMU_PLOT_FIELDS = (("angular_velocity", "rotation rate (rad/s)"),
                   ("linear_acceleration", "specific force (m/s²)"))
ERROR_FIELD = "error_m"
#: legends in a column left of the plot, not floating over the traces; "top" stacks one
#: 30 px row a series above the plot, which left a 250 px panel a third of its height
LEGEND = "left"
#: the legend column's width (px, Lichtblick's ``sidebarDimension``): the colour swatch and
#: padding, and this much a character of the longest label (13 px Inter), within these bounds
LEGEND_BASE_PX, LEGEND_CHAR_PX, LEGEND_MIN_PX, LEGEND_MAX_PX = 56, 8, 64, 240

PANEL_3D = "3D!riotlog"
PANEL_IMU = ("Plot!riotlog-gyro", "Plot!riotlog-accel")  #: one a field of IMU_PLOT_FIELDS
PANEL_ERROR = "Plot!riotlog-error"
PANEL_RAW = "RawMessages!riotlog"
PANEL_IMAGE_PREFIX = "Image!riotlog-attention-"  #: + the version's index
#: the panel title key of each app (Lichtblick renamed Foxglove's)
TITLE_KEYS = ("foxglovePanelTitle", "lichtblickPanelTitle")
FOLLOW_FRAMES = (names.FRAME_WORLD, names.FRAME_GT)

#: Lichtblick keeps this many transform messages when it preloads them (its default, 10,000,
#: lasts 100 s of five /tf topics at 20 Hz); the layout sets at least this
PRELOAD_MIN = 10_000
#: transform topics assumed where the log is not known (the ground truth and 9 versions)
PRELOAD_FRAMES_UNKNOWN = 10
#: seconds assumed where the logs' length is not known (the longest OxIOD sequence: 303 s)
PRELOAD_DURATION_UNKNOWN_S = 900.0

_PLAIN_TOPIC = re.compile(r"^(/[A-Za-z0-9_-]*)+$")


@dataclass(frozen=True)
class Extent:
    """The ground truth's extent in the x-y plane of ``world`` (m), what the camera frames,
    and the longest log's duration (s; None: not known)."""

    x0: float
    x1: float
    y0: float
    y1: float
    duration_s: float | None = None

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def size(self) -> float:
        """The larger side, m (at least 1)."""
        return max(self.x1 - self.x0, self.y1 - self.y0, 1.0)


#: OxIOD's Vicon room: the 0.5-99.5 percentiles of x and y over the 28 Vicon sequences of the
#: published corpus (32 sequences ingested; measured with DuckDB over tables/samples)
OXIOD_ROOM = Extent(-1.8, 2.0, -3.0, 3.1)


def _extent(x: np.ndarray, y: np.ndarray, duration_s: float | None, what: str) -> Extent:
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        raise RiotlogError(f"{what}: no ground-truth positions to frame")
    (x0, x1), (y0, y1) = np.percentile(x[ok], [0.5, 99.5]), np.percentile(y[ok], [0.5, 99.5])
    return Extent(round(float(x0), 2), round(float(x1), 2), round(float(y0), 2),
                  round(float(y1), 2), duration_s)


def lake_extent(lake: Path) -> Extent:
    """The extent of the ground truth of the lake's Vicon sequences (all of them if it has
    none), from ``tables/samples``; the duration of its longest sequence."""
    import duckdb

    lake = Path(lake)
    samples = lake / names.LAKE_TABLES / names.TABLE_SAMPLES
    seqs = lake / names.LAKE_TABLES / f"{names.TABLE_SEQUENCES}.parquet"
    if not seqs.is_file() or not any(samples.glob("*.parquet")):
        raise RiotlogError(f"{lake}: not a lake (no {seqs.relative_to(lake)} and samples): "
                           "ingest first")
    con = duckdb.connect()
    try:
        vicon = con.execute(f"select count(*) from read_parquet('{seqs}') where gt_source = ?",
                            [names.GT_VICON]).fetchone()[0]
        where = "where q.gt_source = $src" if vicon else ""
        x, y = con.execute(
            f"select s.pos_x, s.pos_y from read_parquet('{samples}/*.parquet') s "
            f"join read_parquet('{seqs}') q using (seq_id) {where}",
            {"src": names.GT_VICON} if vicon else {}).fetchnumpy().values()
        duration = con.execute(f"select max(duration_s) from read_parquet('{seqs}')").fetchone()[0]
    finally:
        con.close()
    return _extent(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64),
                   float(duration) if duration is not None else None, str(lake))


def log_extent(log: Path) -> tuple[Extent, list[str]]:
    """The extent of a log's ground truth and its duration; the estimate versions it holds."""
    from riotlog.lake import logs

    bulk = logs.open_bulk(Path(log))  # columns, no Python loop over the messages
    got = logs.read_poses(bulk, names.TOPIC_GT_POSE)
    if got is None or not len(got[0]):
        raise RiotlogError(f"{log}: no ground truth ({names.TOPIC_GT_POSE}) to frame")
    t, pos, _ = got
    return (_extent(pos[:, 0], pos[:, 1], float(t.max() - t.min()) / names.NS_PER_S, str(log)),
            logs.versions(bulk.topics))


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


def preload_budget(n_frames: int, duration_s: float | None) -> int:
    """Transform messages to preload for ``n_frames`` /tf topics over ``duration_s``: all of
    them with a quarter to spare, in tens of thousands, at least PRELOAD_MIN."""
    seconds = duration_s if duration_s is not None else PRELOAD_DURATION_UNKNOWN_S
    need = n_frames * names.TF_RATE_HZ * seconds * 1.25
    return max(PRELOAD_MIN, math.ceil(need / 10_000) * 10_000)


def _trajectory_topics(pose: str, trail: str, tf: str, color: str, size: float) -> dict:
    return {
        trail: {"visible": True, "type": "line", "lineWidth": round(size / 60, 3),
                "gradient": [_with_alpha(color, TRAIL_FADE), _with_alpha(color, 1)]},
        pose: {"visible": True, "type": "arrow", "color": color,
               "arrowScale": [round(size / 10, 3), round(size / 60, 3), round(size / 60, 3)],
               "showCovariance": False},
        tf: {"visible": True},
    }


def _panel_3d(versions: list[str], follow: str, extent: Extent, preload: int) -> dict:
    size = extent.size
    cx, cy = extent.center
    topics = _trajectory_topics(names.TOPIC_GT_POSE, names.TOPIC_GT_TRAIL, names.TOPIC_TF,
                                GT_COLOR, size)
    frames = {f"frame:{names.FRAME_WORLD}": {"visible": True},
              f"frame:{names.FRAME_GT}": {"visible": True}}
    for i, v in enumerate(versions):
        topics.update(_trajectory_topics(names.topic_est_pose(v), names.topic_est_trail(v),
                                         names.topic_est_tf(v), version_color(i), size))
        frames[f"frame:{names.frame_est(v)}"] = {"visible": True}
    grid = "riotlog-grid"
    grid_size = 2 * math.ceil(size)  # the extent with half of it to spare around, 1 m cells
    world = follow == names.FRAME_WORLD
    return _titled("trajectories", {
        # the extent fills most of the view from above (45° field of view, a slight tilt);
        # following the phone, the same distance around it
        "cameraState": {"perspective": True, "distance": round(1.4 * size + 1, 2), "phi": 15,
                        "thetaOffset": 0,
                        "targetOffset": [round(cx, 2), round(cy, 2), 0] if world else [0, 0, 0],
                        "target": [0, 0, 0], "targetOrientation": [0, 0, 0, 1], "fovy": 45,
                        "near": 0.01, "far": 5000},
        "followMode": "follow-pose" if world else "follow-position",
        "followTf": follow,
        # labels a fortieth of the extent; faint thin lines from world to each frame point at
        # an estimate that left the view; every transform of the log preloaded
        "scene": {"transforms": {"axisScale": round(size / 40, 3), "showLabel": True,
                                 "labelSize": round(min(max(size / 40, 0.08), 1.0), 3),
                                 "lineWidth": 1, "lineColor": "#a0a0a060",
                                 "enablePreloading": True, "maxPreloadMessages": preload}},
        "transforms": frames,
        "topics": topics,
        "layers": {grid: {"visible": True, "frameLocked": True, "label": "Grid",
                          "instanceId": grid, "layerId": "foxglove.Grid",
                          "frameId": names.FRAME_WORLD, "size": grid_size,
                          "divisions": grid_size, "lineWidth": 1, "color": "#a0a0a080",
                          "position": [round(cx, 2), round(cy, 2), 0], "rotation": [0, 0, 0],
                          "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal",
                    "pointTopic": "/clicked_point", "poseEstimateTopic": "/initialpose",
                    "poseEstimateXDeviation": 0.5, "poseEstimateYDeviation": 0.5,
                    "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    })


def legend_width(labels: list[str]) -> int:
    """The legend column's width (px) for these series labels."""
    longest = max((len(s) for s in labels), default=0)
    return min(max(LEGEND_BASE_PX + LEGEND_CHAR_PX * longest, LEGEND_MIN_PX), LEGEND_MAX_PX)


def _plot(title: str, paths: list[dict], **extra) -> dict:
    return _titled(title, {
        "paths": paths, "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
        "legendDisplay": LEGEND, "showPlotValuesInLegend": False, "isSynced": True,
        "xAxisVal": "timestamp", "sidebarDimension": legend_width([p["label"] for p in paths]),
        **extra,
    })


def _series(value: str, label: str, color: str) -> dict:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime",
            "label": label, "color": color}


def _panels_imu(live: bool) -> list[dict]:
    follow = {"followingViewWidth": IMU_WINDOW_S} if live else {}
    return [_plot(title, [_series(message_path(names.TOPIC_IMU, field, axis), axis, color)
                          for axis, color in zip("xyz", colors)], **follow)
            for (field, title), colors in zip(IMU_PLOT_FIELDS, IMU_COLORS)]


def _panel_error(versions: list[str]) -> dict:
    paths = [_series(message_path(names.topic_est_error(v), ERROR_FIELD), v, version_color(i))
             for i, v in enumerate(versions)]
    return _plot("2D position error (m)", paths, minYValue=0)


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


def _column(panels: list[str]) -> str | dict:
    """A column of panels of equal height."""
    if len(panels) == 1:
        return panels[0]
    return {"direction": "column", "splitPercentage": round(100 / len(panels), 2),
            "first": panels[0], "second": _column(panels[1:])}


def build_layout(versions: list[str], *, follow: str = names.FRAME_WORLD,
                 extent: Extent = OXIOD_ROOM, tf_topics: int | None = None,
                 live: bool = False, attention: list[str] | None = None) -> dict:
    """The layout of logs holding estimate versions ``versions`` (in colour order).

    ``follow``: the 3D panel's frame, ``world`` or ``phone_gt``; ``extent``: what the camera
    frames and how long the logs are; ``tf_topics``: the /tf topics of the log (None: not
    known, PRELOAD_FRAMES_UNKNOWN or one a version and the ground truth's);
    ``live``: IMU plots that follow the last IMU_WINDOW_S seconds (``riotlog replay``);
    ``attention``: versions whose ``/est/V/attention`` image channel gets an Image panel."""
    versions = _check(versions, follow)
    attention = _check(list(attention or []), follow)
    n_tf = tf_topics if tf_topics is not None else max(1 + len(versions), PRELOAD_FRAMES_UNKNOWN)
    config = {PANEL_3D: _panel_3d(versions, follow, extent, preload_budget(n_tf,
                                                                           extent.duration_s))}
    config.update(zip(PANEL_IMU, _panels_imu(live)))
    right = [*PANEL_IMU]
    if versions:
        config[PANEL_ERROR] = _panel_error(versions)
        right.append(PANEL_ERROR)
    config[PANEL_RAW] = {"topicPath": names.TOPIC_GT_POSE, "diffEnabled": False,
                         "diffMethod": "custom", "diffTopicPath": "",
                         "showFullMessageForDiff": False}
    right.append(PANEL_RAW)
    layout = {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {"direction": "row", "splitPercentage": 55, "first": PANEL_3D,
                   "second": _column(right)},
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


def write_layout(out: Path, versions: list[str] | None, *, follow: str = names.FRAME_WORLD,
                 lake: Path | None = None, log: Path | None = None,
                 live: bool = False, attention: list[str] | None = None) -> Path:
    """Write :func:`build_layout` to ``out`` (atomically, replacing it); returns ``out``.

    The camera frames the ground truth of ``log`` (whose versions are the default for
    ``versions`` None, and whose /tf topics set the preload budget), else of ``lake``'s
    Vicon sequences, else OxIOD's Vicon room."""
    out = Path(out)
    if lake is not None and log is not None:
        raise RiotlogError("give a lake or a log to frame, not both")
    extent, tf_topics, found = OXIOD_ROOM, None, []
    if log is not None:
        extent, found = log_extent(Path(log))
        tf_topics = 1 + len(found)
    elif lake is not None:
        extent = lake_extent(Path(lake))
    chosen = list(versions) if versions else found
    text = dumps(build_layout(chosen, follow=follow, extent=extent, tf_topics=tf_topics,
                              live=live, attention=attention))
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
