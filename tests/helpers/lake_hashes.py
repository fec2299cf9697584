"""A lake's files by sha256, to compare lakes byte for byte: a local folder's, or the objects
under an ``s3://`` prefix. The lake's lock files and a stage's own files are left out (they
are never published)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from riotlog import stage, store


def folder_hashes(folder: Path) -> dict[str, str]:
    """Relative key -> sha256 of every file under ``folder``."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).rglob("*"))
            if p.is_file() and not stage.private(p.relative_to(folder).as_posix())}


def store_hashes(url: str) -> dict[str, str]:
    """Key -> sha256 of every object under ``url``."""
    s = store.Store(url)
    return {k: hashlib.sha256(s.get(k)[0]).hexdigest() for k in sorted(s.list())
            if not stage.private(k)}


def upload(folder: Path, url: str) -> list[str]:
    """Put every file under ``folder`` as the object of its relative key under ``url``."""
    s = store.Store(url)
    keys = []
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file():
            keys.append(p.relative_to(folder).as_posix())
            s.put(keys[-1], p)
    return keys
