"""Viewer layouts for riotlog logs, in the form Foxglove and Lichtblick import.

A layout file is the JSON the apps export and import ("Import from file..."):
``{configById, globalVariables, userNodes, playbackConfig, layout}``, where ``configById``
maps a panel id ``<PanelType>!<name>`` to the panel's settings and ``layout`` is the tree
of splits that places the panels. The layout built here has:

- a 3D panel in the ``world`` frame (or following the phone): for the ground truth and each
  estimate version, in a colour of its own, its last 10 s as a line (``/gt/trail``,
  ``/est/V/trail``), its arrow (:data:`ARROWS`: the direction of travel ``/gt/travel``,
  ``/est/V/travel``, or the phone's attitude ``/gt/pose``, ``/est/V/pose``, or both) and its
  transform (``/tf``, ``/est/V/tf``: the frame axes and label); on a long walk
  (:data:`LONG_WALK_M`) also the whole path so far (``/gt/path``, ``/est/V/path``); each
  version's 2-sigma ellipse (``/est/V/ellipse``) in its colour; where the ground truth
  stops, its text (``/gt/status``). The camera frames an :class:`Extent` (a log's ground
  truth and the estimates near it, :func:`log_framing`; the lake's Vicon sequences), sizes of
  lines, arrows and labels follow it, and the transform preload budget covers the whole log;
  with no extent known (the shipped default) the camera follows the ground truth
  (:data:`DEFAULT_VIEW_M`); the labels are kept apart in slots (:func:`label_offsets`);
- a Plot panel of the rotation rate (rad/s) and one of the specific force (m/s²): one unit
  an axis;
- the 2D position error (``/est/V/error.error_m``) in two Plot panels, one of the trained
  versions and one of the baselines (:func:`split_baselines`), each from 0 on its own scale;
- a Raw Messages panel on ``/gt/pose``;
- with ``attention`` versions, an Image panel a version on ``/est/V/attention`` (the maps
  ``riotlog attention V --into-log`` writes).

Plots show the whole log with the playback cursor moving over it. From a file, Lichtblick's
Plot panel does not re-render when only the playback time changes (its PlotCoordinator
renders when the data range or the datasets change, and a file's range is the whole log
from the start), so a ``followingViewWidth`` window stays on its first range; live, data
arrives with the time and the window follows. ``live=True`` writes the following window
(the last IMU_WINDOW_S seconds) for ``riotlog replay``.

Every setting is one of Lichtblick 1.28.1's panels (``packages/suite-base/src/panels/``),
which the Foxglove app shares:

- ``ThreeDeeRender/renderables/Poses.ts`` (``foxglove.PoseInFrame``: ``visible``, ``type``
  ``arrow``, ``color``, ``arrowScale`` [length, shaft, head] m, ``showCovariance``; a
  ``#rrggbbaa`` colour is read by tinycolor, ``color.ts``, and drawn transparent where its
  alpha is under 1, ``markers/RenderableArrow.ts``);
- ``ThreeDeeRender/renderables/PoseArrays.ts`` (``foxglove.PosesInFrame``: ``type`` ``line``,
  ``lineWidth`` m, ``gradient`` [oldest, newest]);
- ``ThreeDeeRender/renderables/SceneEntities.ts`` (``foxglove.SceneUpdate``: ``visible``,
  ``color``, which overrides every primitive's colour, lines and texts included:
  ``primitives/RenderableLines.ts``, ``RenderableTexts.ts``; ``showOutlines``);
- ``ThreeDeeRender/renderables/FrameAxes.ts`` (``scene.transforms``: ``showLabel``,
  ``labelSize`` m, ``axisScale``, ``lineWidth``, ``lineColor``, ``enablePreloading``,
  ``maxPreloadMessages``, ``editable``; per frame ``transforms["frame:F"]``: ``visible``,
  ``xyzOffset``, read only where ``editable`` is true) and
  ``ThreeDeeRender/transforms/CoordinateFrame.ts`` (``offsetPosition``: the offset added to
  the frame's translation in its parent, here ``world``, when a transform is looked up);
- ``ThreeDeeRender/renderables/CameraStateSettings.ts`` (``followTf``, ``followMode``) and
  ``ThreeDeeRender/Renderer.ts`` (``cameraState``);
- ``Plot/utils/config.ts`` and ``Plot/PlotCoordinator.ts`` (``paths`` with ``value``,
  ``enabled``, ``timestampMethod``, ``label``, ``color``, ``lineSize`` px (default 1.0),
  ``showLine``; ``minYValue``, ``maxYValue``, ``legendDisplay``, ``sidebarDimension``).

``riotlog/view/layouts/default.json`` is :func:`build_layout` with no version and no extent.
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
PANEL_ERROR = "Plot!riotlog-error"  #: the trained versions' position error
PANEL_ERROR_BASELINES = "Plot!riotlog-error-baselines"  #: the baselines'
ERROR_TITLES = {PANEL_ERROR: "2D position error, models (m)",
                PANEL_ERROR_BASELINES: "2D position error, baselines (m)"}
PANEL_RAW = "RawMessages!riotlog"
PANEL_IMAGE_PREFIX = "Image!riotlog-attention-"  #: + the version's index
#: the panel title key of each app (Lichtblick renamed Foxglove's)
TITLE_KEYS = ("foxglovePanelTitle", "lichtblickPanelTitle")
FOLLOW_FRAMES = (names.FRAME_WORLD, names.FRAME_GT)

#: the arrows of the 3D panel (``riotlog layout --arrow``): ARROW_TRAVEL draws each
#: trajectory's direction of travel (``/gt/travel``, ``/est/V/travel``: +x along the
#: velocity over the last second, held while standing) and hides the phone's attitude
#: (``/gt/pose``, ``/est/V/pose``: +x is an OxIOD phone's side), whose frame axes are drawn
#: small; ARROW_ATTITUDE draws the attitude only; ARROW_BOTH the direction of travel and,
#: thinner (ATTITUDE_THIN) and fainter (ATTITUDE_FADE), the attitude
ARROWS = names.LAYOUT_ARROWS
ARROW_TRAVEL, ARROW_ATTITUDE, ARROW_BOTH = ARROWS
ATTITUDE_FADE = 0.45
ATTITUDE_THIN = 0.5
#: the frame axes (the phone's raw attitude) beside a travel arrow: this share of their size
#: in ARROW_ATTITUDE, so that they do not read as the arrow
AXIS_SMALL = 0.3
#: a framed extent larger than this (m) is a long walk: the whole path so far
#: (``/gt/path``, ``/est/V/path``) is drawn under the 10 s trail. A 10 s trail at walking
#: pace (about 1.4 m/s) spans up to 14 m, so a walk over 15 m across is never whole in it.
#: The ground truth's extent (its larger side) is 4.9-6.3 m on the 22 Vicon sequences of the
#: lake and 45-48 m on its 10 large-scale walks (DuckDB over tables/samples): the threshold
#: lies well between; a room log whose estimates drift far enough gets the paths too
LONG_WALK_M = 15.0
PATH_FADE = 0.5  #: the path so far: this opacity, a third of the trail's width
#: with no extent known (the shipped default) the camera follows the ground truth
#: (``followTf`` phone_gt, ``follow-position``) and frames this many metres around it: half
#: the view is about 10 m, so OxIOD's Vicon room (6.1 m at most) is whole from any point of
#: it, and a walk shows 10 m of its surroundings each way (7 s at walking pace)
DEFAULT_VIEW_M = 16.0
UNKNOWN_GRID_M = 200  #: with no extent known: the grid's side around world's origin, m
GRID_MAX_DIVISIONS = 300  #: a grid's lines at most (1 m cells, larger on larger grids)
ELLIPSE_ALPHA = 0.7  #: the uncertainty ellipse: the version's colour at this opacity
#: labels: slot k sits LABEL_SLOT_STEP label sizes below slot k - 1 (world -y; slot 0 that
#: far below the frame's point, where ``world``'s label is when the walk starts at its
#: origin), so that the labels of frames at one point do not print over each other; a label is about
#: LABEL_CHAR_WIDTH label sizes wide a character (Lichtblick's label font)
LABEL_SLOT_STEP = 1.3
LABEL_CHAR_WIDTH = 0.6
#: error plots: the k-th series listed is LINE_SIZE_MIN + k * LINE_SIZE_STEP px wide (the
#: step smaller where more series would pass LINE_SIZE_MAX). Chart.js (Lichtblick's Plot)
#: draws a chart's datasets last to first, so the first listed is on top and the widest, the
#: last, is drawn first: lines that coincide show as a narrow line inside a wider one of
#: another colour. Seen in Lichtblick: with a step of 1.25 px, pdr's 1 px line on standing
#: still's 2.25 px (a trolley, where pdr never moves) read as one line; 2.5 px leaves a
#: band of the wider colour on each side
LINE_SIZE_MIN, LINE_SIZE_STEP, LINE_SIZE_MAX = 1.0, 2.5, 6.0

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
    """An extent in the x-y plane of ``world`` (m), what the camera frames, and the longest
    log's duration (s; None: not known)."""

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


