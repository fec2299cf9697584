"""``riotlog infer`` as users run it: two at once on one lake, and killed at any write.

Each run is a real ``riotlog infer`` process; logs are read back with the CRC-checked reader
and tables with pyarrow, and each estimates table is compared with its log's channel."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog import atomic
from riotlog.app import estimators
from riotlog.lake import estimates, lock, logs, tables
from riotlog.odometry import infer as infer_module
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from riotlog.schemas.tables import ESTIMATE_COVARIANCE
from tests.helpers.kills import count_writes, kill_at_every_write
from tests.helpers.lakes import make_lake
from tests.helpers.uncertain import NoisyTruth

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def base_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_lake(tmp_path_factory.mktemp("infer"), sequences=3, minutes=0.3, versions=())


@pytest.fixture
def lake(base_lake: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(base_lake, tmp_path / "lake"))


def logs_of(lake: Path) -> list[Path]:
    return sorted((lake / names.LAKE_LOGS).glob("*.mcap"))


def infer(lake: Path, version: str, *extra: str, env: dict | None = None,
          **kw) -> subprocess.Popen:
    """``riotlog infer VERSION`` of every log of ``lake``, as a process of its own."""
    return subprocess.Popen([sys.executable, "-m", "riotlog", "infer", version, "--lake",
                             str(lake), "--log", *map(str, logs_of(lake)), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})},
                            **kw)


def read_line_with(stream, text: str, deadline_s: float = 120) -> str:
    """The first line of ``stream`` holding ``text`` (fails after ``deadline_s``)."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        ready, _, _ = select.select([stream], [], [], end - time.monotonic())
        if ready:
            line = stream.readline()
            if not line:
                break
            if text in line:
                return line
    raise AssertionError(f"no line with {text!r}")


def decode_covariances(msgs) -> np.ndarray:
    """(n, 3, 3) of a riotlog.PositionCovariance channel read by the mcap package's reader,
    message by message with protobuf's own decoder (not the bulk reader under test)."""
    decode = ch.decoder(msgs.schema.name, msgs.schema.data)
    out = np.empty((len(msgs.data), 3, 3))
    for k, raw in enumerate(msgs.data):
        m = decode(raw)
        for a in ESTIMATE_COVARIANCE:
            i, j = "xyz".index(a[0]), "xyz".index(a[1])
            out[k, i, j] = out[k, j, i] = getattr(m, f"cov_{a}_m2")
    return out


def table_matches_log(lake: Path, seq_id: str, version: str) -> bool:
    """The estimates table of (seq_id, version) holds exactly the log's /est/V/pose and, where
    it has one, its /est/V/covariance (at the pose's times)."""
    contents = logs.read_all(logs.log_path(lake, seq_id))
    t, pos, quat = logs.decode_poses(contents.topic(names.topic_est_pose(version)))
    c = contents.topic(names.topic_est_covariance(version))
    cov = None
    if c is not None:
        assert np.array_equal(np.asarray(c.log_time), t)
        cov = decode_covariances(c)
    path = estimates.estimates_path(lake, version, seq_id)
    return path.is_file() and pq.read_table(path).equals(
        estimates.estimates_table(seq_id, t, pos, quat, cov))


def seq_ids(lake: Path) -> list[str]:
    return tables.read_sequences(lake)["seq_id"].to_pylist()


def test_two_infers_at_once_keep_both_versions_in_every_log_and_table(lake):
    """Both runs read every log before either writes (the lake is held until both wait);
    each then writes under the lock, reading the logs again: neither version is lost."""
    with lock.lake_locked(lake, "the test"):
        runs = {v: infer(lake, v) for v in ("stationary", "pdr")}
        for v, p in runs.items():
            line = read_line_with(p.stderr, "waiting for")
            assert line.strip() == (f"riotlog: waiting for pid {os.getpid()} (the test) to "
                                    f"release {lock.lake_lock_path(lake)}")
        refused = infer(lake, "strapdown", "--no-wait")
        _, err = refused.communicate(timeout=120)
        assert refused.returncode == 2
        assert err.splitlines() == [f"riotlog: error: {lock.lake_lock_path(lake)}: held by pid "
                                    f"{os.getpid()} (the test); not waiting (--no-wait)"]
    for v, p in runs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    for seq_id in seq_ids(lake):
        log = logs.log_path(lake, seq_id)
        assert logs.log_versions(log) == ["pdr", "stationary"]
        for v in ("pdr", "stationary"):
            assert table_matches_log(lake, seq_id, v)
    assert "strapdown" not in logs.log_versions(log)


