"""Fuzzing the commands that read logs with corrupted and truncated MCAP files (hypothesis,
bounded): ``info``, ``infer``, ``eval`` and ``replay`` each fail in one line (exit status 2)
and change nothing in the lake or beside it. ``export`` reads only the chunks of the channel
it exports (each CRC-checked): it fails in one line, or, where the damage lies in chunks it
does not read, writes exactly what it writes from the intact log."""

from __future__ import annotations

import contextlib
import hashlib
import io
import shutil
import threading
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from riotlog.app import cli
from riotlog.errors import RiotlogError
from riotlog.lake import logs
from riotlog.schemas import names
from riotlog.view import replay
from tests.helpers.lakes import make_lake, seq_ids


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_lake(tmp_path_factory.mktemp("fuzz-logs"), sequences=2, minutes=0.2,
                     versions=("stationary",))


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` and its hash, but for lock files (a lock taken names its
    holder in the file, even by a command that then fails)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*"))
            if p.is_file() and names.LAKE_LOCKS not in p.parts}


def run(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(list(argv))
    return code, err.getvalue()


@st.composite
def corruptions(draw):
    kind = draw(st.sampled_from(["truncate", "flip", "zeros", "cut_middle"]))
    at = draw(st.floats(0, 1, exclude_max=True))
    value = draw(st.integers(1, 255))

    def corrupt(data: bytes) -> bytes:
        i = int(at * len(data))
        if kind == "truncate":
            return data[:i]
        if kind == "flip":
            return data[:i] + bytes([data[i] ^ value]) + data[i + 1:]
        if kind == "zeros":
            return data[:i] + bytes(min(value, len(data) - i)) + data[i + value:]
        return data[:i] + data[i + value:]  # bytes taken out of the middle
    return kind, corrupt


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(corruption=corruptions())
def test_corrupt_logs_get_one_line_errors_and_change_nothing(lake, tmp_path, corruption):
    _, corrupt = corruption
    good, bad = (logs.log_path(lake, s) for s in seq_ids(lake))
    original = bad.read_bytes()
    exports = {"gt": tmp_path / "gt-intact.tum", "stationary": tmp_path / "st-intact.tum"}
    for version, path in exports.items():
        assert run("export", str(bad), "--version", version, str(path))[0] == 0
    bad.write_bytes(corrupt(original))
    try:
        try:
            logs.read_all(bad)
            assume(False)  # still a valid log (bytes nobody reads): nothing to refuse
        except RiotlogError:
            pass
        before = snapshot(lake.parent)
        out = tmp_path / "out"
        for argv in (["info", str(bad)], ["info", "--json", str(bad)],
                     ["infer", "pdr", "--lake", str(lake), "--log", str(good), str(bad)],
                     ["eval", "--lake", str(lake), "--out", str(out / "eval"), "--no-plots"]):
            code, err = run(*argv)
            assert code == 2, (argv, err)
            assert err.count("\n") == 1 and err.startswith(f"riotlog: error: {bad}: "), (argv, err)
        assert not out.exists()
        for version, intact in exports.items():
            target = out / intact.name
            code, err = run("export", str(bad), "--version", version, str(target))
            if code == 0:  # the damage is in chunks this channel does not use
                assert target.read_bytes() == intact.read_bytes(), version
            else:
                assert code == 2 and not target.exists(), (version, err)
                assert err.count("\n") == 1 and err.startswith(f"riotlog: error: {bad}: "), err
        stop = threading.Event()
        stop.set()
        with pytest.raises(RiotlogError) as e:
            replay.serve([good, bad], port=0, stop_event=stop)
        assert str(e.value).startswith(f"{bad}: ") and "\n" not in str(e.value)
        after = snapshot(lake.parent)
        assert after == before, {k for k in set(after) | set(before)
                                 if after.get(k) != before.get(k)}
    finally:
        bad.write_bytes(original)
        shutil.rmtree(tmp_path / "out", ignore_errors=True)  # tmp_path serves every example
