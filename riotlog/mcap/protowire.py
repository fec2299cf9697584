"""Protobuf's wire format: its wire types, the nesting riotlog allows, and the bulk decoder.

:class:`Layout` decodes protobuf fields of every message of a channel into columns with one
compiled kernel: fields named by their dotted path in the schema
(``angular_velocity.x``), embedded messages descended, their presence kept. The encoder
(:mod:`riotlog.mcap.protobulk`) writes the same wire types and nests no deeper than
:data:`MAX_NESTING`, the depth this decoder reads.

The codes are plain ints, so that numba compiles them into its kernels as constants.
"""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

from riotlog.errors import RiotlogError
from riotlog.mcap.records import Messages

# wire types (the low 3 bits of a tag); 3 and 4 (groups) are not proto3, 6 and 7 not defined
WIRE_VARINT = 0
WIRE_I64 = 1
WIRE_LEN = 2
WIRE_I32 = 5
#: embedded messages inside embedded messages, at most: the depth of the encoder's and the
#: decoder's stacks (protobuf's own parsers allow 100)
MAX_NESTING = 64

# what the decoder does with a field: how it reads its value and into which column
K_SKIP, K_MESSAGE, K_F32, K_F64, K_VARINT, K_ZIGZAG, K_FIXED64, K_FIXED32, K_SFIXED32 = range(9)


@numba.njit(cache=True, nogil=True)
def _decode(buf, starts, ends, kind, target, node_column, out_f, out_i, present
            ):  # pragma: no cover - compiled
    """Decode every message ``buf[starts[r]:ends[r]]``; returns -1, or the row of a malformed
    message."""
    n_fields = kind.shape[1]
    stack_end = np.zeros(MAX_NESTING, dtype=np.int64)
    stack_node = np.zeros(MAX_NESTING, dtype=np.int64)
    u8 = np.zeros(1, dtype=np.uint64)
    f8 = u8.view(np.float64)
    u4 = np.zeros(1, dtype=np.uint32)
    f4 = u4.view(np.float32)
    i4 = u4.view(np.int32)
    for r in range(starts.shape[0]):
        pos = starts[r]
        end = ends[r]
        node = 0
        depth = 0
        while True:
            if pos >= end:
                if pos > end:
                    return r
                if depth == 0:
                    break
                depth -= 1
                end = stack_end[depth]
                node = stack_node[depth]
                continue
            tag, pos = _varint(buf, pos, end)
            if pos < 0:
                return r
            fno = np.int64(tag >> np.uint64(3))
            wire = np.int64(tag & np.uint64(7))
            # each branch reads only the kinds of its wire type: a field of another wire type
            # than the schema's is skipped, as protobuf skips an unknown field
            k = kind[node, fno] if fno < n_fields else K_SKIP
            if wire == WIRE_VARINT:
                v, pos = _varint(buf, pos, end)
                if pos < 0:
                    return r
                if k == K_VARINT:
                    out_i[r, target[node, fno]] = np.int64(v)
                elif k == K_ZIGZAG:
                    out_i[r, target[node, fno]] = (np.int64(v >> np.uint64(1))
                                                   ^ -np.int64(v & np.uint64(1)))
            elif wire == WIRE_I64:
                if pos + 8 > end:
                    return r
                v = _fixed(buf, pos, 8)
                pos += 8
                if k == K_F64:
                    u8[0] = v
                    out_f[r, target[node, fno]] = f8[0]
                elif k == K_FIXED64:
                    out_i[r, target[node, fno]] = np.int64(v)
            elif wire == WIRE_I32:
                if pos + 4 > end:
                    return r
                u4[0] = np.uint32(_fixed(buf, pos, 4))
                pos += 4
                if k == K_F32:
                    out_f[r, target[node, fno]] = f4[0]
                elif k == K_FIXED32:
                    out_i[r, target[node, fno]] = np.int64(u4[0])
                elif k == K_SFIXED32:
                    out_i[r, target[node, fno]] = np.int64(i4[0])
            elif wire == WIRE_LEN:
                v, pos = _varint(buf, pos, end)
                length = np.int64(v)
                if pos < 0 or length < 0 or pos + length > end:
                    return r
                if k == K_MESSAGE:
                    if depth >= MAX_NESTING:
                        return r
                    stack_end[depth] = end
                    stack_node[depth] = node
                    depth += 1
                    node = target[node, fno]
                    present[r, node_column[node]] = True
                    end = pos + length
                else:
                    pos += length
            else:
                return r  # groups and the undefined wire types
    return -1


@numba.njit(cache=True, inline="always")
def _varint(buf, pos, end):  # pragma: no cover - compiled
    """The varint at ``buf[pos:end]`` and the position after it; the position is -1 where
    the varint runs past ``end`` or past ten bytes."""
    v = np.uint64(0)
    shift = 0
    while True:
        if pos >= end or shift > 63:
            return v, np.int64(-1)
        b = buf[pos]
        pos += 1
        v |= np.uint64(b & 0x7F) << np.uint64(shift)
        shift += 7
        if b < 0x80:
            return v, np.int64(pos)


@numba.njit(cache=True, inline="always")
def _fixed(buf, pos, n):  # pragma: no cover - compiled
    """The ``n``-byte little-endian unsigned integer at ``buf[pos:pos + n]``."""
    v = np.uint64(0)
    for j in range(n):
        v |= np.uint64(buf[pos + j]) << np.uint64(8 * j)
    return v


