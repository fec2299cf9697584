"""A lake on object storage, worked on through a local stage.

riotlog's stages read and write files. An ``s3://bucket/prefix`` lake is worked on through a
*stage*: a local folder standing for the prefix, holding the objects a command reads
(pulled, and kept between commands: only objects whose ETag changed are downloaded again)
and publishing every file the command commits, at the moment it commits it. Each write of
the project is atomic (:mod:`riotlog.atomic`); the stage observes those commits and PUTs
each file as one object (:mod:`riotlog.store`), in the order they were made, conditional
on the version it last saw (``If-Match``) or on its absence (``If-None-Match``). So:

* readers of the bucket see every object complete or absent, never a part of one;
* a command killed at any moment has published a prefix of its commits, the same state a
  killed command leaves in a local lake; the next command pulls it and repairs or reports
  it as on disk (the estimates' journal travels with the lake);
* a writer that finds an object changed behind it stops in one line (:class:`Conflict`),
  and the lake's lock is a lease object as well as a local lock (:func:`lease`): a second
  writer waits for it, or with ``--no-wait`` is refused in one line naming the holder.

The files of the stage itself (``.riotlog-stage/``), the lake's local lock files and the
atomic writes' temporary files are never published. Removals (:func:`riotlog.atomic.remove`)
delete their objects. When a command ends (and before it lets go of the lake's lease),
anything written without an atomic commit is published too (:meth:`Stage.push_changes`).
For that to be the command's own work only, a stage opening drops every local file that is
no copy of its object (an older version, a copy of a deleted object, a file a killed
command committed but never published). The stage's manifest (what each local file is a
copy of: ETag, size, mtime) is journalled as each object is downloaded or published, so a
killed command's work is not downloaded again.

A worker that processes one sequence (``--jobs``, ``--ray``) opens a stage of its own on the
keys it needs (:func:`task_stage`): nothing passes through the driver but the small
per-sequence results.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from riotlog import atomic, store
from riotlog.errors import RiotlogError

STAGE_DIR = ".riotlog-stage"  #: the stage's own files: its manifest and its cache lock
LOCKS_DIR = ".riotlog-locks"  #: the lake's local lock files (riotlog.lake.lock): never published
CACHE_ENV = "RIOTLOG_CACHE"  #: where stages live (default ~/.cache/riotlog/stages)
LEASE_ENV = "RIOTLOG_LEASE_S"  #: a lease's life in seconds unless renewed (default 30)
DEFAULT_LEASE_S = 30.0

_active: list[Stage] = []
_active_lock = threading.Lock()


def private(key: str) -> bool:
    """Whether a relative key is the stage's own (never published, never pulled)."""
    parts = key.split("/")
    return parts[0] in (STAGE_DIR, LOCKS_DIR) or any(atomic.TMP_MARK in p for p in parts)


