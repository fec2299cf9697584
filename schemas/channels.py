"""Channel schemas of a riotlog log, each next to its bulk encoder and its decoder.

Poses, trails and transforms use Foxglove's own protobuf schemas (taken from foxglove-sdk),
so Foxglove and Lichtblick draw them in the 3D panel. The IMU uses ``riotlog.Imu``, a
protobuf schema of this module, in float32 (the sensors give five significant digits).

Encoders take columns (numpy arrays, one element a message) and return
:class:`riotlog.protobulk.Encoded`; decoders turn bytes back into protobuf messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

from riotlog import protobulk as pb
from riotlog.schemas import names


@dataclass(frozen=True)
class ChannelSchema:
    """What an MCAP Schema record holds: name, encoding and a FileDescriptorSet."""

    name: str
    encoding: str
    data: bytes


# --- riotlog.Imu ----------------------------------------------------------------------------
#: Field numbers of riotlog.Imu; the units are those of the samples table.
IMU_FIELDS = (
    # (field number, name, type, doc)
    (1, "timestamp", ".google.protobuf.Timestamp", "sample time, nanoseconds from the start"),
    (2, "frame_id", "string", "the phone's IMU body frame"),
    (3, "angular_velocity", ".riotlog.Vector3f", "rotation rate, rad/s"),
    (4, "linear_acceleration", ".riotlog.Vector3f", "specific force, m/s^2 (points up at rest)"),
    (5, "gravity", ".riotlog.Vector3f", "gravity in the body frame, m/s^2 (CoreMotion)"),
    (6, "user_acceleration", ".riotlog.Vector3f", "acceleration without gravity, m/s^2"),
    (7, "magnetic_field", ".riotlog.Vector3f", "magnetic field, microtesla"),
    (8, "orientation", ".riotlog.Quaternionf", "CoreMotion attitude, arbitrary yaw reference"),
    (9, "sample", "uint32", "row index in the source file"),
    (10, "flags", "uint32", "quality flags (riotlog.schemas.names.FLAG_*)"),
)


def _message_file(message: str, fields: tuple, vector_types: bool = False
                  ) -> descriptor_pb2.FileDescriptorProto:
    """A proto3 file ``riotlog/<message>.proto`` holding ``message`` with ``fields``
    ((number, name, type, doc) rows; types: string, uint32, double or a message type),
    and the float vector types riotlog.Vector3f and riotlog.Quaternionf if asked."""
    f = descriptor_pb2.FileDescriptorProto(
        name=f"riotlog/{message}.proto", package="riotlog", syntax="proto3",
        dependency=["google/protobuf/timestamp.proto"],
    )
    F = descriptor_pb2.FieldDescriptorProto
    scalars = {"string": F.TYPE_STRING, "uint32": F.TYPE_UINT32, "double": F.TYPE_DOUBLE}
    if vector_types:
        for type_name, cs in (("Vector3f", "xyz"), ("Quaternionf", "xyzw")):
            m = f.message_type.add(name=type_name)
            for i, c in enumerate(cs, start=1):
                m.field.add(name=c, number=i, type=F.TYPE_FLOAT, label=F.LABEL_OPTIONAL)
    m = f.message_type.add(name=message)
    for number, name, type_name, _doc in fields:
        field = m.field.add(name=name, number=number, label=F.LABEL_OPTIONAL)
        if type_name in scalars:
            field.type = scalars[type_name]
        else:
            field.type = F.TYPE_MESSAGE
            field.type_name = type_name
    return f


#: riotlog.PositionError: an estimate's error against the ground truth, for Plot panels.
ERROR_FIELDS = (
    (1, "timestamp", ".google.protobuf.Timestamp", "sample time"),
    (2, "error_m", "double", "2D position error, m (x-y plane, repaired ground truth)"),
    (3, "dx_m", "double", "estimate minus ground truth along x, m"),
    (4, "dy_m", "double", "estimate minus ground truth along y, m"),
)


def _with_timestamp(f: descriptor_pb2.FileDescriptorProto) -> bytes:
    from google.protobuf import timestamp_pb2

    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    return descriptor_pb2.FileDescriptorSet(file=[ts, f]).SerializeToString()


@cache
def error_schema() -> ChannelSchema:
    data = _with_timestamp(_message_file("PositionError", ERROR_FIELDS))
    return ChannelSchema(names.SCHEMA_ERROR, names.ENCODING_PROTOBUF, data)


@cache
def imu_schema() -> ChannelSchema:
    data = _with_timestamp(_message_file("Imu", IMU_FIELDS, vector_types=True))
    return ChannelSchema(names.SCHEMA_IMU, names.ENCODING_PROTOBUF, data)


@cache
def foxglove_schema(name: str) -> ChannelSchema:
    """A Foxglove schema (``foxglove.PoseInFrame`` ...) as foxglove-sdk ships it."""
    import foxglove.messages as fm

    s = getattr(fm, name.removeprefix("foxglove.")).get_schema()
    return ChannelSchema(s.name, s.encoding, bytes(s.data))


def schema_for(name: str) -> ChannelSchema:
    own = {names.SCHEMA_IMU: imu_schema, names.SCHEMA_ERROR: error_schema}
    return own[name]() if name in own else foxglove_schema(name)


# --- encoders ---------------------------------------------------------------------------------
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


def _quat_wxyz(field: int, wxyz: np.ndarray, double: bool = True) -> pb.Encoded:
    """A quaternion given (w, x, y, z), written in protobuf's (x, y, z, w) field order."""
    enc = pb.fields_double if double else pb.fields_float
    return pb.field_message(field, enc(1, np.roll(wxyz, -1, axis=1)))


def _pose(field: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> pb.Encoded:
    return pb.field_message(field, pb.concat(_vec(1, pos), _quat_wxyz(2, quat_wxyz)))


def encode_imu(
    t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, gravity: np.ndarray,
    user_accel: np.ndarray, mag: np.ndarray, attitude_wxyz: np.ndarray,
    sample: np.ndarray, flags: np.ndarray,
) -> pb.Encoded:
    """riotlog.Imu messages; arrays are (n, 3) or (n, 4) in SI units, (n,) for the rest."""
    n = len(t_ns)
    return pb.concat(
        _timestamp(1, t_ns),
        pb.field_string(2, n, names.FRAME_IMU),
        _vec(3, gyro, double=False),
        _vec(4, accel, double=False),
        _vec(5, gravity, double=False),
        _vec(6, user_accel, double=False),
        _vec(7, mag, double=False),
        _quat_wxyz(8, attitude_wxyz, double=False),
        pb.field_varint(9, sample),
        pb.field_varint(10, flags),
    )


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
    """riotlog.PositionError of estimates ``est`` against ground truth ``gt`` (n, >= 2)."""
    d = est[:, :2] - gt[:, :2]
    return pb.concat(_timestamp(1, t_ns),
                     pb.fields_double(2, np.column_stack([np.hypot(d[:, 0], d[:, 1]), d])))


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
    poses = [pb.optional(present[:, j], _pose(3, pos[idx[:, j]], quat_wxyz[idx[:, j]]))
             for j in range(idx.shape[1])]
    return pb.concat(_timestamp(1, t_ns), pb.field_string(2, n, names.FRAME_WORLD), *poses)


# --- decoders ---------------------------------------------------------------------------------
@cache
def _message_class(schema_name: str, schema_data: bytes) -> type[Message]:
    pool = descriptor_pool.DescriptorPool()
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def decoder(schema_name: str, schema_data: bytes):
    """A function from message bytes to a protobuf message of the given schema."""
    cls = _message_class(schema_name, bytes(schema_data))
    return cls.FromString