def test_killed_at_any_write_logs_keep_old_or_new_and_the_next_run_repairs(lake, tmp_path,
                                                                           monkeypatch):
    """``pdr`` into a lake holding ``stationary``; per sequence infer writes a journal entry,
    the log, then the table. Killed (SIGKILL) at every write such a run makes (counted by a
    run in this process; a kill point past the last is never reached), each on a copy of the
    lake: every log reads back, ``stationary`` untouched, ``pdr`` whole or absent, no table
    without its log's ``pdr`` or different from it; the next run says it repaired a table
    exactly when one was behind its log, and leaves logs and tables consistent. Then killed
    before the first table is renamed into place (write 3) and, in a run that starts by
    repairing that table (write 1), before the second log is (write 6)."""
    import shutil

    estimators.infer("stationary", lake, log_paths=logs_of(lake), log=None)
    before = {s: logs.read_all(logs.log_path(lake, s)).topic(names.topic_est_pose("stationary")).data
              for s in seq_ids(lake)}

    def check(at: Path) -> bool:
        """The invariants after a kill; whether a table is behind its log's ``pdr``."""
        behind = False
        for s in seq_ids(at):
            contents = logs.read_all(logs.log_path(at, s))  # CRCs checked
            assert contents.topic(names.topic_est_pose("stationary")).data == before[s]
            pdr = contents.topic(names.topic_est_pose("pdr"))
            assert pdr is None or len(pdr.data) == len(before[s])
            table = estimates.estimates_path(at, "pdr", s)
            if pdr is None:
                assert not table.exists(), s
            elif not table_matches_log(at, s, "pdr"):
                assert not table.exists(), s
                behind = True
        return behind

    def consistent(at: Path) -> None:
        for s in seq_ids(at):
            assert logs.log_versions(logs.log_path(at, s)) == ["pdr", "stationary"]
            for v in ("pdr", "stationary"):
                assert table_matches_log(at, s, v)
        assert not list((at / names.LAKE_JOURNAL).iterdir())
        assert not list(at.rglob(f"*{atomic.TMP_MARK}*"))

    counted = Path(shutil.copytree(lake, tmp_path / "counted"))
    n = count_writes(monkeypatch,
                     lambda: estimators.infer("pdr", counted, log_paths=logs_of(counted), log=None))
    assert n == 3 * len(seq_ids(lake))  # a journal entry, a log, a table each

    def run_killed(copy: Path, env: dict) -> tuple[int, str]:
        p = infer(copy, "pdr", env=env)
        _, err = p.communicate(timeout=300)
        return p.returncode, err

    def after_kill(copy: Path, at: int) -> None:
        behind = check(copy)
        said: list[str] = []
        estimators.infer("pdr", copy, log_paths=logs_of(copy), log=said.append)
        assert any("removed" in line and "temporary files" in line for line in said), at
        assert any("repaired" in line for line in said) is behind, (at, said)

    kill_at_every_write(lake, tmp_path, n, run_killed, after_kill, consistent)

    first = seq_ids(lake)[0]
    for at, says_repaired in ((3, False), (6, True)):
        p = infer(lake, "pdr", env={atomic.KILL_AT_ENV: str(at)})
        out, err = p.communicate(timeout=300)
        assert p.returncode == -9, err
        assert ("repaired" in out) is says_repaired, out
        assert check(lake) is (at == 3)  # at 6: the first two sequences whole, the third absent
        if at == 3:  # the first log has pdr, its table does not: the journal says so
            assert "pdr" in logs.log_versions(logs.log_path(lake, first))
            assert not estimates.estimates_path(lake, "pdr", first).exists()
            assert len(list((lake / names.LAKE_JOURNAL).glob("*.json"))) == 1
    said = []
    estimators.infer("pdr", lake, log_paths=logs_of(lake), log=said.append)
    assert any("removed" in line and "temporary files" in line for line in said)  # kills' temps
    check(lake)
    consistent(lake)


def test_killed_at_any_write_the_covariance_goes_with_its_pose(lake, tmp_path, monkeypatch):
    """An estimator with a covariance (the stand-in of known sigma) into a lake holding
    ``stationary``, killed (SIGKILL) at every write of its run (each on a copy): in every log
    ``/est/noisy/pose`` and ``/est/noisy/covariance`` are both there, one a sample at the same
    times, or neither; no table without its log's covariance, or different from it; the next
    run repairs a table behind its log with its covariance columns and leaves all consistent."""
    import shutil

    estimators.infer("stationary", lake, log_paths=logs_of(lake), log=None)
    v = "noisy"

    def run(at_lake: Path, env: dict) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "tests.helpers.uncertain", str(at_lake), v],
                              cwd=REPO, capture_output=True, text=True, timeout=300,
                              env={**os.environ, **env})

    def check(at: Path) -> bool:
        behind = False
        for s in seq_ids(at):
            contents = logs.read_all(logs.log_path(at, s))  # CRCs checked
            pose = contents.topic(names.topic_est_pose(v))
            cov = contents.topic(names.topic_est_covariance(v))
            assert (pose is None) == (cov is None), (at, s)
            table = estimates.estimates_path(at, v, s)
            if pose is None:
                assert not table.exists(), s
                continue
            assert np.array_equal(np.asarray(cov.log_time), np.asarray(pose.log_time))
            assert (decode_covariances(cov)[1:] > -1).all() and len(cov.data) == len(pose.data)
            if not table_matches_log(at, s, v):
                assert not table.exists(), s
                behind = True
        return behind

    def consistent(at: Path) -> None:
        for s in seq_ids(at):
            assert logs.log_versions(logs.log_path(at, s)) == [v, "stationary"]
            for version in (v, "stationary"):
                assert table_matches_log(at, s, version)
            assert pq.read_table(estimates.estimates_path(at, v, s))["cov_xx"].null_count == 0
        assert not list((at / names.LAKE_JOURNAL).iterdir())
        assert not list(at.rglob(f"*{atomic.TMP_MARK}*"))

    counted = Path(shutil.copytree(lake, tmp_path / "counted"))
    n = count_writes(monkeypatch, lambda: infer_module.infer(
        NoisyTruth(v), counted, log_paths=logs_of(counted), log=None))
    consistent(counted)
    assert n == 3 * len(seq_ids(lake))  # a journal entry, a log, a table each

    def run_killed(copy: Path, env: dict) -> tuple[int, str]:
        p = run(copy, env)
        return p.returncode, p.stderr

    def after_kill(copy: Path, at: int) -> None:
        behind = check(copy)
        said: list[str] = []
        infer_module.infer(NoisyTruth(v), copy, log_paths=logs_of(copy), log=said.append)
        assert any("repaired" in line for line in said) is behind, (at, said)

    kill_at_every_write(lake, tmp_path, n, run_killed, after_kill, consistent)
