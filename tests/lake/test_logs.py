"""Rewriting a log keeps every record it had, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from riotlog.lake import logs
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.lake import channels as enc
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from tests.helpers.raw import write_pair


@pytest.fixture
def log(tmp_path):
    write_pair(tmp_path / "root", "handheld/data1", 1, n=1500)
    pipeline.ingest(tmp_path / "root", tmp_path / "lake")
    return tmp_path / "lake" / "logs" / "handheld-data1-1.mcap"


def _snapshot(c: logs.LogContents) -> dict:
    return {
        "channels": {cid: (m.channel.topic, m.channel.schema_id, m.channel.message_encoding,
                           m.schema.name if m.schema else None,
                           list(zip(m.log_time, m.publish_time, m.sequence, m.data)))
                     for cid, m in c.channels.items()},
        "metadata": [(m.name, m.metadata) for m in c.metadata],
        "attachments": [(a.name, a.media_type, a.log_time, a.data) for a in c.attachments],
    }


def test_rewrite_keeps_every_record_and_adds_channels(log):
    before = _snapshot(logs.read_all(log))

    def add(w):
        cid = w.add_channel("/extra", ch.foxglove_schema(names.SCHEMA_POSE))
        t = np.arange(10, dtype=np.int64) * names.SYN_PERIOD_NS
        w.add_messages(cid, t, enc.encode_pose_in_frame(t, np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (10, 1))))

    logs.rewrite(logs.read_all(log), add=add)
    after = logs.read_all(log)
    snap = _snapshot(after)
    extra = [cid for cid, m in after.channels.items() if m.channel.topic == "/extra"]
    assert len(extra) == 1
    del snap["channels"][extra[0]]
    assert snap == before
    # and dropping the added channel gives back the original
    logs.rewrite(logs.read_all(log), keep_channel=lambda topic: topic != "/extra")
    assert _snapshot(logs.read_all(log)) == before


def test_truncated_log_is_an_error(log, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    with pytest.raises(RiotlogError, match="bad.mcap"):
        logs.read_all(bad)


def test_estimate_versions_coexist_and_a_rerun_replaces_its_own(log):
    original = _snapshot(logs.read_all(log))
    n = 1500
    t = np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    gt = np.zeros((n, 3))
    logs.write_estimates(logs.read_all(log), "a", t, np.ones((n, 3)), q, {"run": "x"}, gt=gt)
    logs.write_estimates(logs.read_all(log), "b", t, np.full((n, 3), 2.0), q, {"run": "y"})
    c = logs.read_all(log)
    assert logs.versions(c.topics) == ["a", "b"]
    assert c.topic(names.topic_est_error("a")) is not None and c.topic(names.topic_est_error("b")) is None
    first_b = _snapshot(c)["channels"]
    logs.write_estimates(logs.read_all(log), "a", t, np.full((n, 3), 3.0), q, {"run": "z"}, gt=gt)
    c = logs.read_all(log)
    _, pos, _ = logs.decode_poses(c.topic(names.topic_est_pose("a")))
    assert (pos == 3.0).all()
    _, pos_b, _ = logs.decode_poses(c.topic(names.topic_est_pose("b")))
    assert (pos_b == 2.0).all()
    b_ids = [cid for cid, m in c.channels.items() if m.channel.topic.startswith("/est/b/")]
    assert {cid: _snapshot(c)["channels"][cid] for cid in b_ids} == {cid: first_b[cid] for cid in b_ids}
    runs = [m.metadata["run"] for m in c.metadata if m.name == names.METADATA_ESTIMATE]
    assert sorted(runs) == ["y", "z"]
    snap = _snapshot(c)
    for cid in list(snap["channels"]):
        if snap["channels"][cid][0].startswith(names.EST_PREFIX):
            del snap["channels"][cid]
    snap["metadata"] = [m for m in snap["metadata"] if m[0] != names.METADATA_ESTIMATE]
    assert snap == original


def _chunk_records(log):
    return [c.record for c in logs.open_bulk(log).chunks()]


def _topics_of_chunks(log):
    b = logs.open_bulk(log)
    return [{b.channels[cid].topic for cid in c.channels} for c in b.chunks()]


def test_writing_a_version_copies_the_other_chunks_byte_for_byte(log):
    from mcap.reader import make_reader

    n = 1500
    t = np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    original = _chunk_records(log)
    before = _snapshot(logs.read_all(log))
    logs.write_estimates(log, "a", t, np.ones((n, 3)), q, {"run": "x"}, gt=np.zeros((n, 3)))
    with_a = _chunk_records(log)
    assert with_a[:len(original)] == original  # the ingested chunks, as they were
    new = _topics_of_chunks(log)[len(original):]
    assert new and all(all(tp.startswith("/est/a/") for tp in ts) for ts in new)
    logs.write_estimates(log, "b", t, np.full((n, 3), 2.0), q, {"run": "y"})
    logs.write_estimates(log, "a", t, np.full((n, 3), 3.0), q, {"run": "z"})  # replaces a
    again = _chunk_records(log)
    assert again[:len(original)] == original
    assert not set(with_a[len(original):]) & set(again)  # a's old chunks are gone
    after = _snapshot(logs.read_all(log))
    for cid, c in before["channels"].items():
        assert after["channels"][cid] == c
    with open(log, "rb") as f:  # the summary's statistics count what the chunks hold
        r = make_reader(f, validate_crcs=True)
        counts = r.get_summary().statistics.channel_message_counts
        assert sum(counts.values()) == sum(1 for _ in r.iter_messages())


def test_replacing_a_version_in_mixed_chunks_keeps_every_other_message(log):
    """A log whose chunks mix a version with the ingested channels (as a message-level rewrite
    writes it): replacing the version re-writes the kept messages of those chunks."""
    n = 1500
    t = np.arange(n, dtype=np.int64) * names.SYN_PERIOD_NS
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    logs.write_estimates(log, "a", t, np.ones((n, 3)), q, {"run": "x"})
    logs.rewrite(logs.read_all(log))  # every channel merged into shared chunks again
    assert any(len(ts) > 3 and any(tp.startswith("/est/a/") for tp in ts)
               for ts in _topics_of_chunks(log))
    before = _snapshot(logs.read_all(log))
    logs.write_estimates(log, "a", t, np.full((n, 3), 5.0), q, {"run": "y"})
    after = _snapshot(logs.read_all(log))

    def in_time_order(c):  # the chunks of kept channels alone are copied first, the rest after
        topic, schema_id, encoding, schema, messages = c
        return topic, schema_id, encoding, schema, sorted(messages, key=lambda m: (m[0], m[2]))

    for cid, c in before["channels"].items():
        if not c[0].startswith("/est/a/"):
            assert in_time_order(after["channels"][cid]) == in_time_order(c)
    _, pos, _ = logs.read_poses(logs.open_bulk(log), names.topic_est_pose("a"))
    assert (pos == 5.0).all()
