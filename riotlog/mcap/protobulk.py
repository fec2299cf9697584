"""Bulk protobuf encoding: a whole column of messages in one compiled pass.

Logs hold millions of small messages of a fixed layout (an IMU sample, a pose), and a
Python call per message costs more than everything else ingest does. Here a message
layout is described once, in Python, as a short program of byte-writing operations over
value columns (a float column, an integer column, a constant tag...); one numba kernel
runs that program for every row and writes the messages back to back. The same programs
write MCAP message records around the messages (see riotlog.mcap.writer).

Every field is written, zeros included: valid proto3 (a parser reads an explicit default
like any other value) that decodes to the same messages as any other encoder's bytes.
Varints are canonical (minimal length), embedded-message lengths included: a length
whose size is only known once the message is written gets one byte first, and the message
moves up by the bytes its length turns out to need.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from riotlog.mcap.protowire import MAX_NESTING, WIRE_I32, WIRE_I64, WIRE_LEN, WIRE_VARINT
# the MCAP format's own constants, which never change: the kernel compiles them in
from riotlog.mcap.records import MESSAGE_HEADER_BYTES, OPCODE_MESSAGE, RECORD_PREFIX_BYTES

# operations: (code, a, b)
OP_CONST = 0  #: copy consts[a : a + b]
OP_F32 = 1  #: tag byte b, then float column a as little-endian float32
OP_F64 = 2  #: tag byte b, then float column a as little-endian float64
OP_VARINT = 3  #: integer column a (>= 0) as a varint
OP_BEGIN_LEN = 4  #: reserve a byte for the length of an embedded message
OP_END_LEN = 5  #: write that length as a varint (moving the message up if it needs more bytes)
OP_SKIP_UNLESS = 6  #: skip the next b operations where integer column a is 0
OP_BYTES = 7  #: copy blob[icol a : icol a + icol b] (pre-encoded payloads)
OP_RECORD_BEGIN = 8  #: an MCAP Message record header; a = record index, b = first of 4 int cols
OP_RECORD_END = 9  #: patch the record length; a = record index
OP_U8 = 10  #: the low byte of integer column a
OP_U64 = 11  #: integer column a as little-endian uint64

_MAX_VARINT_BYTES = 10

_FLOAT_OPS = (OP_F32, OP_F64)
_INT_OPS = (OP_VARINT, OP_SKIP_UNLESS, OP_U8, OP_U64)
_MAX_BYTES = {OP_F32: 5, OP_F64: 9, OP_VARINT: _MAX_VARINT_BYTES, OP_BEGIN_LEN: _MAX_VARINT_BYTES,
              OP_END_LEN: 0,
              OP_SKIP_UNLESS: 0, OP_RECORD_BEGIN: MESSAGE_HEADER_BYTES, OP_RECORD_END: 0,
              OP_U8: 1, OP_U64: 8}


@dataclass
class Encoded:
    """``n`` messages described as a program over value columns; nothing is encoded yet."""

    n: int
    ops: list[tuple[int, int, int]] = field(default_factory=list)
    consts: bytes = b""
    fcols: list[np.ndarray] = field(default_factory=list)
    icols: list[np.ndarray] = field(default_factory=list)
    blob: np.ndarray | None = None  # for OP_BYTES
    n_records: int = 0

    def run(self) -> tuple[memoryview, np.ndarray, np.ndarray]:
        """Encode: all bytes, the start of each row (n + 1,), and of each record (n, R, 2)."""
        _check_nesting(self.ops)
        ops = np.array(_merge_consts(self.ops), dtype=np.int64).reshape(-1, 3)
        consts = np.frombuffer(self.consts, dtype=np.uint8) if self.consts else np.zeros(1, np.uint8)
        # float columns go in as the bit patterns the kernel writes out; (columns, n): each
        # column is one contiguous row, filled in one pass (the kernel reads across them)
        fbits = np.empty((len(self.fcols), self.n), dtype=np.uint64)
        for code, a, _ in self.ops:
            if code == OP_F32:
                fbits[a] = np.asarray(self.fcols[a], dtype="<f4").view("<u4")
            elif code == OP_F64:
                fbits[a] = np.asarray(self.fcols[a], dtype="<f8").view("<u8")
        icols = np.empty((len(self.icols), self.n), dtype=np.int64)
        for j, c in enumerate(self.icols):
            icols[j] = c
        for code, a, _ in self.ops:
            if code == OP_VARINT and self.n and icols[a].min() < 0:
                raise ValueError("varints of negative integers are not written here")
        blob = self.blob if self.blob is not None else np.zeros(1, np.uint8)
        per_row = self._max_row_bytes(icols)
        out = np.empty(max(1, per_row), dtype=np.uint8)
        rows = np.zeros(self.n + 1, dtype=np.int64)
        records = np.zeros((self.n, max(1, self.n_records), 2), dtype=np.int64)
        used = _encode(ops, consts, fbits, icols, blob, out, rows, records, MAX_NESTING)
        if used < 0:
            raise ValueError("unbalanced embedded-message lengths in an encoding program")
        return memoryview(out)[:used], rows, records[:, : self.n_records]

    def rows(self, start: int, stop: int) -> Encoded:
        """Messages ``start`` to ``stop`` (exclusive) of these: the same program over a slice
        of every value column (views, nothing copied), to encode a part on its own."""
        return Encoded(stop - start, self.ops, self.consts,
                       [c[start:stop] for c in self.fcols], [c[start:stop] for c in self.icols],
                       self.blob, self.n_records)

    def _max_row_bytes(self, icols: np.ndarray) -> int:
        fixed = sum(b if c == OP_CONST else _MAX_BYTES.get(c, 0) for c, _, b in self.ops)
        total = fixed * self.n
        for c, a, b in self.ops:
            if c == OP_BYTES:
                total += int(icols[b].sum())
        return total

    def messages(self) -> list[bytes]:
        """Each message as its own ``bytes`` (for tests and small counts)."""
        data, rows, _ = self.run()
        return [bytes(data[rows[i] : rows[i + 1]]) for i in range(self.n)]


@numba.njit(cache=True, nogil=True)
def _encode(ops, consts, fbits, icols, blob, out, rows, records, max_nesting
            ):  # pragma: no cover - compiled
    # max_nesting comes in as an argument: numba's cache would keep another module's
    # constant as it was when the kernel was compiled
    pos = 0
    stack = np.zeros(max_nesting, dtype=np.int64)
    u8 = np.zeros(1, dtype=np.uint64)
    u8b = u8.view(np.uint8)
    n = rows.shape[0] - 1
    k = ops.shape[0]
    for r in range(n):
        rows[r] = pos
        depth = 0
        i = 0
        while i < k:
            code = ops[i, 0]
            a = ops[i, 1]
            b = ops[i, 2]
            if code == OP_CONST:
                for j in range(b):
                    out[pos + j] = consts[a + j]
                pos += b
            elif code == OP_F32:
                v = fbits[a, r]
                out[pos] = np.uint8(b)
                out[pos + 1] = np.uint8(v & 0xFF)
                out[pos + 2] = np.uint8((v >> 8) & 0xFF)
                out[pos + 3] = np.uint8((v >> 16) & 0xFF)
                out[pos + 4] = np.uint8((v >> 24) & 0xFF)
                pos += 5
            elif code == OP_F64:
                v = fbits[a, r]
                out[pos] = np.uint8(b)
                for j in range(8):
                    out[pos + 1 + j] = np.uint8((v >> (8 * j)) & 0xFF)
                pos += 9
            elif code == OP_VARINT:
                v = np.uint64(icols[a, r])
                while v >= 0x80:
                    out[pos] = np.uint8((v & np.uint64(0x7F)) | np.uint64(0x80))
                    v >>= np.uint64(7)
                    pos += 1
                out[pos] = np.uint8(v)
                pos += 1
            elif code == OP_BEGIN_LEN:
                stack[depth] = pos
                depth += 1
                pos += 1
            elif code == OP_END_LEN:
                depth -= 1
                start = stack[depth]
                length = pos - start - 1
                extra = 0  # bytes the varint needs beyond the one reserved
                v = length >> 7
                while v > 0:
                    extra += 1
                    v >>= 7
                if extra:  # move the message up, last byte first (the ranges overlap)
                    for j in range(pos - 1, start, -1):
                        out[j + extra] = out[j]
                    pos += extra
                v = length
                for j in range(extra):
                    out[start + j] = np.uint8((v & 0x7F) | 0x80)
                    v >>= 7
                out[start + extra] = np.uint8(v)
            elif code == OP_SKIP_UNLESS:
                if icols[a, r] == 0:
                    i += b
            elif code == OP_BYTES:
                o = icols[a, r]
                m = icols[b, r]
                for j in range(m):
                    out[pos + j] = blob[o + j]
                pos += m
            elif code == OP_RECORD_BEGIN:  # opcode, length, channel, seq, log, pub
                records[r, a, 0] = pos
                out[pos] = OPCODE_MESSAGE
                pos += RECORD_PREFIX_BYTES  # the length is patched by OP_RECORD_END
                ch = icols[b, r]
                out[pos] = np.uint8(ch & 0xFF)
                out[pos + 1] = np.uint8((ch >> 8) & 0xFF)
                seq = icols[b + 1, r]
                for j in range(4):
                    out[pos + 2 + j] = np.uint8((seq >> (8 * j)) & 0xFF)
                pos += 6
                for c in range(2):
                    u8[0] = np.uint64(icols[b + 2 + c, r])
                    for j in range(8):
                        out[pos + j] = u8b[j]
                    pos += 8
            elif code == OP_RECORD_END:
                start = records[r, a, 0]
                records[r, a, 1] = pos
                u8[0] = np.uint64(pos - start - RECORD_PREFIX_BYTES)
                for j in range(8):
                    out[start + 1 + j] = u8b[j]
            elif code == OP_U8:
                out[pos] = np.uint8(icols[a, r] & 0xFF)
                pos += 1
            elif code == OP_U64:
                u8[0] = np.uint64(icols[a, r])
                for j in range(8):
                    out[pos + j] = u8b[j]
                pos += 8
            i += 1
        if depth != 0:
            return -1
    rows[n] = pos
    return pos


@numba.njit(cache=True, nogil=True)
def gather(src, src_start, length, out_start, out):  # pragma: no cover - compiled
    """Copy ``src[src_start[i] : src_start[i] + length[i]]`` to ``out`` at ``out_start[i]``
    for every i (uint8 arrays; int64 positions): records into a chunk, without the GIL."""
    for i in range(src_start.shape[0]):
        s = src_start[i]
        o = out_start[i]
        out[o:o + length[i]] = src[s:s + length[i]]


def warm_up() -> None:
    """Load the compiled kernels (from numba's cache, or compile them): a first encode
    pays for it, a fraction of a second; a writer may call this on a thread of its own
    first, while it reads its inputs."""
    field_varint(1, np.zeros(1, dtype=np.int64)).run()
    one = np.zeros(1, dtype=np.int64)
    gather(np.zeros(1, np.uint8), one, one, one, np.zeros(1, np.uint8))


def _check_nesting(ops: list[tuple[int, int, int]]) -> None:
    """Refuse, before encoding, a program whose embedded-message lengths do not pair up or
    nest deeper than :data:`MAX_NESTING`."""
    depth = 0
    for code, _, _ in ops:
        if code == OP_BEGIN_LEN:
            depth += 1
            if depth > MAX_NESTING:
                raise ValueError(f"embedded messages nested deeper than {MAX_NESTING} levels "
                                 "are not encoded here")
        elif code == OP_END_LEN:
            depth -= 1
            if depth < 0:
                raise ValueError("unbalanced embedded-message lengths in an encoding program")
    if depth:
        raise ValueError("unbalanced embedded-message lengths in an encoding program")


def _merge_consts(ops: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    """Join neighbouring copies of adjacent constants (not across an OP_SKIP_UNLESS range)."""
    guard_end: list[int] = []  # original index where each open guard's range ends
    merged: list[tuple[int, int, int]] = []
    new_index: list[int] = []
    last_scope: tuple[int, ...] | None = None
    for i, (code, a, b) in enumerate(ops):
        while guard_end and i >= guard_end[-1]:
            guard_end.pop()
        scope = tuple(guard_end)
        prev = merged[-1] if merged else None
        if (code == OP_CONST and prev is not None and prev[0] == OP_CONST
                and prev[1] + prev[2] == a and scope == last_scope):
            merged[-1] = (OP_CONST, prev[1], prev[2] + b)
        else:
            merged.append((code, a, b))
        new_index.append(len(merged) - 1)
        last_scope = scope
        if code == OP_SKIP_UNLESS:
            guard_end.append(i + 1 + b)
    new_index.append(len(merged))
    out = []
    for j, (code, a, b) in enumerate(merged):
        if code == OP_SKIP_UNLESS:
            i = new_index.index(j)
            b = new_index[i + 1 + b] - (j + 1)
        out.append((code, a, b))
    return out


# --- building programs ------------------------------------------------------------------------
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


def _tag(field_no: int, wire: int) -> bytes:
    return _varint_bytes((field_no << 3) | wire)


def const(n: int, raw: bytes) -> Encoded:
    """The same bytes in every message."""
    return Encoded(n, [(OP_CONST, 0, len(raw))], consts=raw)


def concat(*parts: Encoded) -> Encoded:
    """Fields one after another."""
    n = parts[0].n
    if any(p.n != n for p in parts):
        raise ValueError("concat() of columns of different lengths")
    out = Encoded(n)
    consts = bytearray()
    blobs: list[np.ndarray] = []
    blob_size = 0
    for p in parts:
        c0, f0, i0, r0 = len(consts), len(out.fcols), len(out.icols), out.n_records
        for code, a, b in p.ops:
            if code == OP_CONST:
                a += c0
            elif code in _FLOAT_OPS:
                a += f0
            elif code in _INT_OPS:
                a += i0
            elif code == OP_BYTES:
                a, b = a + i0, b + i0
            elif code == OP_RECORD_BEGIN:
                a, b = a + r0, b + i0
            elif code == OP_RECORD_END:
                a += r0
            out.ops.append((code, a, b))
        consts += p.consts
        out.fcols += p.fcols
        if p.blob is not None:
            # offsets into this part's blob move by the size of the blobs before it
            offsets = [k for code, k, _ in p.ops if code == OP_BYTES]
            icols = list(p.icols)
            for k in set(offsets):
                icols[k] = icols[k] + blob_size
            out.icols += icols
            blobs.append(p.blob)
            blob_size += p.blob.size
        else:
            out.icols += p.icols
        out.n_records += p.n_records
    out.consts = bytes(consts)
    out.blob = np.concatenate(blobs) if blobs else None
    return out


def varint(values: np.ndarray) -> Encoded:
    """Base-128 varints of non-negative integers."""
    v = np.asarray(values)
    return Encoded(v.shape[0], [(OP_VARINT, 0, 0)], icols=[v])


def field_varint(field_no: int, values: np.ndarray) -> Encoded:
    """An integer field (uint32, uint64, int64 >= 0, enum, bool)."""
    n = np.asarray(values).shape[0]
    return concat(const(n, _tag(field_no, WIRE_VARINT)), varint(values))


def _fixed_fields(first_field: int, values: np.ndarray, op: int, wire: int) -> Encoded:
    v = np.asarray(values)
    if v.ndim == 1:
        v = v[:, None]
    n, k = v.shape
    tags = [(first_field + j) << 3 | wire for j in range(k)]
    if max(tags) > 0x7F:
        raise ValueError("fixed-size fields are numbered 1-15 here (one-byte tags)")
    return Encoded(n, [(op, j, tag) for j, tag in enumerate(tags)], fcols=[v[:, j] for j in range(k)])


def fields_double(first_field: int, values: np.ndarray) -> Encoded:
    """``double`` fields numbered ``first_field``, ``first_field + 1``, ... from (n, k) values."""
    return _fixed_fields(first_field, values, OP_F64, WIRE_I64)


def fields_float(first_field: int, values: np.ndarray) -> Encoded:
    """``float`` (32-bit) fields numbered from ``first_field`` from (n, k) values."""
    return _fixed_fields(first_field, values, OP_F32, WIRE_I32)


def field_string(field_no: int, n: int, text: str) -> Encoded:
    """A string field with the same value in every message."""
    raw = text.encode("utf-8")
    return const(n, _tag(field_no, WIRE_LEN) + _varint_bytes(len(raw)) + raw)


def field_message(field_no: int, body: Encoded) -> Encoded:
    """An embedded message field: tag, length (a varint of any size), body."""
    n = body.n
    if all(code in (OP_CONST, OP_F32, OP_F64) for code, _, _ in body.ops):
        size = sum(b if code == OP_CONST else _MAX_BYTES[code] for code, _, b in body.ops)
        return concat(const(n, _tag(field_no, WIRE_LEN) + _varint_bytes(size)), body)
    return concat(const(n, _tag(field_no, WIRE_LEN)), Encoded(n, [(OP_BEGIN_LEN, 0, 0)]), body,
                  Encoded(n, [(OP_END_LEN, 0, 0)]))


def optional(present: np.ndarray, body: Encoded) -> Encoded:
    """``body`` only in the messages where ``present`` is true (a repeated field's element)."""
    n = body.n
    guard = Encoded(n, [(OP_SKIP_UNLESS, 0, len(body.ops))], icols=[np.asarray(present)])
    return concat(guard, body)


def from_payloads(payloads: list[bytes]) -> Encoded:
    """Messages already encoded, one ``bytes`` each."""
    n = len(payloads)
    lens = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
    offsets = np.cumsum(lens) - lens
    blob = np.frombuffer(b"".join(payloads), dtype=np.uint8) if n else np.zeros(0, np.uint8)
    return Encoded(n, [(OP_BYTES, 0, 1)], icols=[offsets, lens], blob=blob)


def record(channel_id: int, sequence: np.ndarray, log_time: np.ndarray,
           publish_time: np.ndarray, message: Encoded) -> Encoded:
    """An MCAP Message record around each message: header, then the message's bytes."""
    n = message.n
    begin = Encoded(n, [(OP_RECORD_BEGIN, 0, 0)], n_records=1,
                    icols=[np.full(n, channel_id, dtype=np.int64), np.asarray(sequence),
                           np.asarray(log_time), np.asarray(publish_time)])
    rec = concat(begin, message)
    rec.ops.append((OP_RECORD_END, 0, 0))  # record 0 of this part, like its OP_RECORD_BEGIN
    return rec
