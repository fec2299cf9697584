"""Vectorised protobuf encoding: one numpy pass encodes a whole column of messages.

Logs hold millions of small messages of a fixed layout (an IMU sample, a pose), and a
Python call per message costs more than everything else ingest does. Here a message
type is built from parts, once per column: each part is a byte matrix ``(n, width)``
(or one row shared by all messages) with an optional mask of the bytes really there
(varints and repeated fields vary in length). Parts are only laid side by side when the
messages are flattened, back to back, through the mask.

Every field is written, zeros included. That is valid proto3 (a parser reads an explicit
default like any other value) and keeps the layout fixed; the decoded messages equal
those of any other encoder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_WIRE_VARINT = 0
_WIRE_I64 = 1
_WIRE_LEN = 2
_WIRE_I32 = 5


@dataclass(frozen=True)
class _Part:
    """``width`` bytes of each message: ``data`` (n or 1, width) uint8, or for fixed-size
    fields ``values`` (n, k) with one tag byte before each value; ``mask`` (n, width) marks
    the bytes really there (None: all of them)."""

    width: int
    mask: np.ndarray | None = None
    data: np.ndarray | None = None
    values: np.ndarray | None = None
    tags: np.ndarray | None = None

    def dtype_fields(self, key: str) -> list[tuple]:
        """This part as fields of a packed structured dtype (typed columns copy fast)."""
        if self.data is not None:
            return [(key, "u1", (self.width,))]
        assert self.values is not None
        fields: list[tuple] = []
        for j in range(self.values.shape[1]):
            fields += [(f"{key}t{j}", "u1"), (f"{key}v{j}", self.values.dtype.str)]
        return fields

    def template(self) -> np.ndarray | None:
        """The bytes that are the same in every message, or None if they differ."""
        if self.data is not None:
            return self.data[0] if self.data.shape[0] == 1 else None
        assert self.values is not None and self.tags is not None
        size = self.values.dtype.itemsize
        row = np.zeros((self.values.shape[1], 1 + size), dtype=np.uint8)
        row[:, 0] = self.tags
        return row.reshape(-1)

    def fill(self, rows: np.ndarray, key: str) -> None:
        """Write what differs between messages (the template holds the rest)."""
        if self.data is not None:
            if self.data.shape[0] != 1:
                rows[key] = self.data
            return
        assert self.values is not None
        for j in range(self.values.shape[1]):
            rows[f"{key}v{j}"] = self.values[:, j]


@dataclass(frozen=True)
class Encoded:
    """``n`` messages of one layout, as parts laid side by side."""

    n: int
    parts: tuple[_Part, ...]

    def lengths(self) -> np.ndarray:
        """Encoded length of each message in bytes, (n,) int64."""
        total = np.zeros(self.n, dtype=np.int64)
        fixed = 0
        for p in self.parts:
            if p.mask is None:
                fixed += p.width
            else:
                total += p.mask.sum(axis=1, dtype=np.int64)
        return total + fixed

    def matrix(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The messages as one ``(n, W)`` byte matrix and its mask (None: all bytes real)."""
        width = sum(p.width for p in self.parts)
        keys = [f"p{i}" for i in range(len(self.parts))]
        dtype = np.dtype([f for p, k in zip(self.parts, keys) for f in p.dtype_fields(k)])
        assert dtype.itemsize == width
        template = np.zeros(width, dtype=np.uint8)
        col = 0
        for p in self.parts:
            t = p.template()
            if t is not None:
                template[col : col + p.width] = t
            col += p.width
        rows = np.empty(self.n, dtype=dtype)
        data = rows.view(np.uint8).reshape(self.n, width)
        data[...] = template
        for p, k in zip(self.parts, keys):
            p.fill(rows, k)
        if not any(p.mask is not None for p in self.parts):
            return data, None
        mask = np.ones((self.n, width), dtype=bool)
        col = 0
        for p in self.parts:
            if p.mask is not None:
                mask[:, col : col + p.width] = p.mask
            col += p.width
        return data, mask

    def flat(self) -> tuple[bytes, np.ndarray]:
        """All messages back to back, and the offset of each one, (n + 1,) int64."""
        data, mask = self.matrix()
        offsets = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(self.lengths(), out=offsets[1:])
        blob = data.tobytes() if mask is None else data[mask].tobytes()
        return blob, offsets

    def messages(self) -> list[bytes]:
        """Each message as its own ``bytes`` (for tests and small counts)."""
        blob, offsets = self.flat()
        return [blob[offsets[i] : offsets[i + 1]] for i in range(self.n)]


def _varint_bytes(value: int) -> bytes:
    out = bytearray()
    while True:
        low = value & 0x7F
        value >>= 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _tag(field: int, wire: int) -> bytes:
    return _varint_bytes((field << 3) | wire)


def const(n: int, raw: bytes) -> Encoded:
    """The same bytes in every message."""
    return Encoded(n, (_Part(len(raw), data=np.frombuffer(raw, dtype=np.uint8)[None, :]),))


