"""Channel schemas of a riotlog log, each next to its decoder.

Poses, trails and transforms use Foxglove's own protobuf schemas (taken from foxglove-sdk),
so Foxglove and Lichtblick draw them in the 3D panel. The IMU uses ``riotlog.Imu``, a
protobuf schema of this module, in float32 (the sensors give five significant digits).

Decoders turn bytes back into protobuf messages; the bulk encoders of these messages are in
:mod:`riotlog.lake.channels` (this package imports nothing else of riotlog).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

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


#: riotlog.PositionCovariance: how sure an estimate is of its position (foxglove.PoseInFrame has
#: no covariance), one message a sample of ``/est/V/covariance``. The six entries of the
#: symmetric 3 x 3 covariance (world frame; ROS's PoseWithCovariance holds the same numbers
#: row-major), then what a Plot panel draws without arithmetic: the x-y figures of
#: :func:`riotlog.geometry.xy_sigma` and :func:`riotlog.geometry.xy_ellipse` (one sigma; the
#: 95.45% ellipse of ``riotlog eval``'s ``cover_2sigma`` is 2.486 times as wide).
COVARIANCE_FIELDS = (
    (1, "timestamp", ".google.protobuf.Timestamp", "sample time"),
    (2, "frame_id", "string", "the frame of the covariance: world"),
    (3, "cov_xx_m2", "double", "variance of x, m^2"),
    (4, "cov_xy_m2", "double", "covariance of x and y, m^2"),
    (5, "cov_xz_m2", "double", "covariance of x and z, m^2"),
    (6, "cov_yy_m2", "double", "variance of y, m^2"),
    (7, "cov_yz_m2", "double", "covariance of y and z, m^2"),
    (8, "cov_zz_m2", "double", "variance of z, m^2"),
    (9, "sigma_x_m", "double", "standard deviation of x, m"),
    (10, "sigma_y_m", "double", "standard deviation of y, m"),
    (11, "sigma_xy_m", "double", "x-y sigma sqrt((cov_xx + cov_yy) / 2), m"),
    (12, "sigma_major_m", "double", "x-y 1-sigma ellipse: semi-major axis, m"),
    (13, "sigma_minor_m", "double", "x-y 1-sigma ellipse: semi-minor axis, m"),
    (14, "major_angle_rad", "double", "x-y ellipse: angle of the major axis from x towards y, "
     "rad in [-pi/2, pi/2]"),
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
def covariance_schema() -> ChannelSchema:
    data = _with_timestamp(_message_file("PositionCovariance", COVARIANCE_FIELDS))
    return ChannelSchema(names.SCHEMA_COVARIANCE, names.ENCODING_PROTOBUF, data)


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


# --- decoders ---------------------------------------------------------------------------------
@cache
def _message_class(schema_name: str, schema_data: bytes) -> type[Message]:
    pool = descriptor_pool.DescriptorPool()
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def message_type(schema: ChannelSchema) -> type[Message]:
    """The protobuf message class of a schema, to build messages of it."""
    return _message_class(schema.name, bytes(schema.data))


def decoder(schema_name: str, schema_data: bytes):
    """A function from message bytes to a protobuf message of the given schema."""
    cls = _message_class(schema_name, bytes(schema_data))
    return cls.FromString


def message_descriptor(schema_name: str, schema_data: bytes):
    """The protobuf Descriptor of ``schema_name`` in a FileDescriptorSet (for bulk decoding)."""
    return _message_class(schema_name, bytes(schema_data)).DESCRIPTOR
