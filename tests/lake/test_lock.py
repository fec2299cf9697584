"""riotlog.lake.lock: a second writer waits, saying for whom, or fails at once; a killed
holder frees the lock; a process does not wait for itself."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from riotlog.errors import RiotlogError
from riotlog.lake import lock

HOLD = """
import sys
from pathlib import Path
from riotlog.lake import lock
with lock.locked(Path(sys.argv[1]), "riotlog test-holder"):
    print("held", flush=True)
    sys.stdin.read()  # until the test closes our stdin
"""


#: Takes the lock in another process without waiting: exit status 1 and the error if held.
TRY_LOCK = ("import sys; from pathlib import Path; from riotlog.lake import lock; "
            "lock.locked(Path(sys.argv[1]), 'x', wait=False).__enter__()")


def hold(path: Path) -> subprocess.Popen:
    """Another process holding ``path``'s lock until its stdin is closed."""
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stdout.readline() == "held\n"
    return p


def test_no_wait_fails_in_one_line_naming_the_holder(tmp_path):
    path = lock.lake_lock_path(tmp_path)
    holder = hold(path)
    try:
        with pytest.raises(RiotlogError) as e, lock.locked(path, "second", wait=False):
            pass
        msg = str(e.value)
        assert msg == (f"{path}: held by pid {holder.pid} (riotlog test-holder); not waiting "
                       "(--no-wait)")
    finally:
        holder.communicate("")
    with lock.locked(path, "second", wait=False):  # free again once the holder is gone
        assert path.read_text() == f"pid {os.getpid()} (second)\n"


def test_a_waiter_says_whom_it_waits_for_and_goes_on_when_the_lock_is_free(tmp_path):
    path = lock.lake_lock_path(tmp_path)
    holder = hold(path)
    said: list[str] = []
    waiting = threading.Event()
    got = threading.Event()

    def waiter() -> None:
        def on_wait(line: str) -> None:
            said.append(line)
            waiting.set()

        with lock.locked(path, "waiter", on_wait=on_wait):
            got.set()

    t = threading.Thread(target=waiter)
    t.start()
    assert waiting.wait(60)
    assert not got.is_set()  # still held by the other process
    assert said == [f"riotlog: waiting for pid {holder.pid} (riotlog test-holder) to release {path}"]
    holder.communicate("")  # the holder exits: the waiter gets the lock
    t.join(60)
    assert got.is_set()


def test_a_killed_holder_leaves_the_lock_free(tmp_path):
    path = lock.lake_lock_path(tmp_path)
    holder = hold(path)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert holder.returncode == -signal.SIGKILL
    assert path.read_text() == f"pid {holder.pid} (riotlog test-holder)\n"  # its line is left
    with lock.locked(path, "after", wait=False):  # would raise "held by" were it still held
        assert path.read_text() == f"pid {os.getpid()} (after)\n"
        other = subprocess.run([sys.executable, "-c", TRY_LOCK, str(path)], capture_output=True,
                               text=True, timeout=60)
        assert other.returncode == 1 and f"held by pid {os.getpid()} (after)" in other.stderr


def test_re_entrant_in_a_process_and_no_lake_no_lock(tmp_path):
    path = lock.lake_lock_path(tmp_path)
    with lock.locked(path, "outer", wait=False):
        entered = False
        with lock.lake_locked(tmp_path, "inner", wait=False):  # demo: ingest inside demo
            entered = True  # no wait for itself, and the file still names the outer holder
            assert path.read_text() == f"pid {os.getpid()} (outer)\n"
        assert entered
        other = subprocess.run([sys.executable, "-c", TRY_LOCK, str(path)], capture_output=True,
                               text=True, timeout=60)
        assert other.returncode == 1  # the outer lock is still held, for other processes
        assert f"held by pid {os.getpid()} (outer)" in other.stderr
    other = subprocess.run([sys.executable, "-c", TRY_LOCK, str(path)], capture_output=True,
                           text=True, timeout=60)
    assert other.returncode == 0, other.stderr  # and free once the outer block is left
    missing = tmp_path / "nowhere"
    entered = False
    with lock.lake_locked(missing, "x", wait=False):
        entered = True
    assert entered and not missing.exists()
