"""The bulk reader against the ``mcap`` package's reader and protobuf's own decoder, on logs
written by riotlog's writer and by the ``mcap`` package's writer (protobuf's encoder)."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from riotlog.errors import RiotlogError
from riotlog.lake import channels as enc
from riotlog.mcap import bulkread as br
from riotlog.mcap.writer import LogWriter
from riotlog.schemas import channels as ch
from riotlog.schemas import names

IMU_FIELDS = [f"{v}.{c}" for v in ("angular_velocity", "linear_acceleration", "gravity",
                                   "user_acceleration", "magnetic_field") for c in "xyz"]
IMU_FIELDS += [f"orientation.{c}" for c in "xyzw"]
IMU_FIELDS += ["timestamp.seconds", "timestamp.nanos", "sample", "flags"]
POSE_FIELDS = ["timestamp.seconds", "timestamp.nanos"] + [
    f"pose.{p}.{c}" for p, cs in (("position", "xyz"), ("orientation", "xyzw")) for c in cs]
ERROR_FIELDS = ["timestamp.seconds", "timestamp.nanos", "error_m", "dx_m", "dy_m"]


def _value(msg, dotted: str):
    for part in dotted.split("."):
        msg = getattr(msg, part)
    return msg


def _has(msg, dotted: str) -> bool:
    *head, last = dotted.split(".")
    for part in head:
        msg = getattr(msg, part)
    return msg.HasField(last)


def _reference(path):
    """(channel, sequence, log time, publish time, bytes) of every message in file order,
    and the schema of each channel, from the mcap package's reader with CRCs checked."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        rows = [(c.id, m.sequence, m.log_time, m.publish_time, m.data)
                for _, c, m in r.iter_messages(log_time_order=False)]
        summary = r.get_summary()
    return rows, summary


def _check(path, fields_of):
    rows, summary = _reference(path)
    log = br.open_bulk(path)
    got = log.messages()
    assert len(got) == len(rows)
    assert got.channel.tolist() == [r[0] for r in rows]
    assert got.sequence.tolist() == [r[1] for r in rows]
    assert got.log_time.tolist() == [r[2] for r in rows]
    assert got.publish_time.tolist() == [r[3] for r in rows]
    assert got.payloads() == [r[4] for r in rows]
    for cid, c in summary.channels.items():
        schema = summary.schemas[c.schema_id]
        fields, messages = fields_of[schema.name]
        one = log.messages([cid])
        assert one.payloads() == [r[4] for r in rows if r[0] == cid]
        cols = br.Layout.of_schema(schema, fields, messages).decode(one)
        decode = ch.decoder(schema.name, schema.data)
        decoded = [decode(r[4]) for r in rows if r[0] == cid]
        for name in fields:
            want = [_value(m, name) for m in decoded]
            assert cols[name].tolist() == want, name
        for name in messages:
            assert cols[name].tolist() == [_has(m, name) for m in decoded], name


FIELDS_OF = {names.SCHEMA_IMU: (IMU_FIELDS, ["orientation", "gravity"]),
             names.SCHEMA_POSE: (POSE_FIELDS, ["pose"]),
             names.SCHEMA_ERROR: (ERROR_FIELDS, [])}

floats = st.floats(allow_nan=False, width=32)


@st.composite
def _columns(draw):
    n = draw(st.integers(1, 300))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.sampled_from([0.0, 1e-3, 1.0, 1e6]))
    t = np.sort(rng.integers(0, 10**12, n)).astype(np.int64)
    return n, rng, scale, t


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_columns(), st.sampled_from([256, 4096, 1 << 20]), st.booleans(), st.booleans())
def test_bulk_reader_agrees_with_mcap_and_protobuf_on_riotlog_logs(tmp_path_factory, cols, chunk,
                                                                   attitude, with_error):
    n, rng, scale, t = cols
    path = tmp_path_factory.mktemp("bulk") / "log.mcap"
    v = lambda k=3: (rng.normal(size=(n, k)) * scale).astype(np.float32)  # noqa: E731
    w = LogWriter(path, library="test", chunk_size=chunk)
    imu = w.add_channel(names.TOPIC_IMU, ch.imu_schema())
    pose = w.add_channel(names.TOPIC_GT_POSE, ch.foxglove_schema(names.SCHEMA_POSE))
    q = rng.normal(size=(n, 4))
    w.add_rows(t, [(imu, enc.encode_imu(t, v(), v(), v() if attitude else None, v(), v(),
                                        q.astype(np.float32) if attitude else None,
                                        rng.integers(0, 2**32, n), rng.integers(0, 2**10, n))),
                   (pose, enc.encode_pose_in_frame(t, rng.normal(size=(n, 3)) * scale, q),
                    rng.random(n) < 0.7)])
    if with_error:
        err = w.add_channel("/err", ch.error_schema())
        w.add_messages(err, t, enc.encode_error(t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3))))
    w.close()
    _check(path, FIELDS_OF)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_columns(), st.sampled_from(["zstd", ""]), st.sampled_from([512, 1 << 16]))
