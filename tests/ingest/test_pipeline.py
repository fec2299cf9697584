"""riotlog ingest end to end: real files and small trees in, logs and tables checked with
their real readers (mcap with CRCs, DuckDB, polars, pyarrow)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from datetime import datetime, timezone
from decimal import Decimal
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from riotlog import atomic
from riotlog.lake import logs
from riotlog.lake import tables
from riotlog.ingest import format as fmt
from riotlog.ingest import oxiod, pipeline
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from tests.helpers.raw import imu_rows, write_pair, write_rows


def _riotlog(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "riotlog.app.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def _hidden(lake: Path) -> list[Path]:
    """Hidden files and folders left in the lake, but for its lock files."""
    return [p for p in lake.rglob(".*") if names.LAKE_LOCKS not in p.relative_to(lake).parts]


def _log_start_ns(imu_path: Path) -> tuple[int, int]:
    """(the log's first sample time, the file's own) in unix ns: the file's column 0 is the
    unix time in 10 ms units, printed with 3 to 5 significant digits (+-58 days to +-14 h),
    so the log starts at the first of that month, 00:00 UTC (3 digits), or at that day's
    midnight, UTC (4 or 5)."""
    cell = Decimal(imu_path.read_text().split(",", 1)[0])
    digits = len(cell.as_tuple().digits)
    assert 3 <= digits <= 5, cell
    file_ns = int(cell * fmt.SYN_TIME_UNIT_NS)
    day = datetime.fromtimestamp(file_ns // names.NS_PER_S, tz=timezone.utc).replace(
        hour=0, minute=0, second=0)
    start = day.replace(day=1) if digits == 3 else day
    return int(start.timestamp()) * names.NS_PER_S, file_ns


def check_lake_against_sources(root: Path, lake: Path) -> None:
    """Every CSV row is in the samples table and in /imu, values equal after conversion;
    logs read back with CRCs; attachments are byte-identical to the sources."""
    import duckdb
    import polars as pl

    found = oxiod.discover(root)
    seqs = {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}
    assert set(seqs) == {s.seq_id for s in found.sequences}
    con = duckdb.connect()
    counts = dict(con.execute(
        f"select seq_id, count(*) from read_parquet('{lake}/tables/samples/*.parquet') group by 1"
    ).fetchall())
    for src in found.sequences:
        imu = oxiod.read_csv(src.imu_path, 16)
        vi = oxiod.read_csv(src.vicon_path, 9)
        n = imu.shape[0]
        assert counts[src.seq_id] == n == seqs[src.seq_id]["n_samples"]
        s = pl.read_parquet(tables.samples_path(lake, src.seq_id))
        assert s["sample"].to_list() == list(range(n))
        # the samples table is on the log's clock: its t_ns joins the log's messages; the
        # recording's date rounded down to what the file's digits can say, then 10 ms a row
        start, file_start = _log_start_ns(src.imu_path)
        assert s["t_ns"].to_list() == [start + k * names.SYN_PERIOD_NS for k in range(n)]
        f32 = np.float32
        assert np.array_equal(s.select("gyro_x", "gyro_y", "gyro_z").to_numpy(), imu[:, 4:7].astype(f32))
        acc = (-(imu[:, 7:10] + imu[:, 10:13]) * names.G).astype(f32)
        assert np.array_equal(s.select("acc_x", "acc_y", "acc_z").to_numpy(), acc)
        assert np.array_equal(s.select("mag_x", "mag_y", "mag_z").to_numpy(), imu[:, 13:16].astype(f32))
        assert np.array_equal(s.select("pos_x", "pos_y", "pos_z").to_numpy(), vi[:, 2:5])
        q = vi[:, [8, 5, 6, 7]] * np.where(vi[:, 8:9] < 0, -1.0, 1.0)
        assert np.array_equal(s.select("quat_w", "quat_x", "quat_y", "quat_z").to_numpy(), q)
        log = lake / seqs[src.seq_id]["log_path"]
        with open(log, "rb") as fh:
            r = make_reader(fh, validate_crcs=True)
            summary = r.get_summary()
            gyro, poses = [], []
            for schema, channel, m in r.iter_messages(topics=[names.TOPIC_IMU, names.TOPIC_GT_POSE]):
                msg = ch.decoder(schema.name, schema.data)(m.data)
                # log time: the recording's rounded date from column 0, + 10 ms a row
                assert msg.timestamp.seconds * names.NS_PER_S + msg.timestamp.nanos == m.log_time
                if channel.topic == names.TOPIC_IMU:
                    assert m.log_time == start + msg.sample * names.SYN_PERIOD_NS
                    v = msg.angular_velocity
                    gyro.append((v.x, v.y, v.z))
                else:
                    p = msg.pose.position
                    poses.append((p.x, p.y, p.z))
            assert np.array_equal(np.array(gyro, dtype=f32), imu[:, 4:7].astype(f32))
            assert np.array_equal(np.array(poses), vi[:, 2:5])
            atts = {a.name: a.data for a in r.iter_attachments()}
            assert atts == {src.imu_path.name: src.imu_path.read_bytes(),
                            src.vicon_path.name: src.vicon_path.read_bytes()}
            [meta] = [m for m in r.iter_metadata() if m.name == names.METADATA_SEQUENCE]
            assert meta.metadata["seq_id"] == src.seq_id
            assert (meta.metadata[names.START_NS_KEY], meta.metadata[names.START_NS_FILE_KEY]) \
                == (str(start), str(file_start))
            counts_by_topic = {summary.channels[c].topic: k
                               for c, k in summary.statistics.channel_message_counts.items()}
            assert counts_by_topic[names.TOPIC_IMU] == n
        w = pq.read_table(tables.windows_path(lake, src.seq_id))
        starts = np.array([s for s in range(0, n, 50) if s + 100 <= n], dtype=np.int64)  # full
        assert w.num_rows == len(starts) == seqs[src.seq_id]["n_windows"]
        assert w.column("start").to_pylist() == starts.tolist()
        if len(starts):  # a window's values are the samples table's rows from its start
            k = len(starts) // 2
            got = tables.gather_windows(
                tables.read_window_values(lake, src.seq_id, ("imu",))["imu"], starts, 100)
            expected = np.concatenate([imu[:, 4:7], acc.astype(np.float64), imu[:, 13:16]], 1)
            assert np.array_equal(got[k], expected[starts[k]:starts[k] + 100].astype(f32))


def test_real_sample_end_to_end(oxiod_sample, tmp_path):
    lake = tmp_path / "lake"
    report = pipeline.ingest(oxiod_sample, lake, jobs=2)
    assert not report.failed and report.count(pipeline.STATUS_INGESTED) == 4
    check_lake_against_sources(oxiod_sample, lake)
    seqs = tables.read_sequences(lake).to_pylist()
    # the figures OXIOD.md gives for the real files
    assert all(11 <= r["imu_duplicates"] <= 30 for r in seqs)
    assert 500 < sum(r["distance_m"] for r in seqs) < 600


def test_tiny_tree_end_to_end_and_rerun_skips_unchanged(tiny_tree, tmp_path):
    lake = tmp_path / "lake"
    first = pipeline.ingest(tiny_tree, lake)
    assert first.count(pipeline.STATUS_INGESTED) == 3
    check_lake_against_sources(tiny_tree, lake)
    log = lake / "logs" / "handheld-data1-1.mcap"
    before = log.stat().st_mtime_ns
    again = pipeline.ingest(tiny_tree, lake)
    assert again.count(pipeline.STATUS_UNCHANGED) == 3
    assert log.stat().st_mtime_ns == before
    # a changed source is rebuilt, the others are not
    write_rows(tiny_tree / "handheld/data1/syn/imu2.csv", imu_rows(300, seed=9))
    third = pipeline.ingest(tiny_tree, lake)
    assert [r.seq_id for r in third.results if r.status == pipeline.STATUS_INGESTED] == [
        "handheld-data1-2"]
    forced = pipeline.ingest(tiny_tree, lake, force=True)
    assert forced.count(pipeline.STATUS_INGESTED) == 3
    check_lake_against_sources(tiny_tree, lake)


def test_window_and_stride_are_parameters(tiny_tree, tmp_path):
    lake = tmp_path / "lake"
    pipeline.ingest(tiny_tree, lake, window=50, stride=25)
    w = pq.read_table(tables.windows_path(lake, "handheld-data1-1"))
    assert w.num_rows == 11  # starts 0, 25, ..., 250: each a full 50 of the 300 samples
    assert w.schema.metadata[b"window"] == b"50"


def _set_cell(path: Path, line: int, column: int, text: str) -> None:
    """Replace one cell (0-based line and column) of a CSV file."""
    lines = path.read_text().split("\n")
    cells = lines[line].split(",")
    cells[column] = text
    lines[line] = ",".join(cells)
    path.write_text("\n".join(lines))


BAD_CASES = {
    "columns": (lambda p: p.write_text("1,2,3\n"), r"imu1.csv:1: 3 columns, expected 16"),
    "not_numeric": (lambda p: p.write_text(p.read_text().replace("0.0", "x", 1)), "is not a number"),
    "nan": (lambda p: p.write_text("nan," + p.read_text().split(",", 1)[1]), "expected a finite number"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:-7]), "truncated last line"),
    "empty": (lambda p: p.write_bytes(b""), "empty file"),
    "binary": (lambda p: p.write_bytes(b"\x00\x01" * 50), "binary data"),
    "non_utf8": (lambda p: p.write_bytes(b"\xe9t\xe9,1\n"), "not UTF-8"),
    "partner": (lambda p: p.with_name("vi1.csv").unlink(), "vi1.csv: missing file"),
    "huge": (lambda p: _set_cell(p, 1, 0, "1e300"), "imu1.csv:2: column 1: 1e+300 is out of range"),
    "huge_negative": (lambda p: _set_cell(p, 3, 5, "-1e20"),
                      "imu1.csv:4: column 6: -1e+20 is out of range"),
    "lengths": (lambda p: write_rows(p, imu_rows(290)), "vi1.csv:291: 300 rows but imu1.csv has 290"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_fails_its_sequence_only_with_one_line(case, tiny_tree, tmp_path):
    spoil, expected = BAD_CASES[case]
    spoil(tiny_tree / "handheld/data1/syn/imu1.csv")
    lake = tmp_path / "lake"
    r = _riotlog("ingest", str(tiny_tree), "--lake", str(lake))
    assert r.returncode == 1, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("riotlog: error:")]
    assert len(errors) == 1 and expected in errors[0], r.stderr
    syn = tiny_tree / "handheld/data1/syn"
    assert errors[0].startswith((f"riotlog: error: {syn / 'imu1.csv'}",
                                 f"riotlog: error: {syn / 'vi1.csv'}")), errors[0]  # the file
    assert "Traceback" not in r.stderr
    assert "2 ingested, 0 unchanged, 1 failed" in r.stdout
    assert sorted(p.name for p in (lake / "logs").iterdir()) == [
        "handheld-data1-2.mcap", "slow_walking-data1-1.mcap"]
    assert not _hidden(lake)


@pytest.mark.parametrize("rows_per_commit, commits", [(1000, 6), (2, 3)])
def test_the_sequences_table_is_committed_less_often_as_it_grows(tmp_path, monkeypatch,
                                                                   rows_per_commit, commits):
    """After every sequence while the table is small; past ROWS_PER_COMMIT rows after every
    1 + rows // ROWS_PER_COMMIT (2: after the 1st, the 3rd, then at the end): its rewrite
    costs time in its rows. Every row is there at the end."""
    root = tmp_path / "root"
    for k in range(1, 7):
        write_pair(root, "handheld/data1", k, n=400, seed=k)
    monkeypatch.setattr(pipeline, "ROWS_PER_COMMIT", rows_per_commit)
    written: list[int] = []
    write = tables.write_sequences
    monkeypatch.setattr(tables, "write_sequences",
                        lambda lake, rows: (written.append(len(rows)), write(lake, rows))[1])
    report = pipeline.ingest(root, tmp_path / "lake")
    assert report.count(pipeline.STATUS_INGESTED) == 6
    assert len(written) == commits and written[-1] == 6, written
    assert len(tables.read_sequences(tmp_path / "lake")) == 6


def test_killed_ingest_leaves_no_partial_file_and_the_next_run_completes(tmp_path):
    """Killed (SIGKILL, or SIGINT) at its k-th atomic write, for writes spread over the
    run: what is visible is complete and readable, and the next run completes the lake."""
    root = tmp_path / "root"
    for k in range(1, 5):
        write_pair(root, "handheld/data1", k, n=2000, seed=k)
    lake = tmp_path / "lake"
    for at, sig in ((1, ""), (4, ":INT"), (6, ""), (11, "")):
        r = subprocess.run([sys.executable, "-m", "riotlog.app.cli", "ingest", str(root),
                            "--lake", str(lake), "--force"], capture_output=True, text=True,
                           timeout=120, env={**os.environ, atomic.KILL_AT_ENV: f"{at}{sig}"})
        if sig:  # interrupted: says so, exit status 130, nothing half-written
            assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr
        else:
            assert r.returncode == -signal.SIGKILL, r.stderr
        visible = [p for p in lake.rglob("*") if p.is_file()
                   and not any(part.startswith(".") for part in p.relative_to(lake).parts)]
        for p in visible:
            if p.suffix == ".mcap":
                logs.info(p)  # complete and valid, or not there at all
            else:
                pq.read_table(p)
        done = {r["seq_id"] for r in tables.read_sequences(lake).to_pylist()}
        assert len(done) < 4
    r = _riotlog("ingest", str(root), "--lake", str(lake))
    assert r.returncode == 0, r.stderr
    assert not _hidden(lake)
    check_lake_against_sources(root, lake)


def test_ctrl_c_of_a_parallel_ingest_is_one_line_and_the_next_run_completes(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, the workers too: the ingest
    still says so in one line (a worker that took the interrupt printed its traceback) and
    exits 130, and the next run completes the lake."""
    import time

    root = tmp_path / "root"
    for k in range(1, 25):
        write_pair(root, "handheld/data1", k, n=3000, seed=k)
    lake = tmp_path / "lake"
    p = subprocess.Popen([sys.executable, "-m", "riotlog.app.cli", "ingest", str(root),
                          "--lake", str(lake), "--jobs", "2"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list((lake / names.LAKE_LOGS).glob("*.mcap")):  # the workers are at work
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.01)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, err
    assert err.splitlines() == ["riotlog: interrupted: run the same command again to finish"]
    done = {r["seq_id"] for r in tables.read_sequences(lake).to_pylist()}
    assert len(done) < 24  # it did stop
    r = _riotlog("ingest", str(root), "--lake", str(lake))
    assert r.returncode == 0, r.stderr
    assert not _hidden(lake)
    check_lake_against_sources(root, lake)


def test_synth_output_end_to_end_and_logs_grow_linearly(tmp_path):
    from riotlog.ingest import synth

    short, long = tmp_path / "short", tmp_path / "long"
    synth.synthesize(short, seed=3, sequences=2, minutes=0.5)
    synth.synthesize(long, seed=3, sequences=2, minutes=2.0)
    sizes = {}
    for root in (short, long):
        lake = tmp_path / f"lake-{root.name}"
        report = pipeline.ingest(root, lake)
        assert not report.failed
        check_lake_against_sources(root, lake)
        seqs = tables.read_sequences(lake).to_pylist()
        # the log without its attachments (the CSV sources), per sample
        sizes[root.name] = sum(r["log_bytes"] for r in seqs) - sum(
            p.stat().st_size for p in root.rglob("*.csv") if p.name.startswith(("imu", "vi")))
        sizes[root.name] /= sum(r["n_samples"] for r in seqs)
    assert 0.8 < sizes["long"] / sizes["short"] < 1.2, sizes
