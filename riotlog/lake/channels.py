"""Bulk encoders of a log's channels: columns in, :class:`riotlog.mcap.protobulk.Encoded` out.

One encoder a message type of :mod:`riotlog.schemas.channels` (its schemas, field numbers
and decoders): arrays are one element a message, in SI units; quaternions are given
(w, x, y, z) and written in protobuf's (x, y, z, w) field order.
"""

from __future__ import annotations

import numpy as np

from riotlog import geometry
from riotlog.mcap import protobulk as pb
from riotlog.schemas import names
from riotlog.schemas.tables import ESTIMATE_COVARIANCE


def _timestamp(field: int, t_ns: np.ndarray) -> pb.Encoded:
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size and t.min() < 0:
        raise ValueError("timestamps before the epoch are not supported")
    body = pb.concat(
        pb.field_varint(1, t // names.NS_PER_S), pb.field_varint(2, t % names.NS_PER_S)
    )
    return pb.field_message(field, body)


def _vec(field: int, xyz: np.ndarray, double: bool = True) -> pb.Encoded:
    enc = pb.fields_double if double else pb.fields_float
    return pb.field_message(field, enc(1, xyz))


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) in protobuf's field order (x, y, z, w)."""
    return np.roll(wxyz, -1, axis=1)


def _quat_wxyz(field: int, wxyz: np.ndarray, double: bool = True) -> pb.Encoded:
    """A quaternion given (w, x, y, z), written in protobuf's (x, y, z, w) field order."""
    enc = pb.fields_double if double else pb.fields_float
    return pb.field_message(field, enc(1, _xyzw(wxyz)))


