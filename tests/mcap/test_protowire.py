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