def _box(x: np.ndarray, y: np.ndarray, duration_s: float | None) -> Extent | None:
    """The 0.5-99.5 percentile box of the finite points; None: there are none."""
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return None
    (x0, x1), (y0, y1) = np.percentile(x[ok], [0.5, 99.5]), np.percentile(y[ok], [0.5, 99.5])
    return Extent(round(float(x0), 2), round(float(x1), 2), round(float(y0), 2),
                  round(float(y1), 2), duration_s)


def _extent(x: np.ndarray, y: np.ndarray, duration_s: float | None, what: str) -> Extent:
    box = _box(x, y, duration_s)
    if box is None:
        raise RiotlogError(f"{what}: no ground-truth positions to frame")
    return box


def union_extent(gt: Extent, estimates: dict[str, Extent]) -> tuple[Extent, list[str]]:
    """The ground truth's extent grown to hold the estimates that stay near it, and those
    versions (in the order given).

    An estimate's box (its positions' 0.5-99.5 percentiles) is held where it lies within one
    ground-truth size (``gt.size``, its larger side) of the ground truth's box on every side:
    a version that drifts further is left out (the faint line from ``world`` points at it),
    so the framed extent is at most three ground-truth sizes across and the ground truth is
    never a speck in it."""
    s = gt.size
    x0, x1, y0, y1 = gt.x0, gt.x1, gt.y0, gt.y1
    held = []
    for v, e in estimates.items():
        if e.x0 >= gt.x0 - s and e.x1 <= gt.x1 + s and e.y0 >= gt.y0 - s and e.y1 <= gt.y1 + s:
            x0, x1, y0, y1 = min(x0, e.x0), max(x1, e.x1), min(y0, e.y0), max(y1, e.y1)
            held.append(v)
    return Extent(x0, x1, y0, y1, gt.duration_s), held