def _kind_of(fd) -> int:
    from google.protobuf.descriptor import FieldDescriptor as F

    return {F.TYPE_FLOAT: K_F32, F.TYPE_DOUBLE: K_F64, F.TYPE_INT64: K_VARINT,
            F.TYPE_UINT64: K_VARINT, F.TYPE_INT32: K_VARINT, F.TYPE_UINT32: K_VARINT,
            F.TYPE_BOOL: K_VARINT, F.TYPE_ENUM: K_VARINT, F.TYPE_SINT32: K_ZIGZAG,
            F.TYPE_SINT64: K_ZIGZAG, F.TYPE_FIXED64: K_FIXED64, F.TYPE_SFIXED64: K_FIXED64,
            F.TYPE_FIXED32: K_FIXED32, F.TYPE_SFIXED32: K_SFIXED32,
            F.TYPE_MESSAGE: K_MESSAGE}.get(fd.type, K_SKIP)


class Layout:
    """Which fields of a protobuf message type to decode into columns.

    ``fields``: dotted paths of scalar fields (numbers: float, double, the integer types,
    bool, enum), e.g. ``"pose.position.x"``; ``messages``: dotted paths of embedded
    messages whose presence to report. Repeated fields, strings and bytes are not decoded.
    """

    def __init__(self, descriptor, fields: list[str], messages: list[str] = ()) -> None:
        self.fields = list(fields)
        self.messages = list(messages)
        nodes: dict[tuple[str, ...], object] = {(): descriptor}
        entries: dict[tuple[int, int], tuple[int, int]] = {}  # (node, field no) -> (kind, target)
        node_ids: dict[tuple[str, ...], int] = {(): 0}
        self._float: dict[str, int] = {}
        self._int: dict[str, int] = {}

        def node_of(path: tuple[str, ...]) -> int:
            if path in node_ids:
                return node_ids[path]
            parent = node_of(path[:-1])
            fd = self._field(nodes[path[:-1]], path, descriptor)
            if _kind_of(fd) != K_MESSAGE:
                raise ValueError(f"{descriptor.full_name}: {'.'.join(path)} is not a message")
            nid = len(node_ids)
            node_ids[path] = nid
            nodes[path] = fd.message_type
            entries[(parent, fd.number)] = (K_MESSAGE, nid)
            return nid

        for name in self.fields:
            path = tuple(name.split("."))
            parent = node_of(path[:-1])
            fd = self._field(nodes[path[:-1]], path, descriptor)
            k = _kind_of(fd)
            if k in (K_SKIP, K_MESSAGE):
                raise ValueError(f"{descriptor.full_name}: {name} is not a number field")
            cols = self._float if k in (K_F32, K_F64) else self._int
            cols[name] = len(cols)
            entries[(parent, fd.number)] = (k, cols[name])
        for name in self.messages:
            node_of(tuple(name.split(".")))
        self._node_ids = node_ids
        width = 1 + max((f for _, f in entries), default=0)
        self._kind = np.zeros((len(node_ids), width), dtype=np.int64)
        self._target = np.zeros((len(node_ids), width), dtype=np.int64)
        for (node, fno), (k, t) in entries.items():
            self._kind[node, fno] = k
            self._target[node, fno] = t
        self._node_column = np.arange(len(node_ids), dtype=np.int64)

    @staticmethod
    def _field(msg, path: tuple[str, ...], root):
        fd = msg.fields_by_name.get(path[-1])
        if fd is None:
            raise ValueError(f"{root.full_name} has no field {'.'.join(path)}")
        if fd.is_repeated:
            raise ValueError(f"{root.full_name}: {'.'.join(path)} is repeated: not decoded here")
        return fd

    @classmethod
    def of_schema(cls, schema, fields: list[str], messages: list[str] = ()) -> Layout:
        """A layout of the message type of an mcap Schema record (protobuf encoding)."""
        from riotlog.schemas.channels import message_descriptor

        return cls(message_descriptor(schema.name, bytes(schema.data)), fields, messages)

    def decode(self, msgs: Messages, *, path: Path | str = "") -> dict[str, np.ndarray]:
        """Every message's fields: ``{field: (m,) float64 or int64}`` (proto3 defaults where a
        field is absent) and ``{message: (m,) bool}``, whether it is there."""
        n = len(msgs)
        out_f = np.zeros((n, len(self._float)), dtype=np.float64)
        out_i = np.zeros((n, len(self._int)), dtype=np.int64)
        present = np.zeros((n, len(self._node_ids)), dtype=np.bool_)
        bad = _decode(msgs.buf, msgs.start, msgs.end, self._kind, self._target,
                      self._node_column, out_f, out_i, present)
        if bad >= 0:
            raise RiotlogError(f"{path}: message {bad} of channel {int(msgs.channel[bad])} "
                               "is not valid protobuf (or nests deeper than "
                               f"{MAX_NESTING} messages)")
        out: dict[str, np.ndarray] = {}
        for name, j in self._float.items():
            out[name] = out_f[:, j]
        for name, j in self._int.items():
            out[name] = out_i[:, j]
        for name in self.messages:
            out[name] = present[:, self._node_ids[tuple(name.split("."))]]
        return out
