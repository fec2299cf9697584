"""Arrow schemas of the lake's tables, with the unit of each column in its field metadata.

``samples``: one row a 100 Hz sample (one Parquet file a sequence under tables/samples/).
``windows``: one row a window of ``window`` samples every ``stride``; its tensors are
fixed-size lists, so a record batch becomes a (B, window, k) array without a copy per row.
``sequences``: one row a sequence (tables/sequences.parquet).
"""

from __future__ import annotations

import pyarrow as pa

#: IMU features of a window, in this order (the models' 9D input): gyro, accel, mag.
WINDOW_IMU_FEATURES = ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z",
                       "mag_x", "mag_y", "mag_z")


def _f(name: str, type_: pa.DataType, unit: str = "", doc: str = "") -> pa.Field:
    meta = {}
    if unit:
        meta["unit"] = unit
    if doc:
        meta["doc"] = doc
    return pa.field(name, type_, nullable=False, metadata=meta or None)


def _xyz(prefix: str, type_: pa.DataType, unit: str, doc: str) -> list[pa.Field]:
    return [_f(f"{prefix}_{c}", type_, unit, doc) for c in "xyz"]


def _wxyz(prefix: str, type_: pa.DataType, doc: str) -> list[pa.Field]:
    return [_f(f"{prefix}_{c}", type_, "", doc) for c in "wxyz"]


F32 = pa.float32()
F64 = pa.float64()

SAMPLES = pa.schema([
    _f("seq_id", pa.string(), doc="sequence id"),
    _f("sample", pa.int32(), doc="row index in the source files"),
    _f("t_ns", pa.int64(), "ns", "time from the first sample"),
    *_xyz("gyro", F32, "rad/s", "rotation rate"),
    *_xyz("acc", F32, "m/s^2", "specific force, points up at rest"),
    *_xyz("grav", F32, "m/s^2", "gravity in the body frame (CoreMotion)"),
    *_xyz("uacc", F32, "m/s^2", "user acceleration (gravity removed)"),
    *_xyz("mag", F32, "uT", "magnetic field"),
    _f("att_roll", F32, "rad"), _f("att_pitch", F32, "rad"), _f("att_yaw", F32, "rad"),
    *_wxyz("att", F32, "CoreMotion attitude quaternion, arbitrary yaw reference"),
    _f("vicon_frame", pa.int64(), doc="Vicon frame counter"),
    *_xyz("pos", F64, "m", "ground-truth position, world frame, z up"),
    *_wxyz("quat", F64, "ground-truth attitude quaternion, w >= 0"),
    _f("flags", pa.uint16(), doc="quality flags, riotlog.schemas.names.FLAG_*"),
])


def windows_schema(window: int) -> pa.Schema:
    def tensor(k: int) -> pa.DataType:
        return pa.list_(pa.list_(F32, k), window)

    return pa.schema([
        _f("seq_id", pa.string()),
        _f("win", pa.int32(), doc="window index within the sequence"),
        _f("start", pa.int32(), doc="first sample of the window"),
        _f("t0_ns", pa.int64(), "ns", "time of the first sample"),
        _f("n_flagged", pa.int32(), doc="samples of the window with any quality flag"),
        _f("imu", tensor(len(WINDOW_IMU_FEATURES)), doc="gyro rad/s, acc m/s^2, mag uT"),
        _f("att", tensor(4), doc="CoreMotion attitude (w, x, y, z)"),
        _f("pos", tensor(3), "m", "ground-truth position, world frame"),
        _f("quat", tensor(4), doc="ground-truth attitude (w, x, y, z)"),
    ], metadata={"window": str(window)})


SEQUENCES = pa.schema([
    _f("seq_id", pa.string()),
    _f("scene", pa.string()), _f("attachment", pa.string()), _f("activity", pa.string()),
    _f("user", pa.string()), _f("device", pa.string()), _f("variant", pa.string()),
    _f("source_dir", pa.string(), doc="leaf folder relative to the dataset root"),
    _f("n_samples", pa.int64()),
    _f("duration_s", F64, "s"),
    _f("distance_m", F64, "m", "2D ground-truth path length"),
    _f("imu_duplicates", pa.int64()), _f("vicon_repeats", pa.int64()),
    _f("vicon_jumps", pa.int64()), _f("quat_flips", pa.int64()),
    _f("window", pa.int32()), _f("stride", pa.int32()), _f("n_windows", pa.int64()),
    _f("imu_sha256", pa.string()), _f("vicon_sha256", pa.string()),
    _f("log_path", pa.string(), doc="the sequence's MCAP log, relative to the lake"),
    _f("log_bytes", pa.int64()),
])
