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
