"""The ``mcap`` package's reader behind one-line errors: summaries and whole logs, CRCs checked.

Commands read messages through :mod:`riotlog.mcap.bulkread` (columns, no Python loop over
messages), which reads a log's summary, metadata and attachments through :func:`reading`.
A missing, empty, corrupt or truncated file becomes a :class:`~riotlog.errors.RiotlogError`
naming the path and what is wrong, never a traceback.

- :func:`info`: channels, counts, time range, metadata and attachments, from the summary.
- :func:`read_all`: every record of a log as Python objects (for tests, and for a rewrite
  of messages a caller has edited: :func:`riotlog.lake.logs.rewrite`).
"""

from __future__ import annotations

import struct
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from riotlog.errors import RiotlogError


def _errors():
    """The exceptions the mcap package (and zstd under it) raises for a bad file."""
    import zstandard
    from mcap.exceptions import McapError

    return (McapError, ValueError, KeyError, EOFError, struct.error, zstandard.ZstdError)


def invalid(path: Path, e: BaseException) -> RiotlogError:
    """The one-line error for a file the mcap package could not read."""
    detail = " ".join(str(e).split())
    return RiotlogError(f"{path}: not a valid MCAP file "
                        f"({type(e).__name__}{': ' + detail if detail else ''})")


def _check_file(path: Path) -> None:
    if not path.exists():
        raise RiotlogError(f"{path}: no such file")
    if not path.is_file():
        raise RiotlogError(f"{path}: not a file")
    if path.stat().st_size == 0:
        raise RiotlogError(f"{path}: not a valid MCAP file (empty)")


@contextmanager
def reading(path: Path):
    """``(reader, header, summary)`` of an ``mcap`` seeking reader with CRC checks."""
    from mcap.reader import make_reader

    path = Path(path)
    _check_file(path)
    try:
        with open(path, "rb") as f:
            r = make_reader(f, validate_crcs=True)
            header = r.get_header()
            summary = r.get_summary()
            if summary is None:
                raise RiotlogError(f"{path}: no summary section (a truncated MCAP file?)")
            yield r, header, summary
    except RiotlogError:
        raise
    except OSError as e:
        raise RiotlogError(f"{path}: cannot read it ({e.strerror or e})") from e
    except _errors() as e:
        raise invalid(path, e) from e


def verify_chunks(path: Path, f) -> None:
    """Read the binary file ``f`` from the start record by record, one chunk in memory at a
    time, checking every chunk's CRC (and the data section's): ``riotlog info``'s check,
    through the ``mcap`` package's own stream reader."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, get_chunk_data_stream

    f.seek(0)
    try:
        for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                get_chunk_data_stream(record, validate_crc=True)
    except _errors() as e:
        raise invalid(path, e) from e


# --- a summary of a log ---------------------------------------------------------------------------
@dataclass
class ChannelInfo:
    id: int
    topic: str
    schema: str
    encoding: str
    messages: int


@dataclass
class MetadataInfo:
    """One metadata record: its name and its string map. A log holds several of one name
    (a ``riotlog.estimate`` record a version), so records are kept as a list, in file order."""

    name: str
    metadata: dict[str, str]


@dataclass
class LogInfo:
    path: str
    size_bytes: int
    library: str
    profile: str
    start_ns: int
    end_ns: int
    messages: int
    chunks: int
    channels: list[ChannelInfo]
    metadata: list[MetadataInfo]  #: every record, in file order (names repeat)
    attachments: list[dict]

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["channels"] = [c.__dict__ for c in self.channels]
        d["metadata"] = [m.__dict__ for m in self.metadata]
        d["duration_s"] = (self.end_ns - self.start_ns) / 1e9
        return d

    @property
    def topics(self) -> list[str]:
        return [c.topic for c in self.channels]

    def record(self, name: str) -> dict[str, str]:
        """The first metadata record named ``name`` (empty where there is none)."""
        return next((m.metadata for m in self.metadata if m.name == name), {})


def info(path: Path, *, verify: bool = False) -> LogInfo:
    """Channels, schemas, counts, time range, metadata and attachments of a log, from its
    summary; ``verify``: also read every chunk, checking its CRC (the ``info`` command)."""
    path = Path(path)
    if verify:
        _check_file(path)
        try:
            with open(path, "rb") as f:
                verify_chunks(path, f)
        except OSError as e:
            raise RiotlogError(f"{path}: cannot read it ({e.strerror or e})") from e
    with reading(path) as (r, header, s):
        counts = s.statistics.channel_message_counts if s.statistics else {}
        chans = [ChannelInfo(c.id, c.topic, s.schemas[c.schema_id].name if c.schema_id else "",
                             c.message_encoding, counts.get(c.id, 0))
                 for c in sorted(s.channels.values(), key=lambda c: c.topic)]
        meta = [MetadataInfo(m.name, dict(m.metadata)) for m in r.iter_metadata()]
        atts = [{"name": a.name, "media_type": a.media_type, "bytes": a.data_size}
                for a in sorted(s.attachment_indexes, key=lambda a: a.offset)]
        st = s.statistics
        return LogInfo(str(path), path.stat().st_size, header.library, header.profile,
                       st.message_start_time if st else 0, st.message_end_time if st else 0,
                       st.message_count if st else 0, len(s.chunk_indexes), chans, meta, atts)


# --- every record of a log ------------------------------------------------------------------------
@dataclass
class ChannelMessages:
    """Every message of one channel, in file order, as they are in the log."""

    channel: object  # mcap.records.Channel
    schema: object | None  # mcap.records.Schema
    log_time: list[int]
    publish_time: list[int]
    sequence: list[int]
    data: list[bytes]


@dataclass
class LogContents:
    path: Path
    profile: str
    channels: dict[int, ChannelMessages]
    metadata: list[object]  # mcap.records.Metadata
    attachments: list[object]  # mcap.records.Attachment

    def topic(self, topic: str) -> ChannelMessages | None:
        return next((c for c in self.channels.values() if c.channel.topic == topic), None)

    @property
    def topics(self) -> list[str]:
        return [c.channel.topic for c in self.channels.values()]


def read_all(path: Path) -> LogContents:
    """Every record of a log, CRCs checked; a corrupt or truncated file is a RiotlogError."""
    path = Path(path)
    with reading(path) as (r, header, summary):
        chans = {cid: ChannelMessages(c, summary.schemas.get(c.schema_id), [], [], [], [])
                 for cid, c in summary.channels.items()}
        for _, channel, m in r.iter_messages(log_time_order=False):
            c = chans[channel.id]
            c.log_time.append(m.log_time)
            c.publish_time.append(m.publish_time)
            c.sequence.append(m.sequence)
            c.data.append(m.data)
        metadata = list(r.iter_metadata())
        attachments = list(r.iter_attachments())
    return LogContents(path, header.profile, chans, metadata, attachments)
