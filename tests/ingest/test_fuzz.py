"""Fuzzing ingest with mutated OxIOD files (hypothesis, bounded): each mutated sequence is
ingested correctly or refused in one line naming the file (and the line, where one line is
wrong); never an exception, never a file of it left in the lake."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from riotlog import atomic
from riotlog.ingest import pipeline
from riotlog.lake import logs, tables
from riotlog.schemas import names
from tests.helpers.raw import write_pair

N_ROWS = 120
SEQ = "handheld-data1-1"


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _join(lines: list[bytes]) -> bytes:
    return b"\n".join(lines)


@st.composite
def mutations(draw):
    """(name, neutral, function bytes -> bytes): neutral mutations change no value."""
    kind = draw(st.sampled_from(["flip", "cut", "drop_col", "add_col", "cell", "crlf", "bom",
                                 "crlf_bom"]))
    row = draw(st.integers(0, N_ROWS - 1))
    if kind == "flip":
        at, bit = draw(st.floats(0, 1, exclude_max=True)), draw(st.integers(0, 7))

        def f(d: bytes) -> bytes:
            b = bytearray(d)
            b[int(at * len(b))] ^= 1 << bit
            return bytes(b)
    elif kind == "cut":
        keep = draw(st.floats(0, 1))

        def f(d: bytes) -> bytes:  # a line cut short, the rest of the file after it
            lines = _lines(d)
            lines[row] = lines[row][: int(keep * len(lines[row]))]
            return _join(lines)
    elif kind in ("drop_col", "add_col"):
        col, every = draw(st.integers(0, 20)), draw(st.booleans())

        def f(d: bytes) -> bytes:
            lines = _lines(d)
            for i in range(len(lines) - 1) if every else [row]:
                cells = lines[i].split(b",")
                if kind == "drop_col":
                    del cells[col % len(cells)]
                else:
                    cells.insert(col % (len(cells) + 1), b"1.5")
                lines[i] = b",".join(cells)
            return _join(lines)
    elif kind == "cell":
        value = draw(st.sampled_from([b"inf", b"-inf", b"Infinity", b"nan", b"1e308", b"-1e308",
                                      b"1e400", b"9" * 400, b"", b" ", b"1,5", b"0x10", b"1e-400",
                                      b"+3", b"1_000"]))
        col = draw(st.integers(0, 20))

        def f(d: bytes) -> bytes:
            lines = _lines(d)
            cells = lines[row].split(b",")
            cells[col % len(cells)] = value
            lines[row] = b",".join(cells)
            return _join(lines)
    else:
        def f(d: bytes) -> bytes:
            if "crlf" in kind:
                d = d.replace(b"\n", b"\r\n")
            if "bom" in kind:
                d = b"\xef\xbb\xbf" + d
            return d
    return kind, kind in ("crlf", "bom", "crlf_bom"), f


def _baseline(tmp: Path) -> dict[str, pl.DataFrame]:
    root = tmp / "root"
    write_pair(root, "handheld/data1", 1, n=N_ROWS, seed=1)
    lake = tmp / "base-lake"
    assert not pipeline.ingest(root, lake).failed
    return {"samples": pl.read_parquet(tables.samples_path(lake, SEQ))}


_BASE: dict[str, pl.DataFrame] = {}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.sampled_from(["imu1.csv", "vi1.csv"]), mutation=mutations())
def test_mutated_oxiod_files_are_ingested_or_refused_in_one_line(which, mutation):
    kind, neutral, mutate = mutation
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not _BASE:
            _BASE.update(_baseline(tmp / "b"))
        root = tmp / "root"
        write_pair(root, "handheld/data1", 1, n=N_ROWS, seed=1)
        path = root / "handheld/data1/syn" / which
        path.write_bytes(mutate(path.read_bytes()))
        lake = tmp / "lake"
        report = pipeline.ingest(root, lake)  # any exception fails the test
        [result] = report.results
        assert not list(lake.rglob(f"*{atomic.TMP_MARK}*"))
        if result.status == pipeline.STATUS_FAILED:
            err = result.error
            assert "\n" not in err
            syn = re.escape(str(root / "handheld/data1/syn"))
            assert re.match(rf"^{syn}/(imu1|vi1)\.csv(:\d+)?: \S", err), err
            assert not logs.log_path(lake, SEQ).exists()
            assert not tables.samples_path(lake, SEQ).exists()
            assert not tables.windows_path(lake, SEQ).exists()
        else:
            assert result.status == pipeline.STATUS_INGESTED, result
            contents = logs.read_all(logs.log_path(lake, SEQ))  # CRC-checked
            samples = pl.read_parquet(tables.samples_path(lake, SEQ))
            assert len(contents.topic(names.TOPIC_IMU).data) == samples.height
            floats = samples.select(pl.col(pl.Float32, pl.Float64)).to_numpy()
            assert not np.isinf(floats).any()  # a huge value is refused, not stored as inf
            if neutral:
                got = pl.read_parquet(tables.samples_path(lake, SEQ))
                assert got.equals(_BASE["samples"]), kind