class Stage:
    """The local folder ``local`` standing for the object-store prefix ``url``."""

    def __init__(self, url: str, local: Path) -> None:
        self.store = store.Store(url)
        self.url = self.store.url
        self.local = Path(local).resolve()
        #: the remote objects as last listed, read or written by this stage: key -> Obj
        self.remote: dict[str, store.Obj] = {}
        #: local files in step with an object: key -> [etag, size, mtime_ns]
        self.held: dict[str, list] = {}
        self._lock = threading.RLock()
        self.lease_lost: str | None = None
        #: the leases held (their keys): the time after which each may be another writer's
        #: (its last renewal's expiry less a margin); publishing stops at the first
        self.leases: dict[str, float] = {}
        #: what the command pulls (:meth:`pull`'s ``include``), for :meth:`refresh`
        self.include: Callable[[str], bool] | None = None
        self._load()

    # --- the manifest: what the local files are copies of

    @property
    def _manifest(self) -> Path:
        return self.local / STAGE_DIR / "manifest.json"

    @property
    def _journal(self) -> Path:
        return self.local / STAGE_DIR / "held.jsonl"

    def _load(self) -> None:
        try:
            self.held = json.loads(self._manifest.read_text())["held"]
        except (OSError, ValueError, KeyError, TypeError):
            self.held = {}
        try:
            lines = self._journal.read_text().splitlines()
        except OSError:
            lines = []
        for line in lines:  # each publish or download since the manifest; a torn last line
            try:  # (a kill while it was written) is dropped: that file is pulled again
                key, entry = json.loads(line)
            except (ValueError, TypeError):
                continue
            if entry is None:
                self.held.pop(key, None)
            else:
                self.held[key] = entry

    def _note(self, key: str) -> None:
        """Append one change of ``held`` to the journal (a killed command's publishes stay
        known to the next, which need not download them again)."""
        self._journal.parent.mkdir(parents=True, exist_ok=True)
        with open(self._journal, "a") as f:
            f.write(json.dumps([key, self.held.get(key)]) + "\n")

    def save(self) -> None:
        """The manifest rewritten whole (atomically; not one of the lake's commits, so not
        counted by the kill hook), the journal emptied."""
        with self._lock:
            path = self._manifest
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = atomic.temp_path(path)
            try:
                tmp.write_text(json.dumps({"url": self.url, "held": self.held}))
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
            self._journal.unlink(missing_ok=True)

    def key(self, path: Path | str) -> str | None:
        """The key of a local path under the stage (None outside it)."""
        p = Path(os.path.abspath(path))
        try:
            rel = p.relative_to(self.local)
        except ValueError:
            return None
        return rel.as_posix() if rel.parts else None

    def path(self, key: str) -> Path:
        return self.local / key

    def _in_step(self, key: str) -> bool:
        """Whether the local file is the copy of the remote object it was pulled or pushed as."""
        h, obj = self.held.get(key), self.remote.get(key)
        if h is None or obj is None or h[0] != obj.etag:
            return False
        try:
            st = self.path(key).stat()
        except OSError:
            return False
        return [st.st_size, st.st_mtime_ns] == h[1:]

    def _unmodified(self, key: str) -> bool:
        """Whether the local file is still what the stage downloaded or published (whatever
        the remote object is now)."""
        h = self.held.get(key)
        try:
            st = self.path(key).stat()
        except OSError:
            return False
        return h is not None and [st.st_size, st.st_mtime_ns] == h[1:]

    def _hold(self, key: str, etag: str) -> None:
        st = self.path(key).stat()
        self.held[key] = [etag, st.st_size, st.st_mtime_ns]
        self.remote[key] = store.Obj(st.st_size, etag)
        self._note(key)

    def _drop(self, key: str) -> None:
        """The local file of ``key`` gone, and the stage's record of it."""
        self.path(key).unlink(missing_ok=True)
        if self.held.pop(key, None) is not None:
            self._note(key)

    # --- pulling

    def list(self) -> dict[str, store.Obj]:
        """List the whole prefix (the stage then knows what exists without downloading it)."""
        listed = {k: o for k, o in self.store.list().items() if not private(k)}
        with self._lock:
            self.remote = listed
        return listed

    def pull(self, include: Callable[[str], bool] | None = None) -> int:
        """Make the local files of the keys ``include`` accepts (all by default) copies of
        the remote objects: download those that changed, delete those that are gone. Lists
        the prefix first. Every other local file that is no copy of its object (an older
        version, the copy of an object since deleted, or a file a killed command committed
        but did not publish) is deleted: the stage then holds only copies of the lake, and
        what the command leaves unpublished at its end is its own work. Returns how many
        objects were downloaded."""
        self.list()
        for key in list(self._local_keys()):
            if not self._in_step(key) and not (key in self.remote and _wants(include, key)):
                self._drop(key)
        for key in [k for k in self.held if not self.path(k).is_file()]:
            self.held.pop(key)
        n = 0
        for key in sorted(self.remote):
            if _wants(include, key):
                n += self._fetch(key)
        self.save()
        return n

    def refresh(self, include: Callable[[str], bool] | None = None) -> int:
        """List again and bring the local copies up to date where others changed the lake
        since the pull (a writer that waited for the lease works on what the one before it
        wrote); files this command wrote are left alone. Returns how many were downloaded."""
        before = dict(self.remote)
        self.list()
        n = 0
        for key in list(self.held):
            if not self._unmodified(key):
                continue  # this command's own write, not yet published: publish decides
            if key not in self.remote:
                self._drop(key)
            elif self.held[key][0] != self.remote[key].etag:
                n += self._fetch(key)
        for key in sorted(self.remote):
            if key not in before and key not in self.held and _wants(include, key) \
                    and not self.path(key).exists():
                n += self._fetch(key)
        return n

    def fetch(self, key: str) -> Path:
        """The local copy of one object (downloaded unless in step); FileNotFoundError if the
        object does not exist."""
        if key not in self.remote:
            obj = self.store.head(key)
            if obj is None:
                raise FileNotFoundError(self.store.key_url(key))
            self.remote[key] = obj
        self._fetch(key)
        return self.path(key)

    def fetch_all(self, keys: Iterable[str]) -> None:
        """The local copies of those of ``keys`` that exist (HEAD each; the absent are absent
        locally too)."""
        for key in keys:
            obj = self.store.head(key)
            if obj is None:
                self.remote.pop(key, None)
                self._drop(key)
            else:
                self.remote[key] = obj
                self._fetch(key)

    def know(self, keys: Iterable[str]) -> None:
        """Learn whether each of ``keys`` exists, and its version (HEAD each), without
        downloading: a worker's stage knows the objects it may overwrite or skip."""
        for key in keys:
            obj = self.store.head(key)
            if obj is None:
                self.remote.pop(key, None)
            else:
                self.remote[key] = obj

    def _fetch(self, key: str) -> int:
        if self._in_step(key):
            return 0
        etag = self.store.get_to(key, self.path(key))
        with self._lock:
            self._hold(key, etag)
        return 1

    def exists(self, path: Path | str) -> bool:
        """Whether the object of a local path exists (pulled or not)."""
        key = self.key(path)
        return key is not None and (key in self.remote or Path(path).exists())

    def _local_keys(self) -> Iterator[str]:
        if not self.local.is_dir():
            return
        for p in self.local.rglob("*"):
            if p.is_file():
                key = p.relative_to(self.local).as_posix()
                if not private(key):
                    yield key

    # --- publishing

    def committed(self, path: Path, removed: bool) -> None:
        """An observer of :mod:`riotlog.atomic`: publish a file (or a folder's files) just
        committed under the stage, or delete the object of a file removed."""
        key = self.key(path)
        if key is None or private(key):
            return
        if removed:
            self.unpublish(key)
        elif Path(path).is_dir():
            for p in sorted(Path(path).rglob("*")):
                if p.is_file():
                    self.publish(p.relative_to(self.local).as_posix())
        else:
            self.publish(key)

    def publish(self, key: str) -> None:
        """PUT the local file of ``key``: if the stage knows the object, only while it is still
        that version; if not, only while there is none."""
        with self._lock:
            self._check_lease()
            known = self.remote.get(key)
            etag = self.store.put(key, self.path(key), if_absent=known is None,
                                  if_etag=known.etag if known else None)
            self._hold(key, etag)

    def unpublish(self, key: str) -> None:
        with self._lock:
            self._check_lease()
            if key in self.remote:
                self.store.delete(key)
            self.remote.pop(key, None)
            if self.held.pop(key, None) is not None:
                self._note(key)

    def _check_lease(self) -> None:
        """No write once the lake's lease is lost or may have run out (its renewals failed
        for so long that another writer may have taken it over)."""
        if self.lease_lost:
            raise RiotlogError(self.lease_lost)
        if self.leases and time.time() > min(self.leases.values()):
            self.lease_lost = (f"{self.url}: this command's lease ran out before it could be "
                               "renewed (the object store did not answer); nothing more of "
                               "its work is written")
            raise RiotlogError(self.lease_lost)

    def push_changes(self) -> int:
        """Publish every local file that is no copy of its object (written without an atomic
        commit), oldest first, and delete the objects of pulled files deleted locally;
        returns how many objects changed."""
        changed = []
        for key in self._local_keys():
            if not self._in_step(key):
                changed.append((self.path(key).stat().st_mtime_ns, key))
        for _, key in sorted(changed):
            self.publish(key)
        gone = [k for k in self.held if not self.path(k).exists()]
        for key in gone:
            self.unpublish(key)
        self.save()
        return len(changed) + len(gone)


