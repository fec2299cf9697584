"""MCAP records as bytes: the opcodes and layouts riotlog's compiled code reads and writes,
and the walk of a chunk's records into columns.

The ``mcap`` package's record types are for the few records of a summary; here are the ones
a log holds millions of (Message records) or that are read once a chunk (the Chunk record's
fields, its Message Index records), as byte layouts:

- every record: opcode (uint8), body length (uint64), body;
- a Message record's body: channel id (uint16), sequence (uint32), log time and publish time
  (uint64 ns), then the message's bytes.

Integers are little-endian. The opcodes are plain ints, so that numba compiles them into its
kernels as constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from mcap.opcode import Opcode

OPCODE_MESSAGE = int(Opcode.MESSAGE)
OPCODE_CHUNK = int(Opcode.CHUNK)
OPCODE_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
RECORD_PREFIX_BYTES = 9  #: opcode (uint8) and body length (uint64), before every record's body
#: a Message record's body before the message: channel, sequence, log time, publish time
MESSAGE_FIELDS_BYTES = 2 + 4 + 8 + 8
#: a Message record's header: everything before the message's bytes
MESSAGE_HEADER_BYTES = RECORD_PREFIX_BYTES + MESSAGE_FIELDS_BYTES
_INDEX_PREFIX_BYTES = RECORD_PREFIX_BYTES + 2 + 4  #: channel id (uint16), entries' bytes (uint32)
_INDEX_ENTRY_BYTES = 16  #: log time, offset (uint64 each)


class RecordOverrun(ValueError):
    """A record runs past the end of its chunk; ``at``: its offset in the buffer walked."""

    def __init__(self, at: int) -> None:
        super().__init__(f"a record at byte {at} runs past its chunk")
        self.at = at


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


def messages(buf: np.ndarray, chunk_starts: np.ndarray, chunk_ends: np.ndarray,
             want: np.ndarray) -> Messages:
    """The Message records of the chunks' records ``buf[chunk_starts[k]:chunk_ends[k]]``
    (decompressed, back to back) whose channel id ``c`` has ``want[c]`` (a (65536,) bool
    array), in buffer order; other records are stepped over. :class:`RecordOverrun` where
    a record runs past its chunk."""
    empty = np.zeros(0, dtype=np.int64)
    count = _walk(buf, chunk_starts, chunk_ends, want, empty, empty, empty, empty, empty, empty,
                  empty, False)
    if count < 0:
        raise RecordOverrun(-count - 1)
    cols = [np.empty(count, dtype=np.int64) for _ in range(7)]
    _walk(buf, chunk_starts, chunk_ends, want, *cols, True)
    return Messages(buf, *cols)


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
            if pos + RECORD_PREFIX_BYTES > end:
                return -(1 + pos)
            op = buf[pos]
            length = np.int64(0)
            for j in range(8):
                length |= np.int64(buf[pos + 1 + j]) << (8 * j)
            body = pos + RECORD_PREFIX_BYTES
            if length < 0 or body + length > end:
                return -(1 + pos)
            if op == OPCODE_MESSAGE:
                if length < MESSAGE_FIELDS_BYTES:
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
                        out_start[m] = body + MESSAGE_FIELDS_BYTES
                        out_end[m] = body + length
                    m += 1
            pos = body + length
    return m


@numba.njit(cache=True, nogil=True)
def _gather(buf, starts, ends, offsets):  # pragma: no cover - compiled
    out = np.empty(offsets[-1], dtype=np.uint8)
    for i in range(starts.shape[0]):
        o = offsets[i]
        for j in range(ends[i] - starts[i]):
            out[o + j] = buf[starts[i] + j]
    return out


@dataclass(frozen=True)
class ChunkFields:
    """A Chunk record's fields after its message times: what decompressing it needs."""

    uncompressed_size: int
    uncompressed_crc: int  #: 0: not computed
    compression: str  #: "" (none) or a compression's name ("zstd", ...)
    data: memoryview  #: the compressed records


def chunk_fields(record: memoryview) -> ChunkFields:
    """The fields of a whole Chunk record (opcode and length included): ValueError where
    they run past it. Its body: message start and end time (uint64 each), uncompressed size
    (uint64), uncompressed CRC (uint32), compression (uint32 length, UTF-8), records (uint64
    length, bytes)."""
    at = RECORD_PREFIX_BYTES + 8 + 8
    size = int.from_bytes(record[at:at + 8], "little")
    crc = int.from_bytes(record[at + 8:at + 12], "little")
    n = int.from_bytes(record[at + 12:at + 16], "little")
    at += 16
    compression = bytes(record[at:at + n]).decode()
    data_len = int.from_bytes(record[at + n:at + n + 8], "little")
    data = record[at + n + 8:at + n + 8 + data_len]
    if len(data) != data_len:
        raise ValueError("its data runs past the record")
    return ChunkFields(size, crc, compression, data)


def message_index_counts(raw: bytes) -> dict[int, int]:
    """Channel id -> messages listed, of Message Index records back to back (channels listed
    with no message left out): ValueError where they are not such records."""
    counts: dict[int, int] = {}
    pos = 0
    while pos < len(raw):
        if raw[pos] != OPCODE_MESSAGE_INDEX or pos + _INDEX_PREFIX_BYTES > len(raw):
            raise ValueError("bad message index records after it")
        length = int.from_bytes(raw[pos + 1:pos + RECORD_PREFIX_BYTES], "little")
        cid = int.from_bytes(raw[pos + RECORD_PREFIX_BYTES:pos + RECORD_PREFIX_BYTES + 2],
                             "little")
        entries = int.from_bytes(raw[pos + RECORD_PREFIX_BYTES + 2:pos + _INDEX_PREFIX_BYTES],
                                 "little")
        counts[cid] = counts.get(cid, 0) + entries // _INDEX_ENTRY_BYTES
        pos += RECORD_PREFIX_BYTES + length
    return {c: k for c, k in counts.items() if k}
