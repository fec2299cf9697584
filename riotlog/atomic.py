"""Atomic writes: a file appears at its path complete, or not at all.

Data goes to a hidden temporary file in the same folder (so the rename cannot cross file
systems) and is renamed into place. Files are not fsync'd: a killed process leaves no
partial file behind; surviving a power cut is left to the file system. If anything fails, or the
process is killed, only the temporary file is left; :func:`remove_stale` clears those.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

TMP_MARK = ".riotlog-tmp-"


def temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}{TMP_MARK}{os.getpid()}")


class AtomicFile:
    """``with AtomicFile(path) as f: f.write(...)`` writes ``path`` atomically."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.tmp = temp_path(self.path)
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
                os.replace(self.tmp, self.path)
        finally:
            if self.tmp.exists():
                self.tmp.unlink()


def write_bytes(path: Path | str, data: bytes) -> None:
    with AtomicFile(path) as f:
        f.write(data)


def remove_stale(folder: Path) -> int:
    """Delete temporary files left under ``folder`` by killed processes; returns how many."""
    n = 0
    if not folder.exists():
        return 0
    for p in folder.rglob(f"*{TMP_MARK}*"):
        pid = p.name.rsplit(TMP_MARK, 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and _alive(int(pid)):
            continue
        if p.is_dir():
            import shutil

            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        n += 1
    return n


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
