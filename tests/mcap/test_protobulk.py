"""The bulk protobuf encoder against protobuf's own decoder and foxglove-sdk's encoder."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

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
