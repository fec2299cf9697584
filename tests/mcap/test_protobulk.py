"""The bulk protobuf encoder against protobuf's own decoder and foxglove-sdk's encoder."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from riotlog import geometry
from riotlog.mcap import protobulk as pb
from riotlog.lake import channels as enc
from riotlog.schemas import channels as ch
from riotlog.schemas import names


@settings(deadline=None)  # the first call compiles the encoder
@given(st.lists(st.integers(min_value=0, max_value=2**63 - 1), min_size=1, max_size=50))
def test_varints_decode_to_their_values(values):
    from google.protobuf.internal import decoder

    enc = pb.varint(np.array(values, dtype=np.int64))
    for value, raw in zip(values, enc.messages()):
        decoded, end = decoder._DecodeVarint(raw, 0)
        assert (decoded, end) == (value, len(raw))


def _rng_poses(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, 10**12, n))
    pos = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return t, pos, q


def test_pose_in_frame_equals_foxglove_sdk_encoding():
    import foxglove.messages as fm

    t, pos, q = _rng_poses(50)
    t[0] = 0  # zero fields are written explicitly by us, omitted by the SDK
    pos[1] = 0.0
    ours = enc.encode_pose_in_frame(t, pos, q).messages()
    decode = ch.decoder(names.SCHEMA_POSE, ch.foxglove_schema(names.SCHEMA_POSE).data)
    for i in range(len(t)):
        sdk = fm.PoseInFrame(
            timestamp=fm.Timestamp(int(t[i] // 10**9), int(t[i] % 10**9)),
            frame_id=names.FRAME_WORLD,
            pose=fm.Pose(position=fm.Vector3(x=pos[i, 0], y=pos[i, 1], z=pos[i, 2]),
                         orientation=fm.Quaternion(x=q[i, 1], y=q[i, 2], z=q[i, 3], w=q[i, 0])),
        ).encode()
        assert decode(ours[i]) == decode(sdk)


def test_imu_round_trip_is_exact_in_float32():
    rng = np.random.default_rng(1)
    n = 20
    v = [rng.normal(size=(n, 3)).astype(np.float32) for _ in range(5)]
    att = rng.normal(size=(n, 4)).astype(np.float32)
    t = np.arange(n) * names.SYN_PERIOD_NS + 123 * names.NS_PER_S
    flags = rng.integers(0, 32, n)
    msgs = enc.encode_imu(t, *v, att, np.arange(n), flags).messages()
    decode = ch.decoder(names.SCHEMA_IMU, ch.imu_schema().data)
    for i, raw in enumerate(msgs):
        m = decode(raw)
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == t[i]
        assert m.frame_id == names.FRAME_IMU
        got = [m.angular_velocity, m.linear_acceleration, m.gravity, m.user_acceleration,
               m.magnetic_field]
        for arr, vec in zip(v, got):
            assert np.array_equal(arr[i], np.array([vec.x, vec.y, vec.z], dtype=np.float32))
        o = m.orientation
        assert np.array_equal(att[i], np.array([o.w, o.x, o.y, o.z], dtype=np.float32))
        assert (m.sample, m.flags) == (i, flags[i])


def test_trail_holds_the_recent_path_oldest_first():
    n = 3000
    t, pos, q = _rng_poses(n, seed=2)
    t = np.arange(n) * names.SYN_PERIOD_NS
    at, idx, present = enc.trail_indices(n)
    msgs = enc.encode_trail(t[at], pos, q, idx, present).messages()
    decode = ch.decoder(names.SCHEMA_POSES, ch.foxglove_schema(names.SCHEMA_POSES).data)
    first, last = decode(msgs[0]), decode(msgs[-1])
    assert len(first.poses) == 1
    span = names.TRAIL_SPAN_S * names.SYN_RATE_HZ // names.TRAIL_STEP + 1
    assert len(last.poses) == span
    newest = last.poses[-1].position
    assert (newest.x, newest.y, newest.z) == tuple(pos[at[-1]])
    oldest = last.poses[0].position
    assert oldest.x == pos[at[-1] - (span - 1) * names.TRAIL_STEP, 0]


# --- every message type against protobuf's own serialisation ---------------------------------
# lengths on both sides of the varint boundaries of one, two and three bytes
_LENGTHS = st.one_of(st.integers(0, 300), st.sampled_from([126, 127, 128, 129, 16_382, 16_383,
                                                            16_384, 16_385, 20_000]))
_TEXT_CHARS = st.sampled_from(["a", "é", "€", "𝄞"])  # one to four UTF-8 bytes each


def _nested_class():
    """A test schema whose messages nest and hold strings and varints of any length:
    ``Node { uint64 n = 1; string text = 2; Node child = 3; }``, ``Root { Node node = 1;
    string label = 2; }``."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(name="nested_test.proto", package="t", syntax="proto3")
    node = f.message_type.add(name="Node")
    node.field.add(name="n", number=1, type=F.TYPE_UINT64, label=F.LABEL_OPTIONAL)
    node.field.add(name="text", number=2, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    node.field.add(name="child", number=3, type=F.TYPE_MESSAGE, type_name=".t.Node",
                   label=F.LABEL_OPTIONAL)
    root = f.message_type.add(name="Root")
    root.field.add(name="node", number=1, type=F.TYPE_MESSAGE, type_name=".t.Node",
                   label=F.LABEL_OPTIONAL)
    root.field.add(name="label", number=2, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("t.Root"))


@settings(deadline=None, max_examples=40)
@given(levels=st.lists(st.tuples(st.lists(st.integers(1, 2**63 - 1), min_size=3, max_size=3),
                                 _LENGTHS, _TEXT_CHARS), min_size=1, max_size=4),
       label=st.tuples(_LENGTHS, _TEXT_CHARS))
def test_nested_messages_of_any_length_equal_protobufs_bytes(levels, label):
    """Varints, strings and embedded messages nested ``len(levels)`` deep, their lengths
    crossing 127 and 16,383 bytes: byte for byte protobuf's own serialisation (no field
    holds its default value, so protobuf writes every field too)."""
    Root = _nested_class()
    Node = type(Root().node)
    n = 3
    body, expected_nodes = None, None
    for ns, length, char in reversed(levels):  # the innermost first
        text = (char * length) or char
        parts = [pb.field_varint(1, np.array(ns, dtype=np.int64)), pb.field_string(2, n, text)]
        if body is not None:
            parts.append(pb.field_message(3, body))
        body = pb.concat(*parts)
        expected_nodes = [Node(n=ns[i], text=text, child=expected_nodes[i] if expected_nodes
                               else None) for i in range(n)]
    label_text = (label[1] * label[0]) or label[1]
    ours = pb.concat(pb.field_message(1, body), pb.field_string(2, n, label_text)).messages()
    for i in range(n):
        expected = Root(node=expected_nodes[i], label=label_text)
        assert ours[i] == expected.SerializeToString()
        assert Root.FromString(ours[i]) == expected


def test_nesting_deeper_than_the_kernel_allows_is_refused_before_encoding():
    body = pb.field_varint(1, np.array([1]))
    for _ in range(pb.MAX_NESTING + 1):
        body = pb.field_message(1, pb.concat(body, pb.field_varint(2, np.array([1]))))
    with pytest.raises(ValueError, match="nested deeper than"):
        body.messages()


_F64 = st.floats(allow_nan=False, width=64)
_F32 = st.floats(allow_nan=False, width=32)
_TIMES = st.integers(0, 2**62)


def _rows(draw, n: int, k: int, elements) -> np.ndarray:
    return np.array(draw(st.lists(st.lists(elements, min_size=k, max_size=k), min_size=n,
                                  max_size=n)), dtype=np.float64).reshape(n, k)


def _ts(t: int) -> dict:
    return dict(seconds=t // 10**9, nanos=t % 10**9)


@settings(deadline=None, max_examples=25)
@given(st.data())
def test_every_channel_message_type_equals_protobufs_own(data):
    """Each encoder of riotlog.lake.channels (every message type of riotlog.schemas.channels)
    against the message protobuf builds from the same values: decoded equal, and protobuf's
    serialisation of it decodes back to the same."""
    draw = data.draw
    n = draw(st.integers(1, 4))
    t = np.array(draw(st.lists(_TIMES, min_size=n, max_size=n)), dtype=np.int64)
    pos = _rows(draw, n, 3, _F64)
    quat = _rows(draw, n, 4, _F64)
    child = draw(st.tuples(_LENGTHS, _TEXT_CHARS))
    child = (child[1] * child[0]) or child[1]
    vec32 = [_rows(draw, n, 3, _F32) for _ in range(5)]
    att = _rows(draw, n, 4, _F32)
    ints = np.array(draw(st.lists(st.integers(0, 2**32 - 1), min_size=2 * n, max_size=2 * n)),
                    dtype=np.int64).reshape(2, n)

    def cls(schema):
        return ch._message_class(schema.name, schema.data)

    def check(schema, encoded, build):
        C = cls(schema)
        for i, raw in enumerate(encoded.messages()):
            want = build(C, i)
            assert C.FromString(raw) == want
            assert C.FromString(want.SerializeToString()) == C.FromString(raw)

    def pose(i, p, q):
        return dict(position=dict(zip("xyz", p[i])), orientation=dict(zip("xyzw", np.roll(q[i], -1))))

    check(ch.foxglove_schema(names.SCHEMA_POSE), enc.encode_pose_in_frame(t, pos, quat),
          lambda C, i: C(timestamp=_ts(t[i]), frame_id=names.FRAME_WORLD,
                         pose=pose(i, pos, quat)))
    check(ch.foxglove_schema(names.SCHEMA_TF), enc.encode_frame_transform(t, child, pos, quat),
          lambda C, i: C(timestamp=_ts(t[i]), parent_frame_id=names.FRAME_WORLD,
                         child_frame_id=child, translation=dict(zip("xyz", pos[i])),
                         rotation=dict(zip("xyzw", np.roll(quat[i], -1)))))
    gt = _rows(draw, n, 3, st.floats(-1e6, 1e6))
    est = _rows(draw, n, 3, st.floats(-1e6, 1e6))
    d = est[:, :2] - gt[:, :2]
    check(ch.error_schema(), enc.encode_error(t, est, gt),
          lambda C, i: C(timestamp=_ts(t[i]), error_m=float(geometry.position_error(est, gt)[i]),
                         dx_m=d[i, 0], dy_m=d[i, 1]))
    check(ch.imu_schema(), enc.encode_imu(t, *vec32, att, ints[0], ints[1]),
          lambda C, i: C(timestamp=_ts(t[i]), frame_id=names.FRAME_IMU,
                         **{f: dict(zip("xyz", v[i])) for f, v in zip(
                             ("angular_velocity", "linear_acceleration", "gravity",
                              "user_acceleration", "magnetic_field"), vec32)},
                         orientation=dict(zip("xyzw", np.roll(att[i], -1))),
                         sample=int(ints[0, i]), flags=int(ints[1, i])))
    # a trail: message i holds k poses drawn from the columns, some absent
    k = draw(st.integers(1, 6))
    idx = np.array(draw(st.lists(st.integers(0, n - 1), min_size=n * k, max_size=n * k))
                   ).reshape(n, k)
    present = np.array(draw(st.lists(st.booleans(), min_size=n * k, max_size=n * k))).reshape(n, k)
    check(ch.foxglove_schema(names.SCHEMA_POSES), enc.encode_trail(t, pos, quat, idx, present),
          lambda C, i: C(timestamp=_ts(t[i]), frame_id=names.FRAME_WORLD,
                         poses=[pose(j, pos, quat) for j in idx[i][present[i]]]))


def test_rows_of_an_encoding_are_those_messages():
    n = 50
    enc = pb.concat(pb.field_varint(1, np.arange(n) * 1000),
                    pb.optional(np.arange(n) % 3 == 0, pb.fields_float(2, np.ones((n, 2)))),
                    pb.from_payloads([bytes([i]) * (i % 5) for i in range(n)]))
    assert enc.rows(7, 31).messages() == enc.messages()[7:31]


def test_gather_copies_runs_to_their_places():
    src = np.arange(20, dtype=np.uint8)
    out = np.zeros(7, dtype=np.uint8)
    pb.gather(src, np.array([10, 2]), np.array([3, 4]), np.array([4, 0]), out)
    assert out.tolist() == [2, 3, 4, 5, 10, 11, 12]
