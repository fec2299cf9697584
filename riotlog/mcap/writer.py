"""An MCAP writer for whole columns of messages at once, written atomically.

The ``mcap`` package writes one message per Python call; at 100 Hz and several channels
that call dominates ingest. This writer takes messages in bulk (a channel's messages as
one :class:`~riotlog.mcap.protobulk.Encoded`, or several channels with one message each per
row), builds the message records with the compiled encoder (a long call in two parts on
two threads), interleaves them in log-time order, and cuts zstd chunks with their message
indexes, each chunk gathered, checksummed and compressed on one of two threads. The other
records (header, schemas, channels, metadata, summary, footer) are the ``mcap`` package's
own record types; attachments are laid out as it lays them out, their data written as it
is rather than copied into a record first. CRCs of chunks, attachments and the summary are written; the data section's
CRC is left 0 ("not computed"), as the mcap package's writer does by default: every byte of
content is already under a chunk or attachment CRC.

The file appears at its path only when :meth:`LogWriter.close` succeeds: until then it is
a hidden temporary file in the same folder, removed if anything fails.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding

from riotlog.mcap import protobulk as pb
from riotlog.mcap.crc import crc32
from riotlog.atomic import AtomicFile
from riotlog.schemas.channels import ChannelSchema

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1 << 20  #: uncompressed bytes per chunk, as foxglove-sdk and mcap default to
#: zstd's fast mode: against level 1 on riotlog's channels, chunks 8% larger, compressed 26%
#: and decompressed 90% faster (readers decompress every chunk they need)
ZSTD_LEVEL = -1
COMPRESS_THREADS = 2
ENCODE_THREADS = 2  #: a long call to add_rows is encoded in this many parts at once
ENCODE_PART_MIN_ROWS = 10_000  #: rows of a part, at least (a thread costs more than fewer)

_INDEX_ENTRY = np.dtype([("log", "<u8"), ("offset", "<u8")])


@dataclass
class _Block:
    """Message records back to back, in log-time order, and where each one is."""

    blob: memoryview
    time: np.ndarray  # (m,) int64 log time of each message
    channel: np.ndarray  # (m,) uint16
    offset: np.ndarray  # (m,) int64 start of each record in blob
    length: np.ndarray  # (m,) int64 record length in bytes (header included)


@dataclass
class _Stats:
    count: dict[int, int] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None


def _record(record) -> bytes:
    b = RecordBuilder()
    record.write(b)
    return bytes(b.end())


class LogWriter:
    """Writes one MCAP file; use as a context manager or call :meth:`close`.

    Messages given to one writer must not go back in time within a channel; messages of
    different calls are merged by log time when the file is closed.
    """

    def __init__(self, path: Path, *, library: str, profile: str = "", overwrite: bool = False,
                 chunk_size: int = CHUNK_SIZE) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            from riotlog.errors import RiotlogError

            raise RiotlogError(f"{self.path} exists already, not overwriting")
        self._library = library
        self._profile = profile
        self._chunk_size = chunk_size
        self._schemas: dict[int, Schema] = {}
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}
        self._channels: dict[int, Channel] = {}
        self._blocks: list[_Block] = []
        self._sequence: dict[int, int] = {}
        self._metadata: list[Metadata] = []
        self._attachments: list[Attachment] = []
        self._copied: list = []  # bulkread.Chunk, written as they are
        self._closed = False

    # --- declaring -----------------------------------------------------------------------
    def add_schema(self, schema: ChannelSchema, schema_id: int | None = None) -> int:
        """Declare a schema once; ``schema_id`` keeps the id of a schema being copied."""
        key = (schema.name, schema.encoding, bytes(schema.data))
        if key not in self._schema_ids:
            sid = schema_id if schema_id is not None else max(self._schemas, default=0) + 1
            if sid in self._schemas:
                raise ValueError(f"schema id {sid} declared twice")
            self._schemas[sid] = Schema(id=sid, name=schema.name, encoding=schema.encoding,
                                        data=bytes(schema.data))
            self._schema_ids[key] = sid
        return self._schema_ids[key]

    def add_channel(self, topic: str, schema: ChannelSchema | None,
                    message_encoding: str = MessageEncoding.Protobuf,
                    metadata: dict[str, str] | None = None, channel_id: int | None = None,
                    schema_id: int | None = None) -> int:
        """Declare a channel; ``channel_id`` and ``schema_id`` keep the ids of a copy."""
        if any(c.topic == topic for c in self._channels.values()):
            raise ValueError(f"channel {topic} declared twice")
        cid = channel_id if channel_id is not None else max(self._channels, default=0) + 1
        if cid in self._channels:
            raise ValueError(f"channel id {cid} declared twice")
        sid = self.add_schema(schema, schema_id) if schema is not None else 0
        self._channels[cid] = Channel(id=cid, schema_id=sid, topic=topic,
                                      message_encoding=message_encoding, metadata=metadata or {})
        self._sequence[cid] = 0
        return cid

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        self._metadata.append(Metadata(name=name, metadata=dict(values)))

    def add_attachment(self, name: str, media_type: str, data: bytes, *, log_time: int = 0,
                       create_time: int = 0) -> None:
        self._attachments.append(Attachment(log_time=log_time, create_time=create_time,
                                            name=name, media_type=media_type, data=bytes(data)))

    # --- messages ------------------------------------------------------------------------
    def add_rows(self, log_time: np.ndarray, channels: list[tuple],
                 publish_time: np.ndarray | None = None, sequence: np.ndarray | None = None) -> None:
        """Row i holds one message of each channel, all at ``log_time[i]`` (ns).

        ``channels`` holds ``(channel_id, Encoded)`` pairs, or ``(channel_id, Encoded,
        present)`` for a channel with a message only in the rows where ``present`` (n,) is
        true. Sequence numbers count up per channel unless ``sequence`` gives them.
        """
        t = np.ascontiguousarray(log_time, dtype=np.int64)
        n = t.shape[0]
        if n == 0:
            return
        if np.any(np.diff(t) < 0):
            raise ValueError("log times of one call must not decrease")
        pub = t if publish_time is None else np.ascontiguousarray(publish_time, dtype=np.int64)
        parts = []
        masks = []
        for cid, enc, *rest in channels:
            if enc.n != n:
                raise ValueError(f"channel {cid}: {enc.n} messages for {n} rows")
            present = np.ones(n, dtype=bool) if not rest else np.asarray(rest[0], dtype=bool)
            count = int(present.sum())
            seq0 = self._sequence[cid]
            if sequence is None:
                seq = np.zeros(n, dtype=np.int64)
                seq[present] = np.arange(seq0, seq0 + count, dtype=np.int64)
            else:
                seq = np.asarray(sequence, dtype=np.int64)
            self._sequence[cid] = max(seq0, int(seq[present].max()) + 1 if count else seq0)
            rec = pb.record(cid, seq % (1 << 32), t, pub, enc)
            parts.append(rec if not rest else pb.optional(present, rec))
            masks.append(present)
        program = pb.concat(*parts)
        there = np.stack(masks, axis=1)  # (n, k), like records
        ids = np.array([c[0] for c in channels], dtype=np.uint16)
        # the kernel runs without the GIL: long calls are encoded in parts, one a thread
        k = min(ENCODE_THREADS, max(1, n // ENCODE_PART_MIN_ROWS))
        bounds = [n * i // k for i in range(k + 1)]
        spans = list(itertools.pairwise(bounds))
        if k == 1:
            encoded = [program.run()]
        else:
            with ThreadPoolExecutor(max_workers=k) as pool:
                encoded = list(pool.map(lambda span: program.rows(*span).run(), spans))
        for (a, b), (blob, _, records) in zip(spans, encoded):
            sel = there[a:b].reshape(-1)  # (rows * k,) row-major, like records
            self._blocks.append(_Block(
                blob=blob,
                time=np.repeat(t[a:b], len(channels))[sel],
                channel=np.tile(ids, b - a)[sel],
                offset=records[:, :, 0].reshape(-1)[sel],
                length=(records[:, :, 1] - records[:, :, 0]).reshape(-1)[sel],
            ))

    def add_messages(self, channel_id: int, log_time: np.ndarray, data: pb.Encoded,
                     publish_time: np.ndarray | None = None) -> None:
        """Messages of one channel at ``log_time`` (ns)."""
        self.add_rows(log_time, [(channel_id, data)], publish_time)

    def add_raw_messages(self, channel_id: int, log_time: np.ndarray, publish_time: np.ndarray,
                         sequence: np.ndarray, payloads: list[bytes]) -> None:
        """Messages given as encoded payloads, keeping their sequence numbers (a copy)."""
        if payloads:
            self.add_rows(log_time, [(channel_id, pb.from_payloads(payloads))], publish_time,
                          sequence=np.asarray(sequence))

    def add_packed_messages(self, channel_id: int, log_time: np.ndarray, publish_time: np.ndarray,
                            sequence: np.ndarray, blob: np.ndarray, offsets: np.ndarray) -> None:
        """Encoded payloads back to back in ``blob`` (uint8), message i at
        ``blob[offsets[i]:offsets[i + 1]]``, keeping their times and sequence numbers (a copy)."""
        n = int(np.asarray(log_time).shape[0])
        if n:
            offsets = np.asarray(offsets, dtype=np.int64)
            payloads = pb.Encoded(n, [(pb.OP_BYTES, 0, 1)],
                                  icols=[offsets[:-1], np.diff(offsets)], blob=np.asarray(blob))
            self.add_rows(log_time, [(channel_id, payloads)], publish_time,
                          sequence=np.asarray(sequence))

    def copy_chunk(self, chunk) -> None:
        """Write a chunk of another log (a :class:`riotlog.mcap.bulkread.Chunk`) byte for byte,
        its message indexes with it; every channel in it must be declared here with its id."""
        missing = set(chunk.counts) - set(self._channels)
        if missing:
            raise ValueError(f"a copied chunk holds channels {sorted(missing)} not declared here")
        self._copied.append(chunk)

    # --- writing -------------------------------------------------------------------------
    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        self._closed = True

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with AtomicFile(self.path) as f:
            _FileAssembler(f, self).write()


class _FileAssembler:
    """Lays out one file: header, schemas and channels, chunks, attachments, metadata, summary."""

    def __init__(self, f: BinaryIO, w: LogWriter) -> None:
        self.f = f
        self.w = w
        self.pos = 0
        self.stats = _Stats()
        self.chunk_indexes: list[ChunkIndex] = []
        self.attachment_indexes: list[AttachmentIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []

    def put(self, data: bytes) -> int:
        start = self.pos
        self.f.write(data)
        self.pos += len(data)
        return start

    def write(self) -> None:
        w = self.w
        self.put(MAGIC)
        self.put(_record(Header(profile=w._profile, library=w._library)))
        for s in w._schemas.values():
            self.put(_record(s))
        for c in w._channels.values():
            self.put(_record(c))
        for chunk in w._copied:
            self._copy_chunk(chunk)
        self._write_chunks()
        for a in w._attachments:
            start = self._put_attachment(a)
            self.attachment_indexes.append(AttachmentIndex(
                offset=start, length=self.pos - start, log_time=a.log_time,
                create_time=a.create_time, data_size=len(a.data), name=a.name,
                media_type=a.media_type))
        for m in w._metadata:
            rec = _record(m)
            start = self.put(rec)
            self.metadata_indexes.append(MetadataIndex(offset=start, length=len(rec), name=m.name))
        data_end = _record(DataEnd(data_section_crc=0))
        self.put(data_end)
        self._write_summary()

    def _put_attachment(self, a: Attachment) -> int:
        """The record :meth:`mcap.records.Attachment.write` makes, its data written as it is
        rather than copied into the record first (sources are megabytes)."""
        name, media_type = a.name.encode(), a.media_type.encode()
        head = (a.log_time.to_bytes(8, "little") + a.create_time.to_bytes(8, "little")
                + len(name).to_bytes(4, "little") + name
                + len(media_type).to_bytes(4, "little") + media_type
                + len(a.data).to_bytes(8, "little"))
        crc = crc32(a.data, crc32(head))
        length = len(head) + len(a.data) + 4
        start = self.put(bytes([Opcode.ATTACHMENT]) + length.to_bytes(8, "little") + head)
        self.put(a.data)
        self.put(crc.to_bytes(4, "little"))
        return start

    def _merged(self) -> tuple[_Block, np.ndarray] | None:
        """All messages in log-time order, and the block each one is in."""
        blocks = self.w._blocks
        if not blocks:
            return None
        time = np.concatenate([b.time for b in blocks])
        order = np.argsort(time, kind="stable")
        which = np.concatenate([np.full(b.time.shape[0], i, dtype=np.int64) for i, b in enumerate(blocks)])
        return _Block(
            blob=memoryview(b""),  # not used: records are gathered per chunk from their blocks
            time=time[order],
            channel=np.concatenate([b.channel for b in blocks])[order],
            offset=np.concatenate([b.offset for b in blocks])[order],
            length=np.concatenate([b.length for b in blocks])[order],
        ), which[order]

    def _write_chunks(self) -> None:
        merged = self._merged()
        if merged is None:
            return
        m, which = merged
        blocks = self.w._blocks
        blobs = [np.frombuffer(b.blob, dtype=np.uint8) for b in blocks]
        src = blobs[0] if len(blobs) == 1 else np.concatenate(blobs)
        base = np.cumsum([0] + [b.size for b in blobs[:-1]])  # where each block starts in src
        n = m.time.shape[0]
        out_end = np.cumsum(m.length)
        out_start = out_end - m.length
        total = int(out_end[-1])
        # cut before the message that would take a chunk past chunk_size
        cuts = [0]
        target = self.w._chunk_size
        while True:
            i = int(np.searchsorted(out_end, out_start[cuts[-1]] + target, "right"))
            i = max(i, cuts[-1] + 1)
            if i >= n:
                break
            cuts.append(i)
        cuts.append(n)
        # runs: consecutive messages that lie back to back in the same block, copied at once
        contiguous = np.zeros(n, dtype=bool)
        contiguous[1:] = (which[1:] == which[:-1]) & (m.offset[1:] == m.offset[:-1] + m.length[:-1])
        contiguous[np.array(cuts[:-1])] = False  # a run never crosses a chunk boundary
        run_starts = np.flatnonzero(~contiguous)
        run_out = out_start[run_starts]
        run_len = np.diff(np.append(run_out, total))
        run_src = m.offset[run_starts] + base[which[run_starts]]

        def pack(span: tuple[int, int]) -> tuple[int, int, bytes]:
            a, b = span
            r0, r1 = np.searchsorted(run_starts, [a, b])
            o0 = int(out_start[a])
            records = np.empty((int(out_end[b - 1]) - o0), dtype=np.uint8)
            pb.gather(src, run_src[r0:r1], run_len[r0:r1], run_out[r0:r1] - o0, records)
            compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
            return records.size, crc32(records), compressor.compress(records)

        # the copy, zstd and crc32 run without the GIL: chunks on two threads, written in order
        spans = list(zip(cuts[:-1], cuts[1:]))
        with ThreadPoolExecutor(max_workers=COMPRESS_THREADS) as pool:
            for (a, b), (size, crc, compressed) in zip(spans, pool.map(pack, spans)):
                self._write_chunk(size, crc, compressed, m.time[a:b], m.channel[a:b],
                                  out_start[a:b] - out_start[a])

    def _copy_chunk(self, chunk) -> None:
        ci = chunk.index
        chunk_start = self.put(chunk.record)
        index_start = self.pos
        mi = chunk.message_indexes
        index_offsets: dict[int, int] = {}
        pos = 0
        while pos < len(mi):  # re-point each Message Index record to where it lands now
            index_offsets[int.from_bytes(mi[pos + 9:pos + 11], "little")] = index_start + pos
            pos += 9 + int.from_bytes(mi[pos + 1:pos + 9], "little")
        self.put(mi)
        for cid, k in chunk.counts.items():
            self.stats.count[cid] = self.stats.count.get(cid, 0) + k
        t0, t1 = ci.message_start_time, ci.message_end_time
        if chunk.counts:
            self.stats.start = t0 if self.stats.start is None else min(self.stats.start, t0)
            self.stats.end = t1 if self.stats.end is None else max(self.stats.end, t1)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=chunk_start,
            chunk_length=len(chunk.record), message_index_offsets=index_offsets,
            message_index_length=len(mi), compression=ci.compression,
            compressed_size=ci.compressed_size, uncompressed_size=ci.uncompressed_size))

    def _write_chunk(self, size: int, crc: int, compressed: bytes, time: np.ndarray,
                     channel: np.ndarray, offset: np.ndarray) -> None:
        t0, t1 = int(time.min()), int(time.max())
        head = RecordBuilder()
        head.start_record(Opcode.CHUNK)
        head.write8(t0)
        head.write8(t1)
        head.write8(size)
        head.write4(crc)
        head.write_prefixed_string("zstd")
        head.write8(len(compressed))
        # the record length covers the data too: patch it after the fact
        prefix = bytearray(head.end())
        body_len = len(prefix) - 9 + len(compressed)
        prefix[1:9] = body_len.to_bytes(8, "little")
        chunk_start = self.put(bytes(prefix))
        self.put(compressed)
        chunk_length = self.pos - chunk_start
        index_offsets: dict[int, int] = {}
        index_start = self.pos
        # one Message Index record a channel, in channel order, entries in log-time order
        order = np.argsort(channel, kind="stable")
        ids, firsts, counts = np.unique(channel[order], return_index=True, return_counts=True)
        entries = np.empty(order.shape[0], dtype=_INDEX_ENTRY)
        entries["log"] = time[order]
        entries["offset"] = offset[order]
        raw = memoryview(entries.tobytes())
        records = []
        pos = index_start
        for cid, first, count in zip(ids.tolist(), firsts.tolist(), counts.tolist()):
            body = raw[first * _INDEX_ENTRY.itemsize:(first + count) * _INDEX_ENTRY.itemsize]
            head = (bytes([Opcode.MESSAGE_INDEX]) + (2 + 4 + len(body)).to_bytes(8, "little")
                    + cid.to_bytes(2, "little") + len(body).to_bytes(4, "little"))
            records += [head, body]
            index_offsets[cid] = pos
            pos += len(head) + len(body)
            self.stats.count[cid] = self.stats.count.get(cid, 0) + count
        self.put(b"".join(records))
        self.stats.start = t0 if self.stats.start is None else min(self.stats.start, t0)
        self.stats.end = t1 if self.stats.end is None else max(self.stats.end, t1)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=chunk_start,
            chunk_length=chunk_length, message_index_offsets=index_offsets,
            message_index_length=self.pos - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=size))

    def _write_summary(self) -> None:
        w = self.w
        summary_start = self.pos
        groups: list[tuple[int, list]] = [
            (Opcode.SCHEMA, list(w._schemas.values())),
            (Opcode.CHANNEL, list(w._channels.values())),
            (Opcode.STATISTICS, [Statistics(
                message_count=sum(self.stats.count.values()), schema_count=len(w._schemas),
                channel_count=len(w._channels), attachment_count=len(w._attachments),
                metadata_count=len(w._metadata), chunk_count=len(self.chunk_indexes),
                message_start_time=self.stats.start or 0, message_end_time=self.stats.end or 0,
                channel_message_counts=dict(sorted(self.stats.count.items())))]),
            (Opcode.CHUNK_INDEX, self.chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self.attachment_indexes),
            (Opcode.METADATA_INDEX, self.metadata_indexes),
        ]
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            start = len(summary)
            for r in records:
                summary += _record(r)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=len(summary) - start))
        summary_offset_start = summary_start + len(summary)
        for o in offsets:
            summary += _record(o)
        footer_head = (bytes([Opcode.FOOTER]) + (8 + 8 + 4).to_bytes(8, "little")
                       + summary_start.to_bytes(8, "little")
                       + summary_offset_start.to_bytes(8, "little"))
        crc = crc32(footer_head, crc32(bytes(summary)))
        self.put(bytes(summary))
        self.put(_record(Footer(summary_start=summary_start,
                                summary_offset_start=summary_offset_start, summary_crc=crc)))
        self.put(MAGIC)