def concat(*parts: Encoded) -> Encoded:
    """Fields one after another."""
    n = parts[0].n
    if any(p.n != n for p in parts):
        raise ValueError("concat() of columns of different lengths")
    return Encoded(n, tuple(x for p in parts for x in p.parts))


def varint(values: np.ndarray) -> Encoded:
    """Base-128 varints of non-negative integers."""
    raw = np.asarray(values)
    if raw.size and raw.min() < 0:
        raise ValueError("varint() encodes non-negative integers only")
    v = raw.astype(np.uint64)
    n = v.shape[0]
    top = int(v.max()) if n else 0
    width = max(1, (top.bit_length() + 6) // 7)
    shifts = (np.arange(width, dtype=np.uint64) * np.uint64(7))[None, :]
    groups = (v[:, None] >> shifts) & np.uint64(0x7F)  # (n, width)
    nbytes = np.ones(n, dtype=np.int64)
    for k in range(1, width):
        nbytes += (v >> np.uint64(7 * k)) > 0
    if width == 1:
        return Encoded(n, (_Part(1, data=groups.astype(np.uint8)),))
    cols = np.arange(width)[None, :]
    cont = cols < (nbytes[:, None] - 1)
    data = (groups | (cont.astype(np.uint64) << np.uint64(7))).astype(np.uint8)
    return Encoded(n, (_Part(width, mask=cols < nbytes[:, None], data=data),))


def field_varint(field: int, values: np.ndarray) -> Encoded:
    """An integer field (uint32, uint64, int64 >= 0, enum, bool)."""
    n = np.asarray(values).shape[0]
    return concat(const(n, _tag(field, _WIRE_VARINT)), varint(values))


def _fixed_fields(first_field: int, values: np.ndarray, dtype: str, wire: int) -> Encoded:
    v = np.ascontiguousarray(values, dtype=dtype)
    if v.ndim == 1:
        v = v[:, None]
    n, k = v.shape
    tags = [(f << 3) | wire for f in range(first_field, first_field + k)]
    if max(tags) > 0x7F:
        raise ValueError("field numbers above 15 need multi-byte tags")
    part = _Part(k * (1 + v.dtype.itemsize), values=v, tags=np.array(tags, dtype=np.uint8))
    return Encoded(n, (part,))


def fields_double(first_field: int, values: np.ndarray) -> Encoded:
    """``double`` fields numbered ``first_field``, ``first_field + 1``, ... from (n, k) values."""
    return _fixed_fields(first_field, values, "<f8", _WIRE_I64)


def fields_float(first_field: int, values: np.ndarray) -> Encoded:
    """``float`` (32-bit) fields numbered from ``first_field`` from (n, k) values."""
    return _fixed_fields(first_field, values, "<f4", _WIRE_I32)


def field_string(field: int, n: int, text: str) -> Encoded:
    """A string field with the same value in every message."""
    raw = text.encode("utf-8")
    return const(n, _tag(field, _WIRE_LEN) + _varint_bytes(len(raw)) + raw)


def field_message(field: int, body: Encoded) -> Encoded:
    """An embedded message field: tag, length, body."""
    tag = const(body.n, _tag(field, _WIRE_LEN))
    if all(p.mask is None for p in body.parts):
        size = sum(p.width for p in body.parts)
        return concat(const(body.n, _tag(field, _WIRE_LEN) + _varint_bytes(size)), body)
    return concat(tag, varint(body.lengths()), body)


def field_repeated_message(field: int, bodies: list[Encoded], present: np.ndarray) -> Encoded:
    """A repeated message field: element ``j`` is in message ``i`` where ``present[i, j]``."""
    parts: list[_Part] = []
    n = present.shape[0]
    for j, body in enumerate(bodies):
        keep = present[:, j : j + 1]
        for p in field_message(field, body).parts:
            mask = np.broadcast_to(keep, (n, p.width)) if p.mask is None else (p.mask & keep)
            parts.append(_Part(p.width, mask, p.data, p.values, p.tags))
    return Encoded(n, tuple(parts))


def packed(values: np.ndarray) -> Encoded:
    """Pre-computed fixed-width bytes (n, k) taken as they are."""
    v = np.ascontiguousarray(values, dtype=np.uint8)
    return Encoded(v.shape[0], (_Part(v.shape[1], data=v),))


def from_payloads(payloads: list[bytes]) -> Encoded:
    """Messages already encoded, one ``bytes`` each."""
    n = len(payloads)
    lens = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
    width = int(lens.max()) if n else 0
    data = np.zeros((n, width), dtype=np.uint8)
    for i, p in enumerate(payloads):
        data[i, : len(p)] = np.frombuffer(p, dtype=np.uint8)
    return Encoded(n, (_Part(width, mask=np.arange(width)[None, :] < lens[:, None], data=data),))