@dataclass(frozen=True)
class Framing:
    """What a log tells its layout: the extent to frame (:func:`union_extent` of its ground
    truth and estimates, the log's duration), its versions, those framed, and the versions
    whose ``riotlog.estimate`` record names their kind (``kind``: ``baseline``)."""

    extent: Extent
    versions: list[str]
    framed: list[str]
    kinds: dict[str, str]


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


def log_framing(log: Path) -> Framing:
    """A log's :class:`Framing`, from its ground-truth and estimate poses (read in columns)
    and its ``riotlog.estimate`` records; the duration spans all of its poses (the ground
    truth of a large-scale walk starts late and may end early)."""
    from riotlog.lake import logs

    bulk = logs.open_bulk(Path(log))  # columns, no Python loop over the messages
    versions = logs.versions(bulk.topics)
    topics = [names.TOPIC_GT_POSE, *(names.topic_est_pose(v) for v in versions)]
    channels = bulk.topics_messages(topics)  # the chunks they share are read once
    if names.TOPIC_GT_POSE not in channels:
        raise RiotlogError(f"{log}: no ground truth ({names.TOPIC_GT_POSE}) to frame")
    t, pos, _ = logs.read_poses(bulk, names.TOPIC_GT_POSE, channels[names.TOPIC_GT_POSE])
    if not len(t):
        raise RiotlogError(f"{log}: no ground truth ({names.TOPIC_GT_POSE}) to frame")
    t0, t1 = int(t.min()), int(t.max())
    boxes = {}
    for v in versions:
        te, pe, _ = logs.read_poses(bulk, names.topic_est_pose(v), channels[names.topic_est_pose(v)])
        if len(te):
            t0, t1 = min(t0, int(te.min())), max(t1, int(te.max()))
            box = _box(pe[:, 0], pe[:, 1], None)
            if box is not None:
                boxes[v] = box
    duration = (t1 - t0) / names.NS_PER_S
    extent, framed = union_extent(_extent(pos[:, 0], pos[:, 1], duration, str(log)), boxes)
    kinds = {m.metadata["version"]: m.metadata[names.ESTIMATE_KIND_KEY] for m in bulk.metadata
             if m.name == names.METADATA_ESTIMATE and names.ESTIMATE_KIND_KEY in m.metadata
             and m.metadata.get("version") in versions}
    return Framing(extent, versions, framed, kinds)


