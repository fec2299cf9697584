"""riotlog.ingest.format: the date a syn/ file's column 0 gives, exactly and with its precision."""

from __future__ import annotations

import pytest

from riotlog.ingest import format as fmt
from riotlog.lake import recording
from riotlog.schemas import names

S = names.NS_PER_S


@pytest.mark.parametrize("cell, start_s, precision_s", [
    ("1.4955e+11", 1_495_500_000, 50_000),  # 5 digits: +-14 h
    ("1.5011e+11", 1_501_100_000, 50_000),
    ("1.50E+11", 1_500_000_000, 5_000_000),  # 3 digits (the spreadsheet style): +-58 days
    ("1.501e+11", 1_501_000_000, 500_000),
    ("149550000000", 1_495_500_000, 0.005),  # every digit printed: to the 10 ms unit
], ids=lambda v: str(v))
def test_column_zero_is_the_unix_time_in_10_ms_units(cell, start_s, precision_s):
    start, precision = fmt.syn_start_time(cell)
    assert start == start_s * S  # exact: decimal arithmetic, no float rounding
    assert precision == round(precision_s * S)


@pytest.mark.parametrize("cell, log_start, date", [
    ("1.4955e+11", "2017-05-23T00:00:00Z", "2017-05-23"),  # 00:40, +-14 h: its day
    ("1.4956e+11", "2017-05-24T00:00:00Z", "2017-05-24"),  # 04:26:40
    ("1.5145e+11", "2017-12-28T00:00:00Z", "2017-12-28"),  # 22:26:40: its day, not the next
    ("1.501e+11", "2017-07-25T00:00:00Z", "2017-07-25"),  # 16:26:40, +-6 days: its day
    ("1.50E+11", "2017-07-01T00:00:00Z", "2017-07"),  # 07-14 02:40, +-58 days: its month
    ("1.53E+11", "2018-06-01T00:00:00Z", "2018-06"),  # 06-26 17:20
    ("1.495512e+11", "2017-05-23T04:00:00Z", "2017-05-23T04:00Z"),  # 04:00, +-8 min: minute
    ("149550000000", "2017-05-23T00:40:00Z", "2017-05-23T00:40:00.000000000Z"),  # 10 ms: kept
], ids=lambda v: str(v))
def test_a_coarse_date_starts_the_log_at_a_round_instant(cell, log_start, date):
    start, precision = fmt.syn_start_time(cell)
    rounded = recording.round_start(start, precision)
    assert recording.rfc3339(rounded, short=True) == log_start
    assert 0 <= start - rounded < 31 * 86_400 * S  # down, by less than a month
    assert recording.start_date(rounded, precision) == date


@pytest.mark.parametrize("cell", ["0", "0.0", "", "-1.4955e+11", "nan", "inf", "x",
                                  "9.4955e+11", "1e30"])  # past int64 ns: a mistyped digit
def test_a_cell_that_dates_nothing(cell):
    assert fmt.syn_start_time(cell) is None


def test_the_first_dated_cell_skips_zero_padding():
    raw = b"0,0,0\n0,1,2\n1.5145e+11,3,4\n1.5145e+11,5,6\n"
    assert fmt.first_time_cell(raw) == "1.5145e+11"
    assert fmt.first_time_cell(b"0,1\n0,2\n") is None
    # a UTF-8 byte order mark before the first line (the CSV reader skips it too)
    assert fmt.first_time_cell(b"\xef\xbb\xbf" + raw) == "1.5145e+11"
    assert fmt.first_time_cell(b"\xef\xbb\xbf1.4955e+11,1\n") == "1.4955e+11"
