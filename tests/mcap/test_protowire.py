"""The bulk protobuf decoder's limits, against protobuf's own encoder and parser."""

from __future__ import annotations

import numpy as np
import pytest

from riotlog.errors import RiotlogError
from riotlog.mcap import protobulk as pb
from riotlog.mcap import protowire
from riotlog.mcap.records import Messages


def _chain_class():
    """``Node { uint64 n = 1; Node child = 2; }``: messages nested as deep as one likes."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(name="chain_test.proto", package="c", syntax="proto3")
    node = f.message_type.add(name="Node")
    node.field.add(name="n", number=1, type=F.TYPE_UINT64, label=F.LABEL_OPTIONAL)
    node.field.add(name="child", number=2, type=F.TYPE_MESSAGE, type_name=".c.Node",
                   label=F.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("c.Node"))


def _messages(payloads: list[bytes]) -> Messages:
    lengths = np.array([len(p) for p in payloads], dtype=np.int64)
    end = np.cumsum(lengths)
    zeros = np.zeros(len(payloads), np.int64)
    return Messages(np.frombuffer(b"".join(payloads), dtype=np.uint8), zeros, zeros, zeros,
                    zeros, end - lengths, end - lengths, end)


def test_what_the_encoder_nests_deepest_the_decoder_reads():
    """The encoder's deepest messages (MAX_NESTING embedded in one another), read back: one
    limit for both sides."""
    Node = _chain_class()
    depth = protowire.MAX_NESTING
    values = np.array([1, 2**63 - 1, 300], dtype=np.int64)
    body = pb.field_varint(1, values)
    for _ in range(depth):
        body = pb.field_message(2, body)
    ours = body.messages()
    path = ".".join(["child"] * depth)
    layout = protowire.Layout(Node.DESCRIPTOR, [f"{path}.n"], [path])
    cols = layout.decode(_messages(ours))
    assert cols[f"{path}.n"].tolist() == values.tolist()
    assert cols[path].tolist() == [True] * 3
    for raw, v in zip(ours, values.tolist()):  # and protobuf reads the same
        m = Node.FromString(raw)
        for _ in range(depth):
            m = m.child
        assert m.n == v


def test_messages_nested_deeper_than_the_limit_are_a_one_line_error():
    Node = _chain_class()
    depth = protowire.MAX_NESTING + 1
    root = Node()
    m = root
    for _ in range(depth):
        m = m.child
    m.n = 7
    path = ".".join(["child"] * depth)
    layout = protowire.Layout(Node.DESCRIPTOR, [f"{path}.n"])
    with pytest.raises(RiotlogError, match=f"x.mcap: message 0 .* deeper than "
                                           f"{protowire.MAX_NESTING}") as e:
        layout.decode(_messages([root.SerializeToString()]), path="x.mcap")
    assert "\n" not in str(e.value)


def test_a_field_of_another_wire_type_than_the_schemas_is_skipped_as_unknown():
    """As protobuf's parser does: a double where the schema has a uint64 is not read."""
    Node = _chain_class()
    raw = bytes([1 << 3 | protowire.WIRE_I64]) + np.float64(2.5).tobytes()
    raw += Node(child=Node(n=5)).SerializeToString()
    assert Node.FromString(raw).n == 0
    cols = protowire.Layout(Node.DESCRIPTOR, ["n", "child.n"]).decode(_messages([raw]))
    assert cols["n"].tolist() == [0] and cols["child.n"].tolist() == [5]


_SCALARS = {"f_float": "TYPE_FLOAT", "f_double": "TYPE_DOUBLE", "f_int32": "TYPE_INT32",
            "f_int64": "TYPE_INT64", "f_uint32": "TYPE_UINT32", "f_uint64": "TYPE_UINT64",
            "f_sint32": "TYPE_SINT32", "f_sint64": "TYPE_SINT64", "f_fixed32": "TYPE_FIXED32",
            "f_fixed64": "TYPE_FIXED64", "f_sfixed32": "TYPE_SFIXED32",
            "f_sfixed64": "TYPE_SFIXED64", "f_bool": "TYPE_BOOL"}


def _scalars_class():
    """``Scalars`` with a field of every scalar type the decoder reads, and ``inner``, one
    of its own kind."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(name="scalars_test.proto", package="s",
                                           syntax="proto3")
    m = f.message_type.add(name="Scalars")
    for number, (name, kind) in enumerate(_SCALARS.items(), start=1):
        m.field.add(name=name, number=number, type=getattr(F, kind), label=F.LABEL_OPTIONAL)
    m.field.add(name="inner", number=40, type=F.TYPE_MESSAGE, type_name=".s.Scalars",
                label=F.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("s.Scalars"))


def test_every_scalar_type_decodes_as_protobuf_parses_it():
    Scalars = _scalars_class()
    rng = np.random.default_rng(5)
    limits = {"int32": (-2**31, 2**31), "int64": (-2**63, 2**63), "uint32": (0, 2**32),
              "uint64": (0, 2**64), "sint32": (-2**31, 2**31), "sint64": (-2**63, 2**63),
              "fixed32": (0, 2**32), "fixed64": (0, 2**64), "sfixed32": (-2**31, 2**31),
              "sfixed64": (-2**63, 2**63), "bool": (0, 2)}

    def draw(m):
        for name in _SCALARS:
            kind = name[2:]
            if kind in ("float", "double"):
                setattr(m, name, float(rng.normal() * 10.0 ** rng.integers(-30, 30)))
            else:
                lo, hi = limits[kind]
                value = [lo, hi - 1, 0, int(rng.integers(lo, hi, dtype=np.uint64 if lo == 0
                                                         else np.int64))][rng.integers(4)]
                setattr(m, name, bool(value) if kind == "bool" else value)
        return m

    messages = []
    for _ in range(200):
        m = draw(Scalars())
        if rng.random() < 0.5:
            draw(m.inner)
        messages.append(m)
    names = [*_SCALARS, *(f"inner.{n}" for n in _SCALARS)]
    cols = protowire.Layout(Scalars.DESCRIPTOR, names, ["inner"]).decode(
        _messages([m.SerializeToString() for m in messages]))
    for name in names:
        want = []
        for m in messages:
            for part in name.split("."):
                m = getattr(m, part)
            want.append(m)
        if name.endswith(("uint64", "fixed64")) and not name.endswith("sfixed64"):
            want = [w - 2**64 if w >= 2**63 else w for w in want]  # int64 columns: the bits
        got = cols[name].tolist()
        if name.endswith("float"):
            want = np.array(want, dtype=np.float32).astype(np.float64).tolist()
        assert got == want, name
    assert cols["inner"].tolist() == [m.HasField("inner") for m in messages]
