"""``riotlog info``: every metadata record of a log, in file order; its clock; its ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riotlog.app import cli
from riotlog.lake import logs, recording
from riotlog.schemas import names
from tests.helpers.lakes import make_lake, seq_ids

VERSIONS = ("stationary", "pdr")


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One synthetic sequence, estimated by two baselines through ``riotlog infer``."""
    lake = make_lake(tmp_path_factory.mktemp("info"), sequences=1, minutes=0.2, versions=())
    log = logs.log_path(lake, seq_ids(lake)[0])
    for v in VERSIONS:
        assert cli.main(["infer", v, "--lake", str(lake), "--log", str(log)]) == 0
    return lake


@pytest.fixture
def log(lake: Path) -> Path:
    return logs.log_path(lake, seq_ids(lake)[0])


def _info(log: Path, capsys, *options: str) -> str:
    capsys.readouterr()
    assert cli.main(["info", str(log), *options]) == 0
    return capsys.readouterr().out


def test_every_estimate_record_is_listed_in_file_order(log, capsys):
    # the mcap reader's own view of the file: the sequence's record, then one a version
    want = [(m.name, m.metadata.get("version")) for m in logs.open_bulk(log).metadata]
    assert want == [(names.METADATA_SEQUENCE, None),
                    *((names.METADATA_ESTIMATE, v) for v in VERSIONS)]
    got = json.loads(_info(log, capsys, "--json"))["metadata"]
    assert [(m["name"], m["metadata"].get("version")) for m in got] == want
    assert [m["metadata"].get("method") for m in got[1:]] == list(VERSIONS)
    text = _info(log, capsys)
    headings = [line for line in text.splitlines() if line.startswith("metadata ")]
    assert headings == [f"metadata {name}:" for name, _ in want]
    versions = [line.split(" = ")[1] for line in text.splitlines()
                if line.startswith("  version = ")]
    assert versions == list(VERSIONS)


def _with_sequence_keys(log: Path, out: Path, drop: tuple[str, ...] = (), **keys: str) -> Path:
    """A copy of ``log`` at ``out`` whose riotlog.sequence record has ``keys`` set and the
    keys ``drop`` removed."""
    import shutil

    shutil.copyfile(log, out)
    seq = logs.info(out).record(names.METADATA_SEQUENCE)
    seq = {k: v for k, v in {**seq, **keys}.items() if k not in drop}
    logs.rewrite_log(out, keep_metadata_record=lambda m: m.name != names.METADATA_SEQUENCE,
                     add=lambda w: w.add_metadata(names.METADATA_SEQUENCE, seq))
    return out


@pytest.mark.parametrize("spans, duration, line", [
    ([[12.3, 150.4]], "169.40", "12.3-150.4 s of 169.4 s (starts 12.3 s late, ends 19.0 s early)"),
    ([[1.5, 8.0], [9.6, 10.2]], "11.99",
     "1.5-8.0, 9.6-10.2 s of 12.0 s (starts 1.5 s late, pauses 1.6 s at 8.0 s, ends 1.8 s early)"),
    ([[0.0, 11.99]], "11.99", "0.0-12.0 s of 12.0 s (the whole log)"),
    ([[0.4, 11.5]], "11.99", "0.4-11.5 s of 12.0 s (the whole log)"),  # within 1 s at both ends
    ([], "11.99", "none in 12.0 s"),
], ids=["ends-early", "pauses", "whole", "within-1-s", "none"])
def test_info_says_where_the_ground_truth_is(log, tmp_path, capsys, spans, duration, line):
    copy = _with_sequence_keys(log, tmp_path / "gt.mcap", duration_s=duration,
                               **{names.GT_SPANS_KEY: json.dumps(spans)})
    text = _info(copy, capsys).splitlines()
    assert [x for x in text if x.startswith("ground truth  ")] == [f"ground truth  {line}"]
    got = json.loads(_info(copy, capsys, "--json"))["ground_truth"]
    assert got["spans_s"] == spans and got["log_s"] == float(duration)
    if spans:
        assert got["starts_late_s"] == spans[0][0]
        assert got["ends_early_s"] == round(float(duration) - spans[-1][1], 2)
        assert got["pauses_s"] == [[a[1], b[0]] for a, b in zip(spans, spans[1:])]


def test_info_without_the_spans_says_nothing_of_them(log, tmp_path, capsys):
    # ingest writes the spans on every log; a log written before them has none
    assert names.GT_SPANS_KEY in logs.info(log).record(names.METADATA_SEQUENCE)
    log = _with_sequence_keys(log, tmp_path / "old.mcap", drop=(names.GT_SPANS_KEY,))
    assert names.GT_SPANS_KEY not in logs.info(log).record(names.METADATA_SEQUENCE)
    assert not any(x.startswith("ground truth") for x in _info(log, capsys).splitlines())
    assert json.loads(_info(log, capsys, "--json"))["ground_truth"] is None
    bad = _with_sequence_keys(log, tmp_path / "bad.mcap", **{names.GT_SPANS_KEY: "[[1, 2"})
    text = _info(bad, capsys).splitlines()  # still exit status 0: the rest of the log is shown
    assert f"ground truth  {names.GT_SPANS_KEY} is '[[1, 2': expected a JSON list of " \
           "[start_s, end_s]" in text


def test_info_of_a_log_without_a_sequence_record_claims_no_clock(log, tmp_path, capsys):
    import shutil

    bare = tmp_path / "bare.mcap"
    shutil.copyfile(log, bare)
    logs.rewrite_log(bare, keep_metadata_record=lambda m: m.name != names.METADATA_SEQUENCE)
    first = logs.info(bare).start_ns
    line = _info(bare, capsys).splitlines()[1]
    assert line.startswith(f"time  from {recording.rfc3339(first)}, ")
    got = json.loads(_info(bare, capsys, "--json"))["time"]
    assert got["source"] is None and got["precision_s"] is None and got["note"] is None