def _wants(include: Callable[[str], bool] | None, key: str) -> bool:
    return include is None or include(key)


# --- which stage a path is under


def active(path: Path | str) -> Stage | None:
    """The open stage whose folder holds ``path``, if any."""
    p = os.path.abspath(path)
    with _active_lock:
        for s in _active:
            if p == str(s.local) or p.startswith(str(s.local) + os.sep):
                return s
    return None


def exists(path: Path | str) -> bool:
    """``path.exists()``, where a staged lake's objects count though not pulled."""
    s = active(path)
    return s.exists(path) if s is not None else Path(path).exists()


def local(path: Path | str) -> Path:
    """A path to read: under a stage, its object is pulled first (if it exists)."""
    s = active(path)
    if s is not None:
        key = s.key(path)
        if key is not None and not private(key) and key in s.remote:
            s.fetch(key)
    return Path(path)


_shown: dict[str, str] = {}  #: the folders of the stages this process opened -> their URLs


def shown(text: str) -> str:
    """``text`` (a message, a path) with the folder of every stage this process opened
    replaced by its lake's URL: what commands print names the lake, not its local cache."""
    for folder, url in sorted(_shown.items(), key=lambda kv: -len(kv[0])):
        if folder in text:
            text = text.replace(folder + os.sep, url + "/").replace(folder, url)
    return text