def _pose(field: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> pb.Encoded:
    return _pose_xyzw(field, pos, _xyzw(quat_wxyz))


def _pose_xyzw(field: int, pos: np.ndarray, quat_xyzw: np.ndarray) -> pb.Encoded:
    orientation = pb.field_message(2, pb.fields_double(1, quat_xyzw))
    return pb.field_message(field, pb.concat(_vec(1, pos), orientation))


def encode_imu(
    t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, gravity: np.ndarray | None,
    user_accel: np.ndarray | None, mag: np.ndarray, attitude_wxyz: np.ndarray | None,
    sample: np.ndarray, flags: np.ndarray,
) -> pb.Encoded:
    """riotlog.Imu messages; arrays are (n, 3) or (n, 4) in SI units, (n,) for the rest.
    A field the device does not have (None) is left out of every message, not zeroed."""
    n = len(t_ns)
    parts = [
        _timestamp(1, t_ns),
        pb.field_string(2, n, names.FRAME_IMU),
        _vec(3, gyro, double=False),
        _vec(4, accel, double=False),
        None if gravity is None else _vec(5, gravity, double=False),
        None if user_accel is None else _vec(6, user_accel, double=False),
        _vec(7, mag, double=False),
        None if attitude_wxyz is None else _quat_wxyz(8, attitude_wxyz, double=False),
        pb.field_varint(9, sample),
        pb.field_varint(10, flags),
    ]
    return pb.concat(*(p for p in parts if p is not None))


def encode_pose_in_frame(t_ns: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray) -> pb.Encoded:
    """foxglove.PoseInFrame in the world frame."""
    n = len(t_ns)
    return pb.concat(
        _timestamp(1, t_ns), pb.field_string(2, n, names.FRAME_WORLD), _pose(3, pos, quat_wxyz)
    )


def encode_frame_transform(
    t_ns: np.ndarray, child: str, pos: np.ndarray, quat_wxyz: np.ndarray
) -> pb.Encoded:
    """foxglove.FrameTransform world -> ``child``."""
    n = len(t_ns)
    return pb.concat(
        _timestamp(1, t_ns),
        pb.field_string(2, n, names.FRAME_WORLD),
        pb.field_string(3, n, child),
        _vec(4, pos),
        _quat_wxyz(5, quat_wxyz),
    )


def encode_error(t_ns: np.ndarray, est: np.ndarray, gt: np.ndarray) -> pb.Encoded:
    """riotlog.PositionError of estimates ``est`` against ground truth ``gt`` (n, >= 2): the
    error :func:`riotlog.geometry.position_error`, and its x and y components."""
    d = est[:, :2] - gt[:, :2]
    err = geometry.position_error(est, gt)
    return pb.concat(_timestamp(1, t_ns), pb.fields_double(2, np.column_stack([err, d])))


#: the covariance entries of riotlog.PositionCovariance (fields 3-8) and of the estimates
#: table's columns, as (row, column) of the 3 x 3
COVARIANCE_ENTRIES = tuple(("xyz".index(a[0]), "xyz".index(a[1])) for a in ESTIMATE_COVARIANCE)


def encode_covariance(t_ns: np.ndarray, cov: np.ndarray) -> pb.Encoded:
    """riotlog.PositionCovariance of (n, 3, 3) position covariances (m², world frame): the six
    entries of each, its x-y sigmas and its x-y 1-sigma ellipse."""
    c = np.asarray(cov, dtype=np.float64)
    n = len(t_ns)
    major, minor, angle = geometry.xy_ellipse(c)
    values = np.column_stack([*(c[:, i, j] for i, j in COVARIANCE_ENTRIES),
                              np.sqrt(c[:, 0, 0]), np.sqrt(c[:, 1, 1]), geometry.xy_sigma(c),
                              major, minor, angle])
    return pb.concat(_timestamp(1, t_ns), pb.field_string(2, n, names.FRAME_WORLD),
                     pb.fields_double(3, values))


def trail_indices(n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where trail messages go and which samples each one draws.

    Returns ``at`` (m,) the sample index of each trail message, ``idx`` (m, k) the sample
    indices of its poses, oldest first, and ``present`` (m, k) which of them exist (the
    first trail messages of a sequence are shorter).
    """
    every = names.SYN_RATE_HZ // names.TRAIL_RATE_HZ
    k = names.TRAIL_SPAN_S * names.SYN_RATE_HZ // names.TRAIL_STEP + 1
    at = np.arange(0, n_samples, every, dtype=np.int64)
    offsets = (np.arange(k, dtype=np.int64) - (k - 1)) * names.TRAIL_STEP  # (k,) <= 0
    idx = at[:, None] + offsets[None, :]
    present = idx >= 0
    idx[~present] = 0
    return at, idx, present


def encode_trail(
    t_ns: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray, idx: np.ndarray, present: np.ndarray
) -> pb.Encoded:
    """foxglove.PosesInFrame: message i holds the poses at sample indices ``idx[i]``."""
    n = len(t_ns)
    xyzw = _xyzw(quat_wxyz)  # once, not once a pose of the trail
    poses = [pb.optional(present[:, j], _pose_xyzw(3, pos[idx[:, j]], xyzw[idx[:, j]]))
             for j in range(idx.shape[1])]
    return pb.concat(_timestamp(1, t_ns), pb.field_string(2, n, names.FRAME_WORLD), *poses)


def encode_travel(t_ns: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray) -> pb.Encoded:
    """foxglove.PoseInFrame in the world frame: each pose's position, its orientation turned
    to the trajectory's direction of travel (:func:`riotlog.geometry.travel_yaw`; ``quat``
    only for a trajectory that never moves), so that its +x arrow points the way it goes."""
    yaw = geometry.travel_yaw(t_ns, pos, quat_wxyz, window_s=names.TRAVEL_WINDOW_S,
                              min_speed=names.TRAVEL_MIN_SPEED_M_S)
    return encode_pose_in_frame(t_ns, pos, geometry.yaw_quat(yaw))


def path_indices(n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where path messages go and what each one draws.

    Returns ``at`` (m,) the sample index of each path message (one every
    ``SYN_RATE_HZ // PATH_RATE_HZ`` samples, and the last sample), ``grid`` (g,) the samples
    a path draws (every ``PATH_STEP``-th), and ``before`` (m,) how many of ``grid`` message i
    draws (those before its own sample, which it draws last).
    """
    every = names.SYN_RATE_HZ // names.PATH_RATE_HZ
    at = np.arange(0, n_samples, every, dtype=np.int64)
    if n_samples and at[-1] != n_samples - 1:
        at = np.append(at, n_samples - 1)
    grid = np.arange(0, n_samples, names.PATH_STEP, dtype=np.int64)
    before = -(-at // names.PATH_STEP)  # ceil: the grid samples < at
    return at, grid, before


def _path_pose(field: int, pos: np.ndarray) -> pb.Encoded:
    """A foxglove.Pose at ``pos``, orientation identity: w = 1, the rest left out (0)."""
    ones = np.ones((pos.shape[0], 1))
    return pb.field_message(field, pb.concat(_vec(1, pos),
                                             pb.field_message(2, pb.fields_double(4, ones))))


def encode_path(t_ns: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, pb.Encoded]:
    """foxglove.PosesInFrame of the whole path so far: ``(at, messages)``, message i at sample
    ``at[i]`` (:func:`path_indices`) holding the poses of every ``PATH_STEP``-th sample before
    it, then its own. Each pose of the grid is encoded once; a message is a prefix of those
    bytes (the same in every message that holds them) and its own pose."""
    n = t_ns.shape[0]
    at, grid, before = path_indices(n)
    data, rows, _ = _path_pose(3, pos[grid]).run()  # rows[k]: the bytes of the first k poses
    blob = np.frombuffer(bytes(data), dtype=np.uint8)
    m = at.shape[0]
    prefix = pb.Encoded(m, [(pb.OP_BYTES, 0, 1)],
                        icols=[np.zeros(m, dtype=np.int64), rows[before]], blob=blob)
    return at, pb.concat(_timestamp(1, t_ns[at]), pb.field_string(2, m, names.FRAME_WORLD),
                         prefix, _path_pose(3, pos[at]))


def _rgba(hex_color: str) -> tuple[float, float, float, float]:
    """``#rrggbb`` as foxglove.Color's r, g, b, a in [0, 1] (opaque)."""
    h = hex_color.lstrip("#")
    return (*(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)), 1.0)


def _color(field: int, n: int, hex_color: str) -> pb.Encoded:
    return pb.field_message(field, pb.fields_double(1, np.tile(_rgba(hex_color), (n, 1))))


def ellipse_points(pos: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(n, ELLIPSE_POINTS, 3) m: points on the x-y ellipse holding 95.45% of each (n, 3, 3)
    covariance (``ELLIPSE_SIGMA_SCALE`` times the 1-sigma semi-axes of
    :func:`riotlog.geometry.xy_ellipse`), around each position (n, 3), at its height."""
    major, minor, angle = geometry.xy_ellipse(cov)
    theta = 2.0 * np.pi * np.arange(names.ELLIPSE_POINTS) / names.ELLIPSE_POINTS  # (k,)
    a = names.ELLIPSE_SIGMA_SCALE * major[:, None] * np.cos(theta)[None, :]  # (n, k) along major
    b = names.ELLIPSE_SIGMA_SCALE * minor[:, None] * np.sin(theta)[None, :]  # along minor
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    out = np.empty((pos.shape[0], names.ELLIPSE_POINTS, 3))
    out[:, :, 0] = pos[:, None, 0] + a * c - b * s
    out[:, :, 1] = pos[:, None, 1] + a * s + b * c
    out[:, :, 2] = pos[:, None, 2]
    return out


LINE_LOOP = 1  #: foxglove.LinePrimitive.Type.LINE_LOOP
MATCHING_ID = 0  #: foxglove.SceneEntityDeletion.Type.MATCHING_ID


def ellipse_indices(n_samples: int) -> np.ndarray:
    """The sample indices of the ellipse messages: one every ``SYN_RATE_HZ // ELLIPSE_RATE_HZ``."""
    return np.arange(0, n_samples, names.SYN_RATE_HZ // names.ELLIPSE_RATE_HZ, dtype=np.int64)


def encode_ellipse(t_ns: np.ndarray, pos: np.ndarray, cov: np.ndarray) -> pb.Encoded:
    """foxglove.SceneUpdate, one a given sample: entity ``ELLIPSE_ENTITY_ID`` in the world
    frame (lifetime 0: it stays until the next replaces it) holding a LINE_LOOP of
    :func:`ellipse_points` (world coordinates, identity pose), ``ELLIPSE_COLOR``,
    ``ELLIPSE_THICKNESS_PX`` pixels wide whatever the zoom."""
    n = t_ns.shape[0]
    pts = ellipse_points(np.asarray(pos, dtype=np.float64), np.asarray(cov, dtype=np.float64))
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))  # x, y, z, w
    line = pb.concat(
        pb.const(n, bytes([0x08, LINE_LOOP])),  # type
        _pose_xyzw(2, np.zeros((n, 3)), identity),
        pb.fields_double(3, np.full((n, 1), names.ELLIPSE_THICKNESS_PX)),
        pb.const(n, bytes([0x20, 1])),  # scale_invariant: thickness in pixels
        *(_vec(5, pts[:, k]) for k in range(names.ELLIPSE_POINTS)),
        _color(6, n, names.ELLIPSE_COLOR),
    )
    entity = pb.concat(
        _timestamp(1, t_ns), pb.field_string(2, n, names.FRAME_WORLD),
        pb.field_string(3, n, names.ELLIPSE_ENTITY_ID),
        pb.const(n, bytes([0x22, 0])),  # lifetime: a Duration of 0, never expires
        pb.field_message(11, line),
    )
    return pb.field_message(2, entity)


# --- where the ground truth is: the sequence record's gt_spans_s and /gt/status -------------------
def gt_spans(t_ns: np.ndarray, present: np.ndarray) -> list[tuple[int, int]]:
    """The sample index spans ``(first, last)`` (both inclusive) of a log's samples ``t_ns``
    (n,) where the ground truth is ``present`` (n,) bool, a gap shorter than
    ``GT_STATUS_MIN_GAP_S`` between two samples with ground truth not splitting a span."""
    idx = np.flatnonzero(np.asarray(present, dtype=bool))
    if idx.size == 0:
        return []
    t = np.asarray(t_ns, dtype=np.int64)
    gap = np.diff(t[idx]) >= round(names.GT_STATUS_MIN_GAP_S * names.NS_PER_S)
    starts = np.concatenate([[idx[0]], idx[1:][gap]])
    ends = np.concatenate([idx[:-1][gap], [idx[-1]]])
    return list(zip(starts.tolist(), ends.tolist()))


def gt_spans_seconds(t_ns: np.ndarray, spans: list[tuple[int, int]]) -> list[list[float]]:
    """``spans`` as ``[start_s, end_s]`` from the log's first sample, 2 decimals."""
    t0 = int(t_ns[0]) if len(t_ns) else 0
    return [[round((int(t_ns[a]) - t0) / names.NS_PER_S, 2),
             round((int(t_ns[b]) - t0) / names.NS_PER_S, 2)] for a, b in spans]


def encode_gt_status(t_ns: np.ndarray, pos: np.ndarray, spans: list[tuple[int, int]]
                     ) -> list[tuple[int, bytes]]:
    """``(log time, foxglove.SceneUpdate bytes)`` of ``/gt/status``: where the ground truth
    ``spans`` (:func:`gt_spans`) of the log's samples ``t_ns`` (n,), positions ``pos`` (n, 3)
    (NaN where there is none), start late, stop and resume.

    A ground truth starting late gets, at the first sample, a text "ground truth from +X s" at
    its first position; each stop (a pause, or the end more than GT_STATUS_MIN_GAP_S before
    the log's) a text and a cube at the last position, at the first sample without it; each
    start of a span after the first sample a deletion of the entity. One entity,
    ``GT_STATUS_ENTITY_ID``, lifetime 0. A handful of messages a log: built one at a time.
    None at all where the spans cover the log (no late start, pause or early end).
    """
    from riotlog.schemas import channels as ch

    cls = ch.message_type(ch.foxglove_schema(names.SCHEMA_SCENE_UPDATE))
    t = np.asarray(t_ns, dtype=np.int64)
    gap = round(names.GT_STATUS_MIN_GAP_S * names.NS_PER_S)
    rgba = _rgba(names.GT_STATUS_COLOR)
    out: list[tuple[int, bytes]] = []

    def stamp(m, at: int) -> None:
        m.timestamp.seconds, m.timestamp.nanos = divmod(at, names.NS_PER_S)

    def show(at: int, where: np.ndarray, text: str, marker: bool) -> None:
        u = cls()
        e = u.entities.add()
        stamp(e, at)
        e.frame_id, e.id = names.FRAME_WORLD, names.GT_STATUS_ENTITY_ID
        e.lifetime.SetInParent()
        x, y, z = (float(v) for v in where)
        tp = e.texts.add()
        tp.pose.position.x, tp.pose.position.y = x, y
        tp.pose.position.z = z + names.GT_STATUS_MARKER_M
        tp.pose.orientation.w = 1.0
        tp.billboard = tp.scale_invariant = True  # facing the camera, in pixels
        tp.font_size, tp.text = names.GT_STATUS_FONT_PX, text
        tp.color.r, tp.color.g, tp.color.b, tp.color.a = rgba
        if marker:
            c = e.cubes.add()
            c.pose.position.x, c.pose.position.y, c.pose.position.z = x, y, z
            c.pose.orientation.w = 1.0
            c.size.x = c.size.y = c.size.z = names.GT_STATUS_MARKER_M
            c.color.r, c.color.g, c.color.b, c.color.a = rgba
        out.append((at, u.SerializeToString()))

    def delete(at: int) -> None:
        u = cls()
        d = u.deletions.add()
        stamp(d, at)
        d.type, d.id = MATCHING_ID, names.GT_STATUS_ENTITY_ID
        out.append((at, u.SerializeToString()))

    if not spans:
        return out
    first, last = int(t[0]), int(t[-1])
    if int(t[spans[0][0]]) - first > gap:
        late = (int(t[spans[0][0]]) - first) / names.NS_PER_S
        show(first, pos[spans[0][0]], f"ground truth from +{late:.1f} s", marker=False)
    for k, (a, b) in enumerate(spans):
        if int(t[a]) > first and out:
            delete(int(t[a]))
        end = int(t[b])
        if k + 1 < len(spans):
            pause = (int(t[spans[k + 1][0]]) - end) / names.NS_PER_S
            show(int(t[b + 1]), pos[b], f"ground truth pauses: {pause:.1f} s", marker=True)
        elif last - end > gap:
            show(int(t[b + 1]), pos[b],
                 f"ground truth ends: {(last - end) / names.NS_PER_S:.1f} s before the log",
                 marker=True)
    return out


# --- bulk decoders: messages of a channel back to columns ------------------------------------------
_XYZ = "xyz"
_QUAT_FIELDS = ("w", "x", "y", "z")  # the order the arrays take, not the fields'
_IMU_VECTORS = ("angular_velocity", "linear_acceleration", "magnetic_field")


def decode_imu(msgs, schema, path="") -> dict[str, np.ndarray]:
    """riotlog.Imu messages (:class:`riotlog.mcap.bulkread.Messages`) as columns: ``gyro``,
    ``accel``, ``mag`` (n, 3) float32, ``attitude`` (n, 4) float32 w, x, y, z, ``sample``
    and ``flags`` (n,) int64, and ``has_orientation`` (n,) bool."""
    from riotlog.mcap.bulkread import Layout

    fields = [f"{v}.{c}" for v in _IMU_VECTORS for c in _XYZ]
    fields += [f"orientation.{c}" for c in _QUAT_FIELDS] + ["sample", "flags"]
    cols = Layout.of_schema(schema, fields, ["orientation"]).decode(msgs, path=path)

    def stack(names_: list[str]) -> np.ndarray:
        return np.column_stack([cols[k] for k in names_]).astype(np.float32)

    return {"gyro": stack([f"angular_velocity.{c}" for c in _XYZ]),
            "accel": stack([f"linear_acceleration.{c}" for c in _XYZ]),
            "mag": stack([f"magnetic_field.{c}" for c in _XYZ]),
            "attitude": stack([f"orientation.{c}" for c in _QUAT_FIELDS]),
            "sample": cols["sample"], "flags": cols["flags"],
            "has_orientation": cols["orientation"]}


def decode_covariance(msgs, schema, path="") -> np.ndarray:
    """riotlog.PositionCovariance messages as (n, 3, 3) covariances, m² (symmetric)."""
    from riotlog.mcap.bulkread import Layout

    fields = [f"cov_{'xyz'[i]}{'xyz'[j]}_m2" for i, j in COVARIANCE_ENTRIES]
    cols = Layout.of_schema(schema, fields).decode(msgs, path=path)
    cov = np.empty((len(msgs), 3, 3))
    for (i, j), f in zip(COVARIANCE_ENTRIES, fields):
        cov[:, i, j] = cov[:, j, i] = cols[f]
    return cov


def decode_pose_in_frame(msgs, schema, path="") -> tuple[np.ndarray, np.ndarray]:
    """foxglove.PoseInFrame messages as ``pos`` (n, 3) and ``quat`` (n, 4) w, x, y, z."""
    from riotlog.mcap.bulkread import Layout

    fields = [f"pose.position.{c}" for c in _XYZ] + [f"pose.orientation.{c}" for c in _QUAT_FIELDS]
    cols = Layout.of_schema(schema, fields).decode(msgs, path=path)
    return (np.column_stack([cols[f] for f in fields[:3]]),
            np.column_stack([cols[f] for f in fields[3:]]))
