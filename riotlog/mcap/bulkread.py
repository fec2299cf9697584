"""Bulk reading: a log's channels as columns, the inverse of :mod:`riotlog.mcap.protobulk`.

A Python call per message costs more than anything a command does with the message, so
nothing here loops over messages in Python:

- :func:`open_bulk` reads a log's header and summary (through the ``mcap`` package: a few
  dozen records, the summary CRC checked) and keeps its chunk index.
- :meth:`BulkLog.messages` reads the chunks holding the wanted channels, decompresses each
  whole, checks its CRC, and walks its records with one compiled kernel: every Message
  record's channel, sequence, log and publish time (nanoseconds) and where its bytes are,
  as numpy columns (:class:`Messages`).
- :class:`Layout` decodes protobuf fields of every message of a channel into columns with
  one compiled kernel: fields named by their dotted path in the schema
  (``angular_velocity.x``), embedded messages descended, their presence kept.

:meth:`BulkLog.chunks` gives the chunks themselves, compressed bytes and message indexes
untouched, for writers that copy them (see :meth:`riotlog.mcap.writer.LogWriter.copy_chunk`).

A missing, corrupt or truncated file, a chunk whose CRC does not match, a record running
past its chunk or a malformed protobuf message is a :class:`~riotlog.errors.RiotlogError`
naming the file and what is wrong.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from riotlog.errors import RiotlogError
from riotlog.mcap import reader
from riotlog.mcap.crc import crc32

_OP_CHUNK = 0x06
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
DECOMPRESS_THREADS = 2


# --- records of decompressed chunks ------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _walk(buf, chunk_starts, chunk_ends, want, out_ch, out_seq, out_log, out_pub, out_rec,
          out_start, out_end, fill):  # pragma: no cover - compiled
    """Message records of the chunks ``buf[chunk_starts[k]:chunk_ends[k]]`` whose channel is
    wanted; counts only unless ``fill``. Returns the count, or -(1 + byte offset) of a record
    that runs past its chunk."""
    m = 0
    for k in range(chunk_starts.shape[0]):
        pos = chunk_starts[k]
        end = chunk_ends[k]
        while pos < end:
            if pos + 9 > end:
                return -(1 + pos)
            op = buf[pos]
            length = np.int64(0)
            for j in range(8):
                length |= np.int64(buf[pos + 1 + j]) << (8 * j)
            body = pos + 9
            if length < 0 or body + length > end:
                return -(1 + pos)
            if op == 0x05:
                if length < 22:
                    return -(1 + pos)
                ch = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
                if want[ch]:
                    if fill:
                        seq = np.int64(0)
                        for j in range(4):
                            seq |= np.int64(buf[body + 2 + j]) << (8 * j)
                        lt = np.uint64(0)
                        pt = np.uint64(0)
                        for j in range(8):
                            lt |= np.uint64(buf[body + 6 + j]) << np.uint64(8 * j)
                            pt |= np.uint64(buf[body + 14 + j]) << np.uint64(8 * j)
                        out_ch[m] = ch
                        out_seq[m] = seq
                        out_log[m] = np.int64(lt)
                        out_pub[m] = np.int64(pt)
                        out_rec[m] = pos
                        out_start[m] = body + 22
                        out_end[m] = body + length
                    m += 1
            pos = body + length
    return m


@dataclass
class Messages:
    """Message records as columns; message ``i``'s bytes are ``buf[start[i]:end[i]]`` and its
    whole record (header included) ``buf[record[i]:end[i]]``. In file order unless sorted."""

    buf: np.ndarray  # (bytes,) uint8: the decompressed chunks, back to back
    channel: np.ndarray  # (m,) int64 channel id
    sequence: np.ndarray  # (m,) int64
    log_time: np.ndarray  # (m,) int64 ns
    publish_time: np.ndarray  # (m,) int64 ns
    record: np.ndarray  # (m,) int64 start of the record in buf
    start: np.ndarray  # (m,) int64 start of the message bytes in buf
    end: np.ndarray  # (m,) int64 end of the message bytes (and of the record) in buf

    def __len__(self) -> int:
        return int(self.channel.shape[0])

    def take(self, index: np.ndarray) -> Messages:
        """The messages at ``index`` (an index array or a boolean mask), same buffer."""
        return Messages(self.buf, self.channel[index], self.sequence[index], self.log_time[index],
                        self.publish_time[index], self.record[index], self.start[index],
                        self.end[index])

    def of(self, channel_id: int) -> Messages:
        return self.take(self.channel == channel_id)

    def in_time_order(self) -> Messages:
        """Sorted by log time; messages with equal times keep their file order."""
        return self.take(np.argsort(self.log_time, kind="stable"))

    def payload(self, i: int) -> bytes:
        return self.buf[self.start[i]:self.end[i]].tobytes()

    def payloads(self) -> list[bytes]:
        """Each message's bytes (a Python object each: for small counts and tests)."""
        raw = self.buf.tobytes()
        return [raw[s:e] for s, e in zip(self.start.tolist(), self.end.tolist())]

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """The message bytes back to back (uint8) and the offset of each, (m + 1,) int64."""
        lengths = self.end - self.start
        offsets = np.zeros(len(self) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        return _gather(self.buf, self.start, self.end, offsets), offsets


@numba.njit(cache=True, nogil=True)
def _gather(buf, starts, ends, offsets):  # pragma: no cover - compiled
    out = np.empty(offsets[-1], dtype=np.uint8)
    for i in range(starts.shape[0]):
        o = offsets[i]
        for j in range(ends[i] - starts[i]):
            out[o + j] = buf[starts[i] + j]
    return out


# --- a log's chunks ------------------------------------------------------------------------------
@dataclass
class Chunk:
    """One chunk as it is in the file: its whole Chunk record and its Message Index records."""

    index: object  # mcap.records.ChunkIndex (offsets into the file it was read from)
    record: bytes  # the Chunk record, opcode and length included
    message_indexes: bytes  # the Message Index records after it, back to back
    counts: dict[int, int]  # channel id -> messages of that channel in the chunk

    @property
    def channels(self) -> set[int]:
        return set(self.counts)


@dataclass
class BulkLog:
    """A log's summary, metadata and attachments, its chunks read on demand."""

    path: Path
    profile: str
    library: str
    summary: object  # mcap.records.Summary
    metadata: list = field(default_factory=list)  # mcap.records.Metadata
    _attachments: list | None = None

    # --- the summary ---
    @property
    def channels(self) -> dict:
        return self.summary.channels

    @property
    def topics(self) -> list[str]:
        return [c.topic for c in self.summary.channels.values()]

    def channel_id(self, topic: str) -> int | None:
        return next((c.id for c in self.summary.channels.values() if c.topic == topic), None)

    def schema(self, channel_id: int):
        """The mcap Schema record of a channel, or None (a schemaless channel)."""
        c = self.summary.channels[channel_id]
        return self.summary.schemas.get(c.schema_id) if c.schema_id else None

    def metadata_dict(self, name: str) -> dict[str, str]:
        """The first metadata record called ``name``, as a dict (empty if there is none)."""
        return next((dict(m.metadata) for m in self.metadata if m.name == name), {})

    def attachments(self) -> list:
        """The attachment records (CRCs checked), read once."""
        if self._attachments is None:
            with reader.reading(self.path) as (r, _, _):
                self._attachments = list(r.iter_attachments())
        return self._attachments

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) message log time, ns; None: no messages."""
        st = self.summary.statistics
        if st is not None:
            return None if st.message_count == 0 else (st.message_start_time, st.message_end_time)
        cis = self.summary.chunk_indexes
        if not cis:
            return None
        return (min(ci.message_start_time for ci in cis), max(ci.message_end_time for ci in cis))

    # --- chunks ---
    def _indexes(self, channel_ids) -> list:
        cis = sorted(self.summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset)
        if channel_ids is None:
            return cis
        want = set(channel_ids)
        return [ci for ci in cis if want & set(ci.message_index_offsets)]

    def _read_records(self, f, ci) -> tuple[bytes, memoryview]:
        """The whole Chunk record and its data fields (compression, crc, size, bytes)."""
        f.seek(ci.chunk_start_offset)
        raw = f.read(ci.chunk_length)
        if len(raw) != ci.chunk_length or raw[:1] != bytes([_OP_CHUNK]):
            raise self._bad(ci, "no chunk record where the chunk index says")
        return raw, memoryview(raw)

    def _bad(self, ci, what: str) -> RiotlogError:
        return RiotlogError(f"{self.path}: not a valid MCAP file "
                            f"(chunk at byte {ci.chunk_start_offset}: {what})")

    def _decompress(self, ci, raw: memoryview) -> bytes:
        try:
            size = int.from_bytes(raw[25:33], "little")
            crc = int.from_bytes(raw[33:37], "little")
            n = int.from_bytes(raw[37:41], "little")
            compression = bytes(raw[41:41 + n]).decode()
            data_len = int.from_bytes(raw[41 + n:49 + n], "little")
            data = raw[49 + n:49 + n + data_len]
            if len(data) != data_len:
                raise ValueError("its data runs past the record")
            if compression == "":
                out = bytes(data)
            elif compression == "zstd":
                import zstandard

                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            else:
                raise ValueError(f"compression {compression!r} is not read here (zstd or none)")
        except RiotlogError:
            raise
        except Exception as e:  # zstandard.ZstdError, UnicodeDecodeError, ValueError
            raise self._bad(ci, " ".join(str(e).split()) or type(e).__name__) from e
        if len(out) != size:
            raise self._bad(ci, f"{len(out)} bytes decompressed, {size} expected")
        if crc != 0 and crc32(out) != crc:
            raise self._bad(ci, "CRC mismatch")
        return out

    def chunks(self) -> list[Chunk]:
        """Every chunk as it is in the file (nothing decompressed or checked here)."""
        out = []
        with self._open() as f:
            for ci in self._indexes(None):
                record, _ = self._read_records(f, ci)
                f.seek(ci.chunk_start_offset + ci.chunk_length)
                mi = f.read(ci.message_index_length)
                counts = {}
                pos = 0
                while pos < len(mi):
                    if mi[pos] != _OP_MESSAGE_INDEX or pos + 15 > len(mi):
                        raise self._bad(ci, "bad message index records after it")
                    length = int.from_bytes(mi[pos + 1:pos + 9], "little")
                    cid = int.from_bytes(mi[pos + 9:pos + 11], "little")
                    counts[cid] = counts.get(cid, 0) + int.from_bytes(
                        mi[pos + 11:pos + 15], "little") // 16
                    pos += 9 + length
                out.append(Chunk(ci, record, mi, {c: k for c, k in counts.items() if k}))
        return out

    def check_chunks(self, chunks: list[Chunk]) -> None:
        """Decompress ``chunks`` (as :meth:`chunks` gives them) and check their CRCs, keeping
        nothing: a rewrite copies chunks as they are, but never a damaged one."""
        with ThreadPoolExecutor(DECOMPRESS_THREADS) as pool:
            for _ in pool.map(lambda c: self._decompress(c.index, memoryview(c.record)), chunks):
                pass

    def _open(self):
        try:
            return open(self.path, "rb")
        except OSError as e:
            raise RiotlogError(f"{self.path}: cannot read it ({e.strerror or e})") from e

    def messages(self, channel_ids=None, chunk_indexes=None) -> Messages:
        """The messages of ``channel_ids`` (every channel if None), in file order; every chunk
        read is decompressed whole and CRC-checked. ``chunk_indexes``: only these chunks."""
        cis = self._indexes(channel_ids)
        if chunk_indexes is not None:
            starts = {ci.chunk_start_offset for ci in chunk_indexes}
            cis = [ci for ci in cis if ci.chunk_start_offset in starts]
        with self._open() as f:
            raws = [self._read_records(f, ci)[1] for ci in cis]
        with ThreadPoolExecutor(DECOMPRESS_THREADS) as pool:  # zstd and crc32 drop the GIL
            parts = list(pool.map(self._decompress, cis, raws))
        sizes = np.array([len(p) for p in parts], dtype=np.int64)
        ends = np.cumsum(sizes)
        starts = ends - sizes
        buf = np.frombuffer(b"".join(parts), dtype=np.uint8) if parts else np.zeros(0, np.uint8)
        want = np.zeros(1 << 16, dtype=np.bool_)
        if channel_ids is None:
            want[:] = True
        else:
            want[np.asarray(list(channel_ids), dtype=np.int64)] = True
        empty = np.zeros(0, dtype=np.int64)
        count = _walk(buf, starts, ends, want, empty, empty, empty, empty, empty, empty, empty,
                      False)
        if count < 0:
            k = int(np.searchsorted(ends, -count - 1, "right"))
            raise self._bad(cis[k], "a record runs past the chunk")
        cols = [np.empty(count, dtype=np.int64) for _ in range(7)]
        _walk(buf, starts, ends, want, *cols, True)
        return Messages(buf, *cols)

    def topic(self, topic: str) -> tuple[Messages, object] | None:
        """One channel's messages in file order and its schema; None: no such channel."""
        return self.topics_messages([topic]).get(topic)

    def topics_messages(self, topics: list[str]) -> dict[str, tuple[Messages, object]]:
        """Several channels' messages (each in file order) and schemas, their chunks read
        once; topics the log lacks are left out."""
        ids = {t: self.channel_id(t) for t in topics}
        ids = {t: cid for t, cid in ids.items() if cid is not None}
        if not ids:
            return {}
        msgs = self.messages(sorted(set(ids.values())))
        if len(ids) == 1:
            ((t, cid),) = ids.items()
            return {t: (msgs, self.schema(cid))}
        return {t: (msgs.of(cid), self.schema(cid)) for t, cid in ids.items()}


