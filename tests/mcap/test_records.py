"""The record walk and layouts of riotlog.mcap.records against records the ``mcap`` package
serialises itself."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Message, MessageIndex

from riotlog.mcap import records


def _bytes(*recs) -> bytes:
    b = RecordBuilder()
    for r in recs:
        r.write(b)
    return bytes(b.end())


def _walk(chunks: list[bytes], channels) -> records.Messages:
    buf = np.frombuffer(b"".join(chunks), dtype=np.uint8)
    sizes = np.array([len(c) for c in chunks], dtype=np.int64)
    ends = np.cumsum(sizes)
    want = np.zeros(1 << 16, dtype=np.bool_)
    want[list(channels)] = True
    return records.messages(buf, ends - sizes, ends, want)


def _message(channel: int, k: int) -> Message:
    return Message(channel_id=channel, log_time=10**18 + k, publish_time=2**63 - 1 - k,
                   sequence=2**32 - 1 - k, data=bytes(range(k, 3 * k)))


def test_the_walk_finds_the_wanted_channels_messages_and_steps_over_the_rest():
    first = [_message(1, 1), Channel(id=1, schema_id=0, topic="/a", message_encoding="x",
                                     metadata={}), _message(300, 2), _message(1, 3)]
    second = [_message(300, 4), _message(7, 5)]
    chunks = [_bytes(*first), _bytes(*second)]
    got = _walk(chunks, [1, 300])
    want = [m for m in first + second if getattr(m, "channel_id", None) in (1, 300)]
    assert got.channel.tolist() == [m.channel_id for m in want]
    assert got.sequence.tolist() == [m.sequence for m in want]
    assert got.log_time.tolist() == [m.log_time for m in want]
    assert got.publish_time.tolist() == [m.publish_time for m in want]
    assert got.payloads() == [m.data for m in want]
    raw = b"".join(chunks)
    for i, m in enumerate(want):  # each record, header included, is the mcap package's bytes
        assert raw[got.record[i]:got.end[i]] == _bytes(m)
    data, offsets = got.packed()
    assert data.tobytes() == b"".join(m.data for m in want)
    assert offsets.tolist() == np.cumsum([0] + [len(m.data) for m in want]).tolist()


@pytest.mark.parametrize("keep", [4, 9, 20, -1])  # in its opcode and length, its fields, its data
def test_a_record_that_runs_past_its_chunk_is_reported_where_it_starts(keep):
    head = _bytes(_message(1, 1))
    last = _bytes(_message(1, 20))
    chunks = [_bytes(_message(1, 2)), head + last[:keep]]
    with pytest.raises(records.RecordOverrun) as e:
        _walk(chunks, [1])
    assert e.value.at == len(chunks[0]) + len(head)


def test_message_index_counts_are_the_entries_of_each_channel():
    raw = _bytes(MessageIndex(channel_id=3, records=[(1, 0), (2, 40), (3, 80)]),
                 MessageIndex(channel_id=9, records=[]),
                 MessageIndex(channel_id=300, records=[(5, 120)]))
    assert records.message_index_counts(raw) == {3: 3, 300: 1}
    with pytest.raises(ValueError, match="bad message index"):
        records.message_index_counts(raw + _bytes(_message(3, 1)))