def split_baselines(versions: list[str], kinds: dict[str, str] | None = None
                    ) -> tuple[list[str], list[str]]:
    """(trained versions, baselines), each in the order given: a baseline is a version whose
    ``riotlog.estimate`` record says ``kind`` ``baseline`` (``kinds``, from a log), else, where
    no record names its kind, one named as a baseline of ``riotlog.odometry.baselines``."""
    from riotlog.odometry.baselines import BASELINES

    kinds = kinds or {}

    def baseline(v: str) -> bool:
        if v in kinds:
            return kinds[v] == names.ESTIMATE_KIND_BASELINE
        return v in BASELINES

    return [v for v in versions if not baseline(v)], [v for v in versions if baseline(v)]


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


def _arrow(color: str, size: float, thin: float = 1.0, visible: bool = True) -> dict:
    """A foxglove.PoseInFrame topic drawn as an arrow a tenth of the extent long (Poses.ts)."""
    return {"visible": visible, "type": "arrow", "color": color,
            "arrowScale": [round(size / 10, 3), round(size / 60 * thin, 3),
                           round(size / 60 * thin, 3)],
            "showCovariance": False}


def _trajectory_topics(pose: str, travel: str, trail: str, path: str, tf: str, color: str,
                       size: float, arrow: str, long_walk: bool) -> dict:
    """The 3D panel's topics of one trajectory (the ground truth's or a version's)."""
    topics = {
        # the trail (PoseArrays.ts): a line fading from the oldest pose to the newest
        trail: {"visible": True, "type": "line", "lineWidth": round(size / 60, 3),
                "gradient": [_with_alpha(color, TRAIL_FADE), _with_alpha(color, 1)]},
    }
    if long_walk:  # the whole path so far: thinner and fainter than the trail drawn over it
        topics[path] = {"visible": True, "type": "line", "lineWidth": round(size / 180, 3),
                        "gradient": [_with_alpha(color, PATH_FADE)] * 2}
    if arrow == ARROW_ATTITUDE:
        topics[pose] = _arrow(color, size)
        topics[travel] = _arrow(color, size, visible=False)
    else:
        topics[travel] = _arrow(color, size)
        topics[pose] = (_arrow(_with_alpha(color, ATTITUDE_FADE), size, ATTITUDE_THIN)
                        if arrow == ARROW_BOTH else _arrow(color, size, visible=False))
    topics[tf] = {"visible": True}
    return topics


def label_offsets(n: int, label_size: float) -> list[list[float]]:
    """The ``xyzOffset`` (m, in ``world``) of label slots 0..n-1: slot k is k + 1 steps of
    LABEL_SLOT_STEP label sizes towards world -y, so that labels of frames at one point stack
    apart (the ground truth slot 0, version i slot i + 1). The frame's own point is left to
    ``world``'s label: the root takes no offset (CoordinateFrame.ts applies a frame's offset
    to its transform to its parent), and a large-scale walk starts at world's origin."""
    step = LABEL_SLOT_STEP * label_size
    return [[0.0, round(-(k + 1) * step, 3), 0.0] for k in range(n)]


