"""Advisory locks (``fcntl.flock``) so that two writers of one lake never lose each other's work.

A command that writes a lake's logs or tables holds the lake's lock while it writes
(``LAKE/.riotlog-locks/lake.lock``); a training run holds its run's
(``LAKE/.riotlog-locks/run-<version>.lock``), from its checks to its last checkpoint.
A second writer waits for the first, saying once whom it waits for, or, with
``wait=False`` (the CLI's ``--no-wait``), fails at once in one line. Readers take no lock:
every file is replaced by an atomic rename, so a reader sees a file's old or new content.

The lock file stays in place (deleting it would let a third writer lock a file the first
two no longer share); it holds a line naming its last holder, for the waiting message.
The kernel releases a lock when its holder exits, killed or not: a killed writer never
leaves a lake locked. Locks are re-entrant within a process: a writer that calls another
writer (``demo`` runs ``ingest``, ``split``, ``train``, ``infer``) does not wait for itself.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from riotlog import stage
from riotlog.errors import RiotlogError
from riotlog.schemas import names

def lake_lock_path(lake: Path) -> Path:
    return Path(lake) / names.LAKE_LOCKS / "lake.lock"


def run_lock_path(lake: Path, version: str) -> Path:
    """A run's lock (not in its folder: that folder's existence says the run exists)."""
    return Path(lake) / names.LAKE_LOCKS / f"run-{version}.lock"


_guard = threading.Lock()
#: the locks this process holds: for each lock file, a thread lock and [depth, open fd, the
#: lease's exit stack where the lake is on an object store]
_held: dict[str, tuple[threading.RLock, list]] = {}


def _state(path: Path) -> tuple[threading.RLock, list]:
    with _guard:
        return _held.setdefault(os.path.realpath(path), (threading.RLock(), [0, -1, None]))


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 512, 0).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    return text or "another riotlog process"


@contextmanager
def locked(path: Path, what: str, *, wait: bool = True,
           on_wait: Callable[[str], None] | None = _stderr) -> Iterator[None]:
    """Hold the lock file ``path`` (created if missing) for ``what`` (e.g. "riotlog infer
    pdr", shown to whoever waits for it).

    ``wait=False``: raise :class:`RiotlogError` at once if another process holds it.
    ``on_wait(line)`` is called once when this call has to wait (default: stderr).
    """
    path = Path(path)
    thread_lock, state = _state(path)
    if not thread_lock.acquire(blocking=wait):
        raise RiotlogError(f"{path}: held by another thread of this process; not waiting "
                           "(--no-wait)")
    try:
        if state[0] == 0:
            state[1] = _acquire(path, what, wait, on_wait)
            state[2] = _lease(path, what, wait, on_wait, state[1])
        state[0] += 1
        try:
            yield
        finally:
            state[0] -= 1
            if state[0] == 0:
                try:
                    state[2].close()  # the lease object, deleted
                finally:
                    os.close(state[1])  # releases the flock
                    state[1], state[2] = -1, None
    finally:
        thread_lock.release()


def _acquire(path: Path, what: str, wait: bool, on_wait: Callable[[str], None] | None) -> int:
    try:
        path.parent.mkdir(exist_ok=True)  # in an existing lake only
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise RiotlogError(f"{path}: cannot open the lock file ({e.strerror or e})") from e
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            if not wait:
                raise RiotlogError(f"{path}: held by {holder}; not waiting (--no-wait)") from None
            if on_wait:
                on_wait(f"riotlog: waiting for {holder} to release {path}")
            fcntl.flock(fd, fcntl.LOCK_EX)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} ({what})\n".encode(), 0)
        return fd
    except BaseException:
        os.close(fd)
        raise


def _lease(path: Path, what: str, wait: bool, on_wait: Callable[[str], None] | None,
           fd: int) -> contextlib.ExitStack:
    """Where the lock file is in an object-store lake's stage, the lease object of the same
    key held too (:func:`riotlog.stage.lease`): writers on other machines see it."""
    stack = contextlib.ExitStack()
    s = stage.active(path)
    key = s.key(path) if s is not None else None
    if s is not None and key is not None:
        try:
            stack.enter_context(stage.lease(s, key, what, wait=wait, on_wait=on_wait))
        except BaseException:
            os.close(fd)
            raise
    return stack


@contextmanager
def lake_locked(lake: Path, what: str, *, wait: bool = True,
                on_wait: Callable[[str], None] | None = _stderr) -> Iterator[None]:
    """:func:`locked` on the lake's lock: for every command that writes its logs or tables.
    No lake folder, nothing to lock: the command fails on its own, naming what is missing."""
    if not Path(lake).is_dir():
        yield
        return
    with locked(lake_lock_path(lake), what, wait=wait, on_wait=on_wait):
        yield
