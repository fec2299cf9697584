"""The bulk MCAP writer, read back by the `mcap` package with CRC validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from riotlog.mcap import protobulk as pb
from riotlog.mcap.writer import LogWriter
from riotlog.schemas import channels as ch
from riotlog.schemas import names


def _payloads(n: int, tag: int) -> pb.Encoded:
    return pb.from_payloads([bytes([tag]) * (1 + i % 7) for i in range(n)])


def _write(path: Path, n: int = 5000, chunk_size: int = 4096) -> None:
    t = np.arange(n, dtype=np.int64) * 10_000_000
    with LogWriter(path, library="test", chunk_size=chunk_size) as w:
        a = w.add_channel("/a", ch.imu_schema())
        b = w.add_channel("/b", None, message_encoding="json")
        c = w.add_channel("/c", ch.foxglove_schema(names.SCHEMA_POSE))
        w.add_rows(t, [(a, _payloads(n, 1)), (b, _payloads(n, 2))])
        w.add_messages(c, t[::7] + 5, _payloads(len(t[::7]), 3))
        w.add_metadata("m", {"k": "v"})
        w.add_attachment("x.csv", "text/csv", b"1,2\n3,4\n", log_time=7)


def test_every_message_comes_back_in_time_order_with_valid_crcs(tmp_path):
    path = tmp_path / "x.mcap"
    _write(path)
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        s = r.get_summary()
        assert s.statistics.channel_message_counts == {1: 5000, 2: 5000, 3: 715}
        assert len(s.chunk_indexes) > 10
        seen = {1: [], 2: [], 3: []}
        last = -1
        for _, channel, m in r.iter_messages(log_time_order=False):
            assert m.log_time >= last
            last = m.log_time
            seen[channel.id].append((m.sequence, m.data))
        for cid, items in seen.items():
            assert [q for q, _ in items] == list(range(len(items)))
            assert all(d == bytes([cid]) * (1 + i % 7) for i, (_, d) in enumerate(items))
        [att] = list(r.iter_attachments())
        assert (att.name, att.media_type, att.data, att.log_time) == ("x.csv", "text/csv",
                                                                       b"1,2\n3,4\n", 7)
        assert [(m.name, m.metadata) for m in r.iter_metadata()] == [("m", {"k": "v"})]


def test_indexed_reads_by_topic_and_time(tmp_path):
    path = tmp_path / "x.mcap"
    _write(path)
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        got = [m.log_time for _, _, m in r.iter_messages(topics=["/c"], starting_at=10**9,
                                                          ending_before=2 * 10**9)]
    expected = [t + 5 for t in range(0, 5000 * 10_000_000, 70_000_000) if 10**9 <= t + 5 < 2 * 10**9]
    assert got == expected


def test_a_flipped_byte_in_a_chunk_is_caught(tmp_path):
    """In the compressed records (zstd or the CRC notices, whichever first) and in the
    chunk's CRC itself (the mcap package's CRC check), and one line from riotlog's reader."""
    import zstandard
    from mcap.stream_reader import CRCValidationError

    from riotlog.errors import RiotlogError
    from riotlog.mcap import reader

    path = tmp_path / "x.mcap"
    _write(path)
    with open(path, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[3]
    good = path.read_bytes()
    crc_at = chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8  # opcode, length, times, size
    for at, expected in ((chunk.chunk_start_offset + chunk.chunk_length - 10,
                          (CRCValidationError, zstandard.ZstdError)), (crc_at, CRCValidationError)):
        data = bytearray(good)
        data[at] ^= 0xFF
        path.write_bytes(bytes(data))
        with open(path, "rb") as f, pytest.raises(expected):
            list(make_reader(f, validate_crcs=True).iter_messages())
        with pytest.raises(RiotlogError, match=f"^{path}: not a valid MCAP file"):
            reader.read_all(path)


def test_refuses_to_overwrite_and_leaves_nothing_on_failure(tmp_path):
    path = tmp_path / "x.mcap"
    _write(path)
    from riotlog.errors import RiotlogError

    with pytest.raises(RiotlogError, match="exists already"):
        LogWriter(path, library="test")
    other = tmp_path / "y.mcap"
    with pytest.raises(ValueError):
        with LogWriter(other, library="test") as w:
            a = w.add_channel("/a", None, message_encoding="json")
            w.add_messages(a, np.array([2, 1]), _payloads(2, 1))  # time goes back
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]


def test_a_long_call_encoded_in_parts_writes_the_same_bytes(tmp_path, monkeypatch):
    """add_rows encodes a long call in parts on threads; the file is byte for byte the one
    a single part writes (chunks cut across the parts' boundary included)."""
    from riotlog.mcap import writer

    n = 4 * writer.ENCODE_PART_MIN_ROWS + 3
    one, parts = tmp_path / "one.mcap", tmp_path / "parts.mcap"
    monkeypatch.setattr(writer, "ENCODE_THREADS", 1)
    _write(one, n=n, chunk_size=1 << 16)
    monkeypatch.setattr(writer, "ENCODE_THREADS", 3)
    _write(parts, n=n, chunk_size=1 << 16)
    assert one.read_bytes() == parts.read_bytes()
    with open(parts, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        assert sum(1 for _ in r.iter_messages()) == 2 * n + len(range(0, n, 7))
