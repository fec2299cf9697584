"""The OxIOD reader: discovery of sequences, and the strict CSV reader."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from riotlog.errors import InputError
from riotlog.ingest import oxiod
from tests.helpers.raw import write_pair


def test_discovery_ids_metadata_and_skips(tmp_path):
    root = tmp_path / "any root name"
    write_pair(root, "handheld/data1", 2)
    write_pair(root, "multi users/user3", 4)
    write_pair(root, "multi devices/iPhone 6", 1)
    write_pair(root, "deeper/slow walking/data1", 1)
    (root / "multi users/user3/syn/Readme.txt").write_text("1-2: handheld, 3-5: pocket, 6-7: handbag\n")
    (root / "handheld/Train.txt").write_text("data1/syn/imu2.csv\n")
    (root / "handheld/data1/raw").mkdir()
    write_pair(root, "multi devices/nexus 5", 1)
    write_pair(root, "large scale/floor1", 1)
    found = oxiod.discover(root)
    by_id = {s.seq_id: s for s in found.sequences}
    # nexus 5 and large scale are read (large scale pairs imuK with tangoK)
    assert sorted(by_id) == ["handheld-data1-2", "large_scale-floor1-1",
                             "multi_devices-iphone_6-1", "multi_devices-nexus_5-1",
                             "multi_users-user3-4", "slow_walking-data1-1"]
    assert by_id["large_scale-floor1-1"].vicon_path.name == "tango1.csv"
    assert by_id["large_scale-floor1-1"].gt_source == "tango"
    assert by_id["multi_devices-nexus_5-1"].layout == "android"
    u = by_id["multi_users-user3-4"]
    assert (u.user, u.attachment, u.activity, u.device) == ("user3", "pocket", "walking", "iPhone 7")
    d = by_id["multi_devices-iphone_6-1"]
    assert (d.device, d.user) == ("iPhone 6", "user1")
    h = by_id["handheld-data1-2"]
    assert (h.scene, h.attachment, h.rel_dir, h.index) == ("handheld", "handheld", "handheld/data1", 2)
    reasons = " ".join(s.reason for s in found.skipped)
    assert len(found.skipped) == 1
    assert "raw/" in reasons
    assert "any root name" not in " ".join(by_id)
    # pointing above the root, or at a folder with no scene name, still gives sensible ids
    assert {s.seq_id for s in oxiod.discover(tmp_path).sequences} == set(by_id)
    other = tmp_path / "mine"
    write_pair(other, "walk a", 3)
    assert [s.seq_id for s in oxiod.discover(other).sequences] == ["walk_a-3"]


def test_missing_partner_is_kept_so_that_it_is_reported(tmp_path):
    imu, vi = write_pair(tmp_path, "handheld/data1", 1)
    vi.unlink()
    [s] = oxiod.discover(tmp_path).sequences
    with pytest.raises(InputError, match=r"vi1\.csv: missing file"):
        oxiod.read_bytes(s.vicon_path)


def _bad(tmp_path: Path, text: bytes) -> str:
    p = tmp_path / "imu1.csv"
    p.write_bytes(text)
    with pytest.raises(InputError) as e:
        oxiod.read_csv(p, 3)
    message = str(e.value)
    assert "\n" not in message and message.startswith(str(p))
    return message


GOOD = b"1,2,3\n4,5,6\n"


@pytest.mark.parametrize("text, expected", [
    (b"", r"imu1.csv: empty file"),
    (b"1,2,3\n4,5\n6,7,8\n", r"imu1.csv:2: 2 columns, expected 3"),
    (b"1,2,3\n4,5,6,7\n", r"imu1.csv:2: 4 columns, expected 3"),
    (b"1,2,3\n4,abc,6\n", r"imu1.csv:2: column 2: 'abc' is not a number"),
    (b"1,2,3\n4,nan,6\n", r"imu1.csv:2: column 2: 'nan', expected a finite number"),
    (b"1,2,3\n4,5,-inf\n", r"imu1.csv:2: column 3: '-inf', expected a finite number"),
    (b"1,2,3\n4,5,6\n7,8", r"imu1.csv:3: truncated last line"),
    (b"1,2,3\n\xff\xfe,5,6\n", r"imu1.csv:2: not UTF-8 text"),
    (b"1,2,3\n\x00\x01\x02\n", r"imu1.csv:2: binary data"),
    (b"1,2,3\n\n4,5,6\n", r"imu1.csv:2: 1 columns, expected 3"),
])
def test_bad_input_names_file_line_and_expectation(tmp_path, text, expected):
    import re

    assert re.search(expected, _bad(tmp_path, text))


def test_unreadable_file(tmp_path):
    if os.geteuid() == 0:
        p = tmp_path / "imu1.csv"
        p.mkdir()  # root reads any file: a folder in its place is unreadable as a file
    else:
        p = tmp_path / "imu1.csv"
        p.write_bytes(GOOD)
        p.chmod(0)
    with pytest.raises(InputError, match=r"imu1.csv: (cannot read|is a folder)"):
        oxiod.read_bytes(p)


def _format(v: float, style: int) -> str:
    return (f"{v:.5g}", f"{v:.4e}", f"{v:.4E}", repr(v))[style]


rows = st.lists(
    st.lists(st.tuples(st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False),
                       st.integers(0, 3)), min_size=5, max_size=5),
    min_size=1, max_size=40)


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=rows)
def test_reader_reads_every_row_in_any_number_style(tmp_path, rows):
    text = "".join(",".join(_format(v, s) for v, s in r) + "\n" for r in rows)
    p = tmp_path / "vi1.csv"
    p.write_text(text)
    got = oxiod.read_csv(p, 5)
    expected = np.array([[float(_format(v, s)) for v, s in r] for r in rows])
    assert got.shape == (len(rows), 5)
    assert np.array_equal(got, expected)


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=rows, bad_row=st.integers(0, 39), cut=st.integers(1, 4))
def test_reader_finds_the_line_with_a_missing_cell(tmp_path, rows, bad_row, cut):
    bad_row %= len(rows)
    lines = [",".join(_format(v, s) for v, s in r) for r in rows]
    lines[bad_row] = ",".join(lines[bad_row].split(",")[:cut])
    p = tmp_path / "vi1.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"vi1.csv:{bad_row + 1}: {cut} columns, expected 5"):
        oxiod.read_csv(p, 5)
