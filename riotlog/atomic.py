"""Atomic writes: a file appears at its path complete, or not at all.

Data goes to a hidden temporary file in the same folder (so the rename cannot cross file
systems) and is renamed into place. Files are not fsync'd: a killed process leaves no
partial file behind; surviving a power cut is left to the file system. If anything fails, or the
process is killed, only the temporary file is left; :func:`remove_stale` clears those.
A temporary name holds the process id, the thread id and a counter, so that two writers
of one path (threads or processes) never share a temporary file.

:func:`write_parquet` is the one way a Parquet table is written.

Observers (:func:`observe`) hear of every file committed or removed (:func:`remove`) by this
process: an object-store lake's stage (:mod:`riotlog.stage`) publishes each one as it lands.

Kill-safety tests set :data:`KILL_AT_ENV` to ``K`` (or ``K:INT``): the process then sends
itself SIGKILL (or SIGINT) at its K-th atomic write, once the temporary file is complete
and before it is renamed into place: a kill at every write, one run each, reproducibly.
"""

from __future__ import annotations

import itertools
import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

TMP_MARK = ".riotlog-tmp-"
KILL_AT_ENV = "RIOTLOG_KILL_AT"  #: "K" or "K:INT": kill this process at its K-th atomic write

#: called with (path, removed) after each commit or removal (see :func:`observe`)
_observers: list[Callable[[Path, bool], None]] = []

_names = itertools.count()  # next() of a count is atomic under the GIL
_commits = itertools.count(1)


def temp_path(path: Path) -> Path:
    """A hidden name beside ``path`` that no other thread or process uses at the same time."""
    path = Path(path)
    return path.with_name(f".{path.name}{TMP_MARK}{os.getpid()}-{threading.get_ident()}-"
                          f"{next(_names)}")


def _temp_pid(name: str) -> int | None:
    """The process id a temporary file's name holds (None if it is not one of ours)."""
    pid = name.rsplit(TMP_MARK, 1)[-1].split("-", 1)[0]
    return int(pid) if pid.isdigit() else None


def _maybe_killed() -> None:
    at = os.environ.get(KILL_AT_ENV)
    if not at:
        return
    k, _, sig = at.partition(":")
    if next(_commits) == int(k):
        os.kill(os.getpid(), signal.SIGINT if sig == "INT" else signal.SIGKILL)


def observe(fn: Callable[[Path, bool], None]) -> None:
    """Call ``fn(path, removed)`` after every file this process commits (``removed`` False)
    or removes through :func:`remove` (True), until :func:`unobserve`."""
    _observers.append(fn)


def unobserve(fn: Callable[[Path, bool], None]) -> None:
    if fn in _observers:
        _observers.remove(fn)


def _tell(path: Path, removed: bool) -> None:
    for fn in list(_observers):
        fn(path, removed)


def remove(path: Path | str) -> bool:
    """Delete a file of the lake (if it is there), and tell the observers; whether it was."""
    path = Path(path)
    try:
        path.unlink()
    except FileNotFoundError:
        return False
    _tell(path, True)
    return True


class AtomicFile:
    """``with AtomicFile(path) as f: f.write(...)`` writes ``path`` atomically.
    ``observed=False``: a commit the observers do not hear of (a stage's own download)."""

    def __init__(self, path: Path | str, *, observed: bool = True) -> None:
        self.path = Path(path)
        self.tmp = temp_path(self.path)
        self.observed = observed
        self._f: BinaryIO | None = None

    def __enter__(self) -> BinaryIO:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.tmp, "wb")
        return self._f

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self._f is not None
        try:
            self._f.close()
            if exc_type is None:
                _commit(self.tmp, self.path, observed=self.observed)
        finally:
            if self.tmp.exists():
                self.tmp.unlink()


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """``with atomic_path(path) as tmp: writer(tmp)``: for a writer that opens the file
    itself (pyarrow writes a path without going through Python); ``path`` appears when the
    block ends without an error, as :class:`AtomicFile` does it."""
    path = Path(path)
    tmp = temp_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield tmp
        _commit(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def commit(tmp: Path | str, path: Path | str) -> None:
    """Rename a complete temporary file (see :func:`temp_path`) into place, as every atomic
    write ends: for a writer that must close the file itself first (DuckDB's database)."""
    _commit(Path(tmp), Path(path))


def _commit(tmp: Path, path: Path, *, observed: bool = True) -> None:
    _maybe_killed()
    os.replace(tmp, path)
    if observed:
        _tell(path, False)


def write_bytes(path: Path | str, data: bytes) -> None:
    with AtomicFile(path) as f:
        f.write(data)


def write_parquet(path: Path | str, table: Any, **options: Any) -> int:
    """Write the pyarrow ``table`` to ``path`` as Parquet, atomically: every Parquet file of
    the project is written here. ``options`` go to :func:`pyarrow.parquet.write_table`
    (``compression``, ``use_dictionary``, ...), so each table keeps its own. pyarrow writes the
    temporary file itself: no copy of the file in memory, no Python call a page. Returns the
    file's size in bytes."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, str(tmp), **options)
        return tmp.stat().st_size


def write_folder(path: Path | str, files: dict[str, bytes]) -> None:
    """The folder ``path`` holding ``files`` (name -> bytes), there whole or not at all: the
    files go into a hidden temporary folder beside it, which is renamed into place (one
    commit: the kill hook counts it as one write). ``path`` must not exist, or be empty."""
    path = Path(path)
    tmp = temp_path(path)
    tmp.mkdir(parents=True)
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        _commit(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def remove_stale_beside(path: Path | str) -> int:
    """Delete the temporary files and folders of ``path`` itself (beside it, see
    :func:`temp_path`) that killed processes left; returns how many."""
    import glob
    path = Path(path)
    n = 0
    if not path.parent.is_dir():
        return 0
    for p in path.parent.glob(f".{glob.escape(path.name)}{TMP_MARK}*"):
        pid = _temp_pid(p.name)
        if pid is None or (pid != os.getpid() and alive(pid)):
            continue
        _remove(p)
        n += 1
    return n


def remove_stale(folder: Path) -> int:
    """Delete temporary files left under ``folder`` by killed processes; returns how many."""
    n = 0
    if not folder.exists():
        return 0
    for p in folder.rglob(f"*{TMP_MARK}*"):
        pid = _temp_pid(p.name)
        if pid is not None and pid != os.getpid() and alive(pid):
            continue
        _remove(p)
        n += 1
    return n


def _remove(p: Path) -> None:
    """A killed writer's temporary file or folder, gone."""
    if p.is_dir():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def alive(pid: int) -> bool:
    """Whether a process of this machine's process table has that id."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
