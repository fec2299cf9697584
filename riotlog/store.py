"""Object storage: an ``s3://bucket/prefix`` URL as a store of whole objects.

Every remote read and write of riotlog goes through :class:`Store` (on obstore, the Rust
``object_store`` crate's Python binding). The endpoint and the credentials are taken the
usual way, from the environment: ``AWS_ENDPOINT_URL`` (or ``AWS_ENDPOINT_URL_S3``),
``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``, ``AWS_REGION``
(or ``AWS_DEFAULT_REGION``); an ``http://`` endpoint (a local server) is allowed as such.

An object is written by one PUT: readers see the old object or the new one, never a part.
Writes can be conditional: ``if_absent`` (the PUT fails if the key exists) or ``if_etag``
(it fails unless the object is still the one with that ETag); a failed condition raises
:class:`Conflict`. Objects of up to :data:`SINGLE_PUT_MAX` bytes go in one PUT, larger ones
in a multipart upload, which S3 makes visible only once it is completed (unconditionally:
S3's conditions on completing an upload are not offered by the client).

Each process counts its requests and bytes (:func:`stats`): ``riotlog bench scale`` and
``docs/scaling.md`` report them per sequence.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riotlog.errors import RiotlogError

SCHEME = "s3://"
SINGLE_PUT_MAX = 4 << 30  #: bytes: larger objects go in a multipart upload (S3 caps a PUT at 5 GiB)
READ_CHUNK = 8 << 20


class StoreError(RiotlogError):
    """The object store refused or could not be reached: one line naming the object."""


class Conflict(StoreError):
    """A conditional write failed: another writer created or changed the object."""


def is_url(where: str | Path | None) -> bool:
    """Whether ``where`` names an object-store location (``s3://...``) rather than a path."""
    return where is not None and str(where).startswith(SCHEME)


@dataclass(frozen=True)
class Obj:
    """What a listing says of one object."""

    size: int
    etag: str


_counts = {"requests": 0, "bytes_up": 0, "bytes_down": 0}
_counts_lock = threading.Lock()


def _count(requests: int = 1, up: int = 0, down: int = 0) -> None:
    with _counts_lock:
        _counts["requests"] += requests
        _counts["bytes_up"] += up
        _counts["bytes_down"] += down


def stats() -> dict[str, int]:
    """This process's object-store requests and bytes so far."""
    with _counts_lock:
        return dict(_counts)


def reset_stats() -> None:
    with _counts_lock:
        for k in _counts:
            _counts[k] = 0


def since(before: dict[str, int]) -> dict[str, int]:
    """This process's requests and bytes since ``before`` (an earlier :func:`stats`): what
    one task made, to send back with its result."""
    now = stats()
    return {k: now[k] - before.get(k, 0) for k in now}


def add_stats(other: dict[str, int]) -> None:
    """Count another process's requests (a worker's, sent back with its result) here too."""
    _count(other.get("requests", 0), other.get("bytes_up", 0), other.get("bytes_down", 0))


def split_url(url: str) -> tuple[str, str]:
    """``s3://bucket/a/b/`` -> ``("bucket", "a/b")``; a one-line error for anything else."""
    if not is_url(url):
        raise StoreError(f"{url}: not an s3://bucket/prefix URL")
    bucket, _, prefix = url[len(SCHEME):].partition("/")
    if not bucket:
        raise StoreError(f"{url}: no bucket named (expected s3://bucket/prefix)")
    return bucket, prefix.strip("/")


def join(url: str, key: str) -> str:
    return url.rstrip("/") + "/" + key.lstrip("/")


def endpoint() -> str | None:
    return os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL")


def client_options() -> dict[str, Any]:
    """obstore's client options for the environment's endpoint (a plain ``http://`` one
    allowed as such)."""
    ep = endpoint()
    return {"allow_http": True} if ep and ep.startswith("http://") else {}


def s3_config() -> dict[str, Any]:
    """obstore's S3 configuration from the environment: its region and endpoint (the
    credentials obstore reads from the environment itself)."""
    config: dict[str, Any] = {}
    region = os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION")
    if region:
        config["region"] = region
    ep = endpoint()
    if ep:
        config["endpoint"] = ep
    return config


def _where() -> str:
    ep = endpoint()
    return f"the endpoint {ep}" if ep else "AWS's endpoint (AWS_ENDPOINT_URL is not set)"


class Store:
    """The objects under one ``s3://bucket/prefix``; keys are relative to the prefix and use
    ``/`` (a lake's ``logs/<seq>.mcap`` is the key of its local ``LAKE/logs/<seq>.mcap``)."""

    def __init__(self, url: str) -> None:
        self.bucket, self.prefix = split_url(url)
        self.url = SCHEME + self.bucket + (f"/{self.prefix}" if self.prefix else "")
        from obstore.store import S3Store

        try:
            self._s3 = S3Store(self.bucket, prefix=self.prefix or None, config=s3_config(),
                               client_options=client_options())
        except Exception as e:  # obstore's configuration errors
            raise StoreError(f"{self.url}: cannot configure the object store ({_first(e)})") from e

    def key_url(self, key: str) -> str:
        return join(self.url, key)

    # --- reads

    def list(self, prefix: str = "") -> dict[str, Obj]:
        """Every object under ``prefix`` (a key prefix, relative to the store's): key -> Obj."""
        import obstore

        out: dict[str, Obj] = {}
        try:
            stream = obstore.list(self._s3, prefix=prefix or None, chunk_size=1000)
            for batch in stream:
                _count()
                for m in batch:
                    out[str(m["path"])] = Obj(int(m["size"]), str(m.get("e_tag") or ""))
        except Exception as e:
            raise self._error(prefix or "", "cannot list", e) from e
        return out

    def head(self, key: str) -> Obj | None:
        import obstore

        _count()
        try:
            m = obstore.head(self._s3, key)
        except FileNotFoundError:
            return None
        except Exception as e:
            if _is_not_found(e):
                return None
            raise self._error(key, "cannot read", e) from e
        return Obj(int(m["size"]), str(m.get("e_tag") or ""))

    def get(self, key: str) -> tuple[bytes, str]:
        """The object's bytes and its ETag (FileNotFoundError if there is none)."""
        import obstore

        _count()
        try:
            r = obstore.get(self._s3, key)
            data = bytes(r.bytes())
        except Exception as e:
            if _is_not_found(e):
                raise FileNotFoundError(self.key_url(key)) from None
            raise self._error(key, "cannot read", e) from e
        _count(0, down=len(data))
        return data, str(r.meta.get("e_tag") or "")

    def get_to(self, key: str, path: Path) -> str:
        """Download ``key`` into the file ``path`` (written whole or not at all); its ETag."""
        import obstore

        from riotlog import atomic

        _count()
        try:
            r = obstore.get(self._s3, key)
            etag = str(r.meta.get("e_tag") or "")
            n = 0
            with atomic.AtomicFile(path, observed=False) as f:
                for chunk in r.stream(min_chunk_size=READ_CHUNK):
                    f.write(chunk)
                    n += len(chunk)
        except Exception as e:
            if _is_not_found(e):
                raise FileNotFoundError(self.key_url(key)) from None
            raise self._error(key, "cannot read", e) from e
        _count(0, down=n)
        return etag

    # --- writes

    def put(self, key: str, data: bytes | Path, *, if_absent: bool = False,
            if_etag: str | None = None) -> str:
        """Write the object ``key`` whole (bytes, or a local file's content); its new ETag.
        ``if_absent``: only if there is no such object; ``if_etag``: only if it is still that
        version. A failed condition raises :class:`Conflict`."""
        import obstore

        size = data.stat().st_size if isinstance(data, Path) else len(data)
        mode: Any = "create" if if_absent else ({"e_tag": if_etag} if if_etag else "overwrite")
        multipart = size > SINGLE_PUT_MAX
        _count(1, up=size)
        try:
            r = obstore.put(self._s3, key, data, mode="overwrite" if multipart else mode,
                            use_multipart=multipart)
        except Exception as e:
            if _is_conflict(e):
                raise Conflict(f"{self.key_url(key)}: "
                               + ("another writer created it first" if if_absent else
                                  "another writer changed it since it was read")) from None
            raise self._error(key, "cannot write", e) from e
        return str(r.get("e_tag") or "")

    def delete(self, key: str) -> None:
        import obstore

        _count()
        try:
            obstore.delete(self._s3, key)
        except Exception as e:
            if _is_not_found(e):
                return
            raise self._error(key, "cannot delete", e) from e

    def _error(self, key: str, doing: str, e: BaseException) -> StoreError:
        where = self.key_url(key) if key else self.url
        return StoreError(f"{where}: {doing} it through {_where()} ({_first(e)})")


def _first(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return (text[0] if text else type(e).__name__)[:300]


def _is_not_found(e: BaseException) -> bool:
    return isinstance(e, FileNotFoundError) or type(e).__name__ == "NotFoundError"


def _is_conflict(e: BaseException) -> bool:
    return type(e).__name__ in ("AlreadyExistsError", "PreconditionError")