def _shown_error(e: BaseException) -> None:
    """A one-line error leaving a stage names the lake's objects, not the stage's files."""
    if isinstance(e, OSError):
        for attr in ("filename", "filename2"):
            if isinstance(getattr(e, attr, None), str):
                setattr(e, attr, shown(getattr(e, attr)))
    elif isinstance(e, RiotlogError) and e.args and isinstance(e.args[0], str):
        e.args = (shown(e.args[0]), *e.args[1:])


@contextmanager
def opened(s: Stage) -> Iterator[Stage]:
    """Publish what this process commits under ``s`` while the block runs; at its end,
    publish what was written otherwise (after an error only the commits stay published:
    the next command's pull drops the rest from the stage)."""
    with _active_lock:
        _active.append(s)
        _shown[str(s.local)] = s.url
    atomic.observe(s.committed)
    ok = False
    try:
        yield s
        ok = True
    except BaseException as e:
        _shown_error(e)
        raise
    finally:
        atomic.unobserve(s.committed)
        with _active_lock:
            _active.remove(s)
        if ok:
            try:
                s.push_changes()
            except BaseException as e:
                _shown_error(e)
                raise
        else:
            with contextlib.suppress(Exception):
                s.save()


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "riotlog" / "stages")


def _cache_dir(url: str) -> Path:
    bucket, prefix = store.split_url(url)
    digest = hashlib.sha256(f"{store.endpoint()}|{url}".encode()).hexdigest()[:12]
    name = f"{bucket}-{prefix.replace('/', '-')}-{digest}".strip("-")
    rank = os.environ.get("LOCAL_RANK")  # torchrun: a rank a stage
    return cache_root() / (name + (f"-rank{rank}" if rank else ""))


@contextmanager
def lake_stage(url: str, *, include: Callable[[str], bool] | None = None) -> Iterator[Path]:
    """The local folder of the lake ``url``, pulled (the keys ``include`` accepts; all by
    default), published to while the block runs. The folder is kept in the cache for the
    next command; a second command on this machine while one holds it gets a fresh
    temporary folder instead."""
    folder = _cache_dir(url)
    (folder / STAGE_DIR).mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / STAGE_DIR / "in-use", os.O_RDWR | os.O_CREAT, 0o644)
    tmp: str | None = None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            tmp = tempfile.mkdtemp(prefix="riotlog-stage-")
            folder = Path(tmp)
        s = Stage(url, folder)
        s.include = include
        atomic.remove_stale(folder)
        s.pull(include)
        with opened(s):
            yield s.local
    finally:
        os.close(fd)
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def task_stage(url: str, keys: Iterable[str] = (), prefixes: Iterable[str] = (),
               know: Iterable[str] = (),
               known: Mapping[str, store.Obj | None] | None = None) -> Iterator[Path]:
    """A worker's stage of the lake ``url`` in a temporary folder: the objects ``keys`` (those
    that exist) and every object under ``prefixes`` pulled, those of ``know`` looked up (the
    ones the work may write or skip), what the block commits published, the folder deleted
    after. ``known``: objects the driver's listing already gave (None: absent), taken as
    they are, without a request; a PUT on them is still conditional on that version."""
    folder = Path(tempfile.mkdtemp(prefix="riotlog-task-"))
    try:
        s = Stage(url, folder)
        for key, obj in (known or {}).items():
            if obj is not None:
                s.remote[key] = obj
        s.fetch_all(keys)
        s.know(know)
        for prefix in prefixes:
            for key, obj in sorted(s.store.list(prefix).items()):
                if not private(key):
                    s.remote[key] = obj  # listed: fetched without looking it up again
                    s.fetch(key)
        with opened(s):
            yield s.local
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# --- the lake's lease: its lock, on the object store


def _lease_s() -> float:
    try:
        return float(os.environ.get(LEASE_ENV) or DEFAULT_LEASE_S)
    except ValueError:
        return DEFAULT_LEASE_S


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _machine() -> str:
    """This machine and pid namespace: two leases of equal ``_machine()`` name process ids
    of one process table (a container of the same host name elsewhere does not). Empty
    where that cannot be told."""
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        pidns = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return ""
    return f"{socket.gethostname()}/{boot}/{pidns}"


