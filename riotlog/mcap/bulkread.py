"""Bulk reading: a log's channels as columns, the inverse of :mod:`riotlog.mcap.protobulk`.

A Python call per message costs more than anything a command does with the message, so
nothing here loops over messages in Python:

- :func:`open_bulk` reads a log's header and summary (through the ``mcap`` package: a few
  dozen records, the summary CRC checked) and keeps its chunk index.
- :meth:`BulkLog.messages` reads the chunks holding the wanted channels, decompresses each
  whole, checks its CRC, and walks its records with one compiled kernel
  (:mod:`riotlog.mcap.records`): every Message record's channel, sequence, log and publish
  time (nanoseconds) and where its bytes are, as numpy columns (:class:`Messages`).
- :class:`Layout` (:mod:`riotlog.mcap.protowire`) decodes protobuf fields of every message
  of a channel into columns with one compiled kernel.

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

import numpy as np

from riotlog.errors import RiotlogError
from riotlog.mcap import reader, records
from riotlog.mcap.crc import crc32
from riotlog.mcap.protowire import Layout
from riotlog.mcap.records import Messages

__all__ = ["DECOMPRESS_THREADS", "BulkLog", "Chunk", "Layout", "Messages", "open_bulk"]

DECOMPRESS_THREADS = 2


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
        if len(raw) != ci.chunk_length or raw[:1] != bytes([records.OPCODE_CHUNK]):
            raise self._bad(ci, "no chunk record where the chunk index says")
        return raw, memoryview(raw)

    def _bad(self, ci, what: str) -> RiotlogError:
        return RiotlogError(f"{self.path}: not a valid MCAP file "
                            f"(chunk at byte {ci.chunk_start_offset}: {what})")

    def _decompress(self, ci, raw: memoryview) -> bytes:
        try:
            fields = records.chunk_fields(raw)
            size = fields.uncompressed_size
            if fields.compression == "":
                out = bytes(fields.data)
            elif fields.compression == "zstd":
                import zstandard

                out = zstandard.ZstdDecompressor().decompress(fields.data, max_output_size=size)
            else:
                raise ValueError(f"compression {fields.compression!r} is not read here "
                                 "(zstd or none)")
        except Exception as e:  # zstandard.ZstdError, UnicodeDecodeError, ValueError
            raise self._bad(ci, " ".join(str(e).split()) or type(e).__name__) from e
        if len(out) != size:
            raise self._bad(ci, f"{len(out)} bytes decompressed, {size} expected")
        if fields.uncompressed_crc != 0 and crc32(out) != fields.uncompressed_crc:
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
                try:
                    counts = records.message_index_counts(mi)
                except ValueError as e:
                    raise self._bad(ci, str(e)) from e
                out.append(Chunk(ci, record, mi, counts))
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
        try:
            return records.messages(buf, starts, ends, want)
        except records.RecordOverrun as e:
            k = int(np.searchsorted(ends, e.at, "right"))
            raise self._bad(cis[k], "a record runs past the chunk") from e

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