def _panel_3d(versions: list[str], follow: str, extent: Extent | None, preload: int,
              arrow: str, labels: bool) -> dict:
    known = extent is not None
    size = extent.size if known else DEFAULT_VIEW_M
    long_walk = not known or extent.size > LONG_WALK_M  # not known: it may be a long walk
    label_size = round(min(max(size / 40, 0.08), 1.0), 3)
    slots = label_offsets(1 + len(versions), label_size)
    if known:  # room below the extent for the labels' stack (a walk may start at its edge)
        stack = -slots[-1][1] + label_size
        extent = Extent(extent.x0, extent.x1, extent.y0 - stack, extent.y1, extent.duration_s)
        size = extent.size
    cx, cy = extent.center if known else (0.0, 0.0)
    topics = _trajectory_topics(names.TOPIC_GT_POSE, names.TOPIC_GT_TRAVEL, names.TOPIC_GT_TRAIL,
                                names.TOPIC_GT_PATH, names.TOPIC_TF, GT_COLOR, size, arrow,
                                long_walk)
    # where the ground truth stops, starts late or pauses: its text and marker (SceneEntities.ts)
    topics[names.TOPIC_GT_STATUS] = {"visible": True, "showOutlines": True}
    frames = {f"frame:{names.FRAME_WORLD}": {"visible": True},
              f"frame:{names.FRAME_GT}": {"visible": True, "xyzOffset": slots[0]}}
    for i, v in enumerate(versions):
        color = version_color(i)
        topics.update(_trajectory_topics(
            names.topic_est_pose(v), names.topic_est_travel(v), names.topic_est_trail(v),
            names.topic_est_path(v), names.topic_est_tf(v), color, size, arrow, long_walk))
        # the 2-sigma ellipse, in the version's colour (the topic's colour overrides the
        # message's grey: SceneEntities.ts, primitives/RenderableLines.ts)
        topics[names.topic_est_ellipse(v)] = {"visible": True, "showOutlines": True,
                                              "color": _with_alpha(color, ELLIPSE_ALPHA)}
        frames[f"frame:{names.frame_est(v)}"] = {"visible": True, "xyzOffset": slots[i + 1]}
    grid = "riotlog-grid"
    # the extent with half of it to spare around, 1 m cells (larger on a large grid)
    grid_size = 2 * math.ceil(size) if known else UNKNOWN_GRID_M
    world = follow == names.FRAME_WORLD
    axis_scale = size / 40 * (AXIS_SMALL if arrow != ARROW_ATTITUDE else 1.0)
    return _titled("trajectories", {
        # the extent fills most of the view from above (45° field of view, a slight tilt);
        # following the phone, the same distance around it. Where the followed frame is not
        # there yet (CameraStateSettings.ts #updateFollowFrameId) Lichtblick follows the root
        # with the most children, ``world``, so the target offset stays 0 there; from a file the
        # preloaded transforms hold the frame from the start, and before its first transform
        # (a large-scale ground truth starts late) the lookup takes that first transform
        # (CoordinateFrame.findClosestTransforms): the camera waits where the ground truth starts
        "cameraState": {"perspective": True, "distance": round(1.4 * size + 1, 2), "phi": 15,
                        "thetaOffset": 0,
                        "targetOffset": [round(cx, 2), round(cy, 2), 0] if world else [0, 0, 0],
                        "target": [0, 0, 0], "targetOrientation": [0, 0, 0, 1], "fovy": 45,
                        "near": 0.01, "far": 5000},
        "followMode": "follow-pose" if world else "follow-position",
        "followTf": follow,
        # labels a fortieth of the extent, kept apart by the frames' offsets (``editable``
        # makes Lichtblick apply them); faint thin lines from world to each frame point at an
        # estimate that left the view; every transform of the log preloaded
        "scene": {"transforms": {"axisScale": round(axis_scale, 3), "showLabel": labels,
                                 "labelSize": label_size, "editable": True,
                                 "lineWidth": 1, "lineColor": "#a0a0a060",
                                 "enablePreloading": True, "maxPreloadMessages": preload}},
        "transforms": frames,
        "topics": topics,
        "layers": {grid: {"visible": True, "frameLocked": True, "label": "Grid",
                          "instanceId": grid, "layerId": "foxglove.Grid",
                          "frameId": names.FRAME_WORLD, "size": grid_size,
                          "divisions": min(grid_size, GRID_MAX_DIVISIONS), "lineWidth": 1,
                          "color": "#a0a0a080",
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


def line_sizes(n: int) -> list[float]:
    """Widths (px) of ``n`` series of a plot, in the order listed: the widest last (drawn
    first, under the others)."""
    step = min(LINE_SIZE_STEP, (LINE_SIZE_MAX - LINE_SIZE_MIN) / max(n - 1, 1))
    return [round(LINE_SIZE_MIN + k * step, 2) for k in range(n)]


def _panels_error(versions: list[str], kinds: dict[str, str] | None) -> dict[str, dict]:
    """The error plots with series: the trained versions' and the baselines', each from 0 on
    a scale of its own (a baseline standing still for minutes sets no model's scale)."""
    trained, baselines = split_baselines(versions, kinds)
    out = {}
    for pid, group in ((PANEL_ERROR, trained), (PANEL_ERROR_BASELINES, baselines)):
        if not group:
            continue
        paths = [{**_series(message_path(names.topic_est_error(v), ERROR_FIELD), v,
                            version_color(versions.index(v))),
                  "lineSize": width, "showLine": True}
                 for v, width in zip(group, line_sizes(len(group)))]
        out[pid] = _plot(ERROR_TITLES[pid], paths, minYValue=0)
    return out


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


def _check(versions: list[str], follow: str | None) -> list[str]:
    versions = list(versions)
    for v in versions:
        if not isinstance(v, str) or not v.strip() or v != v.strip():
            raise RiotlogError(f"not a version name: {v!r}")
    dup = sorted({v for v in versions if versions.count(v) > 1})
    if dup:
        raise RiotlogError(f"version given twice: {', '.join(dup)}")
    if follow is not None and follow not in FOLLOW_FRAMES:
        raise RiotlogError(f"follow frame {follow!r}: expected one of {', '.join(FOLLOW_FRAMES)}")
    return versions


def _column(panels: list[str]) -> str | dict:
    """A column of panels of equal height."""
    if len(panels) == 1:
        return panels[0]
    return {"direction": "column", "splitPercentage": round(100 / len(panels), 2),
            "first": panels[0], "second": _column(panels[1:])}


def build_layout(versions: list[str], *, follow: str | None = None,
                 extent: Extent | None = None, tf_topics: int | None = None,
                 live: bool = False, attention: list[str] | None = None,
                 arrow: str = ARROW_TRAVEL, kinds: dict[str, str] | None = None,
                 labels: bool | None = None) -> dict:
    """The layout of logs holding estimate versions ``versions`` (in colour order).

    ``follow``: the 3D panel's frame, ``world`` or ``phone_gt`` (None: ``world`` where the
    extent is known, else ``phone_gt``); ``extent``: what the camera frames and how long the
    logs are (None: not known, the camera follows the ground truth over DEFAULT_VIEW_M and
    the path so far is drawn); ``tf_topics``: the /tf topics of the log (None: not known,
    PRELOAD_FRAMES_UNKNOWN or one a version and the ground truth's); ``live``: IMU plots
    that follow the last IMU_WINDOW_S seconds (``riotlog replay``); ``attention``: versions
    whose ``/est/V/attention`` image channel gets an Image panel; ``arrow``: one of ARROWS;
    ``kinds``: the versions' ``riotlog.estimate`` kinds (:func:`split_baselines`);
    ``labels``: show the frames' labels (None: where versions are drawn; every frame of a
    log shows, also of versions a layout does not draw, so a layout without versions shows
    none)."""
    versions = _check(versions, follow)
    attention = _check(list(attention or []), follow)
    if arrow not in ARROWS:
        raise RiotlogError(f"arrow {arrow!r}: expected one of {', '.join(ARROWS)}")
    if follow is None:
        follow = names.FRAME_WORLD if extent is not None else names.FRAME_GT
    labels = bool(versions) if labels is None else labels
    duration = extent.duration_s if extent is not None else None
    n_tf = tf_topics if tf_topics is not None else max(1 + len(versions), PRELOAD_FRAMES_UNKNOWN)
    config = {PANEL_3D: _panel_3d(versions, follow, extent, preload_budget(n_tf, duration),
                                  arrow, labels)}
    config.update(zip(PANEL_IMU, _panels_imu(live)))
    right = [*PANEL_IMU]
    errors = _panels_error(versions, kinds)
    config.update(errors)
    right.extend(errors)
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


def write_layout(out: Path, versions: list[str] | None, *, follow: str | None = None,
                 lake: Path | None = None, log: Path | None = None,
                 live: bool = False, attention: list[str] | None = None,
                 arrow: str = ARROW_TRAVEL) -> Path:
    """Write :func:`build_layout` to ``out`` (atomically, replacing it); returns ``out``.

    The camera frames ``log`` (:func:`log_framing`: its ground truth and the estimates near
    it; its versions are the default for ``versions`` None, its /tf topics set the preload
    budget and its ``riotlog.estimate`` records tell the baselines), else ``lake``'s Vicon
    sequences, else it follows the ground truth (the shipped default)."""
    out = Path(out)
    if lake is not None and log is not None:
        raise RiotlogError("give a lake or a log to frame, not both")
    extent, tf_topics, found, kinds = None, None, [], None
    if log is not None:
        framing = log_framing(Path(log))
        extent, found, kinds = framing.extent, framing.versions, framing.kinds
        tf_topics = 1 + len(found)
    elif lake is not None:
        extent = lake_extent(Path(lake))
    chosen = list(versions) if versions else found
    text = dumps(build_layout(chosen, follow=follow, extent=extent, tf_topics=tf_topics,
                              live=live, attention=attention, arrow=arrow, kinds=kinds))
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