def _lease_body(holder: str, token: str, life: float) -> tuple[bytes, float]:
    expires = time.time() + life
    return json.dumps({"holder": holder, "token": token, "expires": expires,
                       "machine": _machine(), "pid": os.getpid()}).encode(), expires


def _lease_info(data: bytes) -> tuple[str, str, float]:
    """A lease object's holder, token and expiry: an unreadable one has expired, and so has
    one of a process of this machine that is no more (killed: no need to wait it out)."""
    try:
        info = json.loads(data)
        holder, token, expires = str(info["holder"]), str(info.get("token", "")), \
            float(info["expires"])
    except (ValueError, KeyError, TypeError, AttributeError):
        return "an unreadable lease", "", 0.0
    here = _machine()
    pid = info.get("pid")
    if here and info.get("machine") == here and isinstance(pid, int) and pid != os.getpid() \
            and not atomic.alive(pid):
        expires = 0.0
    return holder, token, expires


@contextmanager
def lease(s: Stage, key: str, what: str, *, wait: bool = True,
          on_wait: Callable[[str], None] | None = _stderr) -> Iterator[None]:
    """Hold the lease object ``key`` of the stage's lake while the block runs: created only
    where there is none (``If-None-Match``), renewed by a thread every third of its life
    (``If-Match``), taken over only once expired, deleted at the end. A holder killed
    leaves a lease that expires after ``RIOTLOG_LEASE_S`` seconds (default 30).

    Once held, the stage is brought up to date (:meth:`Stage.refresh`: a writer that waited
    works on what the one before it wrote). The stage publishes nothing once the lease is
    lost, or once its renewals failed until it may have run out (:meth:`Stage.publish`).
    What the block wrote without an atomic commit is published before the lease goes."""
    life = _lease_s()
    margin = life / 6  # publish only while the lease surely holds on the other writers' clocks
    holder = f"pid {os.getpid()} on {socket.gethostname()} ({what})"
    token = os.urandom(8).hex()
    url = s.store.key_url(key)
    told = False
    while True:
        body, expires = _lease_body(holder, token, life)
        try:
            etag = s.store.put(key, body, if_absent=True)
            break
        except store.Conflict:
            pass
        try:
            data, old = s.store.get(key)
        except FileNotFoundError:
            continue  # released meanwhile: try again
        other, _, other_expires = _lease_info(data)
        if other_expires < time.time():
            body, expires = _lease_body(holder, token, life)
            try:
                etag = s.store.put(key, body, if_etag=old)
                break
            except store.Conflict:
                continue  # another writer took it over first
        if not wait:
            raise RiotlogError(f"{url}: held by {other}; not waiting (--no-wait)")
        if on_wait and not told:
            on_wait(f"riotlog: waiting for {other} to release {url}")
            told = True
        time.sleep(min(1.0, life / 10))
    s.leases[key] = expires - margin
    stop = threading.Event()
    state = {"etag": etag}

    def renew() -> None:
        pause = life / 3
        while not stop.wait(pause):
            pause = life / 10  # until a renewal lands, try again sooner
            body, expires = _lease_body(holder, token, life)
            try:
                state["etag"] = s.store.put(key, body, if_etag=state["etag"])
            except store.Conflict:
                # another writer's now, or this one's own renewal whose answer was lost
                try:
                    data, etag = s.store.get(key)
                except FileNotFoundError:
                    data, etag = b"", ""
                except RiotlogError:
                    continue
                _, theirs, expires = _lease_info(data)
                if theirs != token:
                    s.lease_lost = (f"{url}: this command's lease was taken over by another "
                                    "writer; nothing more of its work is written")
                    return
                state["etag"] = etag
            except RiotlogError:
                continue  # the store did not answer: try again before the lease runs out
            s.leases[key] = expires - margin
            pause = life / 3

    t = threading.Thread(target=renew, daemon=True, name="riotlog-lease")
    ok = False
    try:
        t.start()
        s.refresh(s.include)
        yield
        ok = True
    finally:
        stop.set()
        if t.is_alive():
            t.join()
        try:
            if ok and not s.lease_lost:
                s.push_changes()
        finally:
            s.leases.pop(key, None)
            with contextlib.suppress(RiotlogError):  # deleted while still this writer's
                now = s.store.head(key)
                if now is not None and now.etag == state["etag"]:
                    s.store.delete(key)
