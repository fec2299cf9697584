"""A log's clock: a recording dated coarser than a second starts at a round instant (a day,
a month), says so in its metadata and in ``riotlog info``, and keeps the file's own value;
times relative to the first sample stay exact."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog.app import cli
from riotlog.ingest import pipeline
from riotlog.lake import logs, tables
from riotlog.schemas import names
from tests.helpers.raw import write_pair

S = names.NS_PER_S
N = 400

#: seq_id -> (column 0 as printed, the log's first sample, the file's value, date, the note's words)
CASES = {
    # 3 significant digits: +-58 days, so the first of the month
    "trolley-data1-1": ("1.50E+11", 1_498_867_200, 1_500_000_000, "2017-07",
                        ("±58 days", "the first of its month", "2017-07-01T00:00:00Z",
                         "2017-07-14T02:40:00Z")),
    # 5 digits: +-14 h, so the day's midnight, UTC
    "handheld-data1-1": ("1.4955e+11", 1_495_497_600, 1_495_500_000, "2017-05-23",
                         ("±14 h", "the midnight (UTC) of its day", "2017-05-23T00:00:00Z",
                          "2017-05-23T00:40:00Z")),
}


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("clock")
    for seq_id, (cell, *_) in CASES.items():
        scene, data, k = seq_id.split("-")
        for f in write_pair(base / "root", f"{scene}/{data}", int(k), n=N):
            f.write_text(f.read_text().replace("1.4955e+11", cell))
    assert not pipeline.ingest(base / "root", base / "lake").failed
    return base / "lake"


def _meta(log: Path) -> dict[str, str]:
    return logs.info(log).record(names.METADATA_SEQUENCE)


@pytest.mark.parametrize("seq_id", sorted(CASES))
def test_a_coarse_date_starts_the_log_at_a_round_instant(lake, seq_id):
    cell, start_s, file_s, date, words = CASES[seq_id]
    log = logs.log_path(lake, seq_id)
    t = pq.read_table(tables.samples_path(lake, seq_id))["t_ns"].to_numpy()
    # the tables and the log on one clock, from the round instant, 10 ms a sample exactly
    assert t[0] == start_s * S
    assert np.array_equal(t - t[0], np.arange(N) * names.SYN_PERIOD_NS)
    imu = logs.read_all(log).topic(names.TOPIC_IMU)
    assert np.array_equal(np.sort(np.asarray(imu.log_time)), t)
    meta = _meta(log)
    assert meta[names.START_NS_KEY] == str(start_s * S)
    assert meta[names.START_NS_FILE_KEY] == str(file_s * S)  # nothing the file said is lost
    assert meta[names.START_DATE_KEY] == date
    for w in words:
        assert w in meta[names.TIME_NOTE_KEY]


@pytest.mark.parametrize("seq_id", sorted(CASES))
def test_info_says_the_date_not_a_moment(lake, seq_id, capsys):
    cell, start_s, file_s, date, words = CASES[seq_id]
    log = logs.log_path(lake, seq_id)
    capsys.readouterr()
    assert cli.main(["info", str(log)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith(f"time  date {date} ({words[0]}), log time from {words[2]}, ")
    assert lines[2].strip() == _meta(log)[names.TIME_NOTE_KEY]
    assert cli.main(["info", str(log), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["time"]
    assert (got["date"], got["start_ns"], got["start_ns_file"]) == (date, start_s * S, file_s * S)
    assert got["rounded_to"] == ("month" if date.count("-") == 1 else "day")
    assert got["precision_s"] == (5_000_000 if cell == "1.50E+11" else 50_000)