def test_bulk_reader_agrees_on_logs_of_the_mcap_writer_and_protobuf_encoder(
        tmp_path_factory, cols, compression, chunk):
    from mcap.writer import CompressionType, Writer

    n, rng, scale, t = cols
    path = tmp_path_factory.mktemp("bulk") / "log.mcap"
    Imu = ch._message_class(names.SCHEMA_IMU, ch.imu_schema().data)
    pose_schema = ch.foxglove_schema(names.SCHEMA_POSE)
    Pose = ch._message_class(pose_schema.name, pose_schema.data)
    kind = CompressionType.ZSTD if compression else CompressionType.NONE
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk, compression=kind)
        w.start()
        s_imu = w.register_schema(names.SCHEMA_IMU, "protobuf", ch.imu_schema().data)
        s_pose = w.register_schema(pose_schema.name, "protobuf", pose_schema.data)
        c_imu = w.register_channel(names.TOPIC_IMU, "protobuf", s_imu)
        c_pose = w.register_channel(names.TOPIC_GT_POSE, "protobuf", s_pose)
        for i in range(n):
            m = Imu()
            m.timestamp.seconds, m.timestamp.nanos = divmod(int(t[i]), 10**9)
            m.angular_velocity.x, m.angular_velocity.z = (float(x) for x in rng.normal(size=2) * scale)
            if rng.random() < 0.5:
                m.orientation.w = float(rng.normal())  # present, the other parts left default
            m.sample = int(rng.integers(0, 2**32))
            w.add_message(c_imu, log_time=int(t[i]), publish_time=int(t[-1] - t[i]),
                          data=m.SerializeToString(), sequence=int(rng.integers(0, 2**32)))
            if rng.random() < 0.5:
                p = Pose()
                p.timestamp.nanos = int(t[i] % 10**9)
                p.pose.position.y = float(rng.normal() * scale)
                p.pose.orientation.w = 1.0
                w.add_message(c_pose, log_time=int(t[i]), publish_time=int(t[i]),
                              data=p.SerializeToString(), sequence=i)
        w.finish()
    _check(path, FIELDS_OF)


@pytest.fixture
def small_log(tmp_path):
    path = tmp_path / "small.mcap"
    t = np.arange(2000, dtype=np.int64) * names.SYN_PERIOD_NS
    with LogWriter(path, library="test", chunk_size=4096) as w:
        cid = w.add_channel(names.TOPIC_GT_POSE, ch.foxglove_schema(names.SCHEMA_POSE))
        w.add_messages(cid, t, enc.encode_pose_in_frame(t, np.ones((2000, 3)),
                                                        np.tile([1.0, 0, 0, 0], (2000, 1))))
    return path


def test_a_flipped_chunk_byte_is_a_one_line_crc_error(small_log, tmp_path):
    log = br.open_bulk(small_log)
    ci = log.summary.chunk_indexes[3]
    data = bytearray(small_log.read_bytes())
    data[ci.chunk_start_offset + ci.chunk_length - 5] ^= 0xFF  # inside the compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RiotlogError) as e:
        br.open_bulk(bad).messages()
    msg = str(e.value)
    assert "\n" not in msg and str(bad) in msg and f"chunk at byte {ci.chunk_start_offset}" in msg


def test_a_truncated_log_is_a_one_line_error(small_log, tmp_path):
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(small_log.read_bytes()[:small_log.stat().st_size // 2])
    with pytest.raises(RiotlogError, match="cut.mcap: not a valid MCAP file") as e:
        br.open_bulk(bad)
    assert str(e.value).startswith(f"{bad}: ") and "\n" not in str(e.value)


def test_a_malformed_message_names_its_row():
    buf = np.frombuffer(b"\x0a\x05\x08\x01", dtype=np.uint8)  # a length past the end
    msgs = br.Messages(buf, np.zeros(1, np.int64), *(np.zeros(1, np.int64) for _ in range(4)),
                       np.zeros(1, np.int64), np.full(1, 4, np.int64))
    layout = br.Layout.of_schema(_schema(names.SCHEMA_POSE), POSE_FIELDS)
    with pytest.raises(RiotlogError, match="x.mcap: message 0 of channel 0 is not valid"):
        layout.decode(msgs, path="x.mcap")


def test_layouts_refuse_fields_they_cannot_decode():
    s = _schema(names.SCHEMA_POSE)
    for bad in ("pose.nowhere", "frame_id", "pose"):
        with pytest.raises(ValueError):
            br.Layout.of_schema(s, [bad])
    poses = _schema(names.SCHEMA_POSES)
    with pytest.raises(ValueError, match="repeated"):
        br.Layout.of_schema(poses, ["poses.position.x"])


def _schema(name):
    from mcap.records import Schema

    s = ch.foxglove_schema(name)
    return Schema(id=1, name=s.name, encoding=s.encoding, data=s.data)


def test_an_empty_channel_selection_reads_nothing(small_log):
    log = br.open_bulk(small_log)
    assert len(log.messages([999])) == 0
    assert log.topic("/nowhere") is None