def open_bulk(path: Path) -> BulkLog:
    """A log's header, summary and metadata records (summary CRC checked)."""
    path = Path(path)
    with reader.reading(path) as (r, header, summary):
        metadata = list(r.iter_metadata())
    return BulkLog(path, header.profile, header.library, summary, metadata)


# --- protobuf fields as columns ------------------------------------------------------------------
K_SKIP, K_MESSAGE, K_F32, K_F64, K_VARINT, K_ZIGZAG, K_FIXED64, K_FIXED32, K_SFIXED32 = range(9)
_WIRE_OF = {K_MESSAGE: 2, K_F32: 5, K_F64: 1, K_VARINT: 0, K_ZIGZAG: 0, K_FIXED64: 1,
            K_FIXED32: 5, K_SFIXED32: 5}


@numba.njit(cache=True, nogil=True)
def _decode(buf, starts, ends, kind, target, node_column, out_f, out_i, present
            ):  # pragma: no cover - compiled
    """Decode every message ``buf[starts[r]:ends[r]]``; returns -1, or the row of a malformed
    message."""
    n_fields = kind.shape[1]
    stack_end = np.zeros(32, dtype=np.int64)
    stack_node = np.zeros(32, dtype=np.int64)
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
            # the tag
            tag = np.uint64(0)
            shift = 0
            while True:
                if pos >= end or shift > 63:
                    return r
                b = buf[pos]
                pos += 1
                tag |= np.uint64(b & 0x7F) << np.uint64(shift)
                shift += 7
                if b < 0x80:
                    break
            fno = np.int64(tag >> np.uint64(3))
            wire = np.int64(tag & np.uint64(7))
            k = kind[node, fno] if fno < n_fields else 0
            if k != 0 and _wire(k) != wire:
                k = 0  # another wire type than the schema's: an unknown field, as protobuf does
            if wire == 0:
                v = np.uint64(0)
                shift = 0
                while True:
                    if pos >= end or shift > 63:
                        return r
                    b = buf[pos]
                    pos += 1
                    v |= np.uint64(b & 0x7F) << np.uint64(shift)
                    shift += 7
                    if b < 0x80:
                        break
                if k == 4:
                    out_i[r, target[node, fno]] = np.int64(v)
                elif k == 5:
                    out_i[r, target[node, fno]] = (np.int64(v >> np.uint64(1))
                                                   ^ -np.int64(v & np.uint64(1)))
            elif wire == 1:
                if pos + 8 > end:
                    return r
                v = np.uint64(0)
                for j in range(8):
                    v |= np.uint64(buf[pos + j]) << np.uint64(8 * j)
                pos += 8
                if k == 3:
                    u8[0] = v
                    out_f[r, target[node, fno]] = f8[0]
                elif k == 6:
                    out_i[r, target[node, fno]] = np.int64(v)
            elif wire == 5:
                if pos + 4 > end:
                    return r
                v4 = np.uint32(0)
                for j in range(4):
                    v4 |= np.uint32(buf[pos + j]) << np.uint32(8 * j)
                pos += 4
                u4[0] = v4
                if k == 2:
                    out_f[r, target[node, fno]] = f4[0]
                elif k == 7:
                    out_i[r, target[node, fno]] = np.int64(v4)
                elif k == 8:
                    out_i[r, target[node, fno]] = np.int64(i4[0])
            elif wire == 2:
                length = np.int64(0)
                shift = 0
                while True:
                    if pos >= end or shift > 63:
                        return r
                    b = buf[pos]
                    pos += 1
                    length |= np.int64(b & 0x7F) << shift
                    shift += 7
                    if b < 0x80:
                        break
                if length < 0 or pos + length > end:
                    return r
                if k == 1:
                    if depth >= 32:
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
                return r  # groups (3, 4) and wire types 6, 7 are not proto3
    return -1


@numba.njit(cache=True, inline="always")
def _wire(k):  # pragma: no cover - compiled
    if k == 1:
        return 2
    if k == 2 or k == 7 or k == 8:
        return 5
    if k == 3 or k == 6:
        return 1
    return 0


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
                               "is not valid protobuf (it runs past its end)")
        out: dict[str, np.ndarray] = {}
        for name, j in self._float.items():
            out[name] = out_f[:, j]
        for name, j in self._int.items():
            out[name] = out_i[:, j]
        for name in self.messages:
            out[name] = present[:, self._node_ids[tuple(name.split("."))]]
        return out
