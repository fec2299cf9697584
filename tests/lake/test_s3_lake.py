"""A lake on object storage (moto's S3 server on 127.0.0.1): the same commands write the same
bytes as into a folder; every command that takes ``--lake`` runs on an ``s3://`` lake and
names it by its URL; a command killed at any atomic write leaves every object whole and the
next one repairs the lake to an unkilled run's bytes; two writers lose nothing or the second
is refused in one line naming the holder."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from riotlog import atomic, stage, store
from riotlog.app.cli import main
from riotlog.eval import diff as diff_module
from riotlog.eval import evaluate
from riotlog.ingest import synth
from riotlog.lake import logs, splits
from riotlog.schemas import names
from tests.helpers.training import make_lake as make_training_lake
from tests.helpers.training import tiny

REPO = Path(__file__).resolve().parents[2]
LEASE = f"{names.LAKE_LOCKS}/lake.lock"  #: the lake lock's lease object
NOW = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)  #: the clock of the byte-for-byte runs


class _Frozen(datetime):
    @classmethod
    def now(cls, tz=None):  # type: ignore[override]
        return NOW.astimezone(tz) if tz else NOW.replace(tzinfo=None)


@pytest.fixture
def frozen(monkeypatch):
    """Splits, reports and diffs stamped with one time, so two runs write the same bytes."""
    for module in (splits, evaluate, diff_module):
        monkeypatch.setattr(module, "datetime", _Frozen)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    """The synthetic dataset's tree: three sequences of 18 s."""
    base = tmp_path_factory.mktemp("s3-corpus")
    synth.synthesize(base, seed=0, sequences=3, minutes=0.3)
    return base / synth.OXIOD_ROOT


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``riotlog ARGV`` in this process: its exit status, stdout and stderr."""
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def riotlog(*argv: str, env: dict | None = None, **kw) -> subprocess.Popen:
    """``riotlog ARGV`` as a process of its own (the test's S3 environment inherited)."""
    return subprocess.Popen([sys.executable, "-m", "riotlog", *argv], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})}, **kw)


def objects(url: str) -> dict[str, str]:
    """Every object of the lake ``url``: key -> sha256 of its bytes (each read whole)."""
    s = store.Store(url)
    return {k: hashlib.sha256(s.get(k)[0]).hexdigest() for k in sorted(s.list())}


def files(lake: Path) -> dict[str, str]:
    """Every file of a local lake but its lock files: relative path -> sha256."""
    return {p.relative_to(lake).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(lake.rglob("*"))
            if p.is_file() and names.LAKE_LOCKS not in p.relative_to(lake).parts}


def upload(lake: Path, url: str) -> None:
    """A local lake's files as the objects of ``url`` (a lake made elsewhere, moved)."""
    s = store.Store(url)
    for rel in files(lake):
        s.put(rel, lake / rel)


def whole(url: str, tmp: Path) -> dict[str, str]:
    """Every object of ``url`` downloaded and read: each log through the MCAP reader, its
    CRCs checked; each Parquet file read; the rest's hashes. Returns key -> sha256."""
    s = store.Store(url)
    got = {}
    for key in sorted(s.list()):
        path = tmp / "whole" / key
        path.parent.mkdir(parents=True, exist_ok=True)
        s.get_to(key, path)
        if key.endswith(".mcap"):
            logs.read_all(path)
        elif key.endswith(".parquet"):
            pq.read_table(path)
        elif key.endswith(".json"):
            json.loads(path.read_text())
        got[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    shutil.rmtree(tmp / "whole")
    return got


def test_every_command_writes_the_same_bytes_to_a_folder_and_to_s3(
        s3_lake, corpus, tmp_path, frozen, capsys):
    """ingest (two sequences, then all three into a stage whose cache is gone), a builtin
    split, infer pdr and stationary, eval, diff, layout --lake, runs and splits on a local
    lake and on an s3 lake: every object of the bucket is the local file of its path, byte
    for byte, and no file is missing on either side; what the commands print names the lake
    by its URL, never the stage's folder."""
    part = tmp_path / "part"
    shutil.copytree(corpus, part)
    first = sorted(p for p in part.rglob("syn") if p.is_dir())[0]
    for f in first.iterdir():  # the first sequence's files gone: two of three left
        f.unlink()
    local = tmp_path / "local"
    said: dict[str, list[str]] = {}
    for lake in (str(local), s3_lake):
        out = said.setdefault(lake, [])

        def run(*argv: str, ok: tuple[int, ...] = (0,)) -> None:
            code, o, e = cli(capsys, *argv)
            assert code in ok, (argv, o, e)
            out.extend([o, e])

        run("ingest", str(part), "--lake", lake)
        shutil.rmtree(stage.cache_root(), ignore_errors=True)  # another machine, say
        run("ingest", str(corpus), "--lake", lake)
        run("split", "bs", "--builtin", "by-sequence", "--lake", lake)
        run("infer", "pdr", "--split", "bs", "--lake", lake)
        run("infer", "stationary", "--split", "bs", "--lake", lake)
        run("eval", "--version", "pdr", "stationary", "--split", "bs", "--lake", lake)
        run("diff", "pdr", "stationary", "--split", "bs", "--lake", lake,
            "--out", f"{lake}/reports/the-diff", ok=(0, 1))  # on S3: named by its URL
        run("layout", "--lake", lake, str(tmp_path / f"layout-{len(said)}.json"))
        run("runs", "--lake", lake)
        run("splits", "--lake", lake)
    remote, here = objects(s3_lake), files(local)
    assert sorted(remote) == sorted(here)
    named = [k for k in here if k.endswith(".md")]  # the reports name their lake
    assert len(named) == 2
    for key in named:
        text = (local / key).read_text()
        assert f"Lake `{local}`" in text
        here[key] = hashlib.sha256(text.replace(str(local), s3_lake).encode()).hexdigest()
    assert remote == here
    keys = set(remote)
    assert {f"{names.LAKE_TABLES}/{names.TABLE_SEQUENCES}.parquet", "splits/bs.parquet"} <= keys
    assert sum(k.endswith(".mcap") for k in keys) == 3
    assert any(k.startswith("reports/eval-") and k.endswith(".png") for k in keys)  # the plots
    assert "reports/the-diff/diff.md" in keys
    assert (tmp_path / "layout-1.json").read_bytes() == (tmp_path / "layout-2.json").read_bytes()
    printed = "".join(said[s3_lake])
    assert f"ingest into {s3_lake}" in printed
    assert f"split bs -> {s3_lake}/splits/bs.parquet" in printed
    assert f"report: {s3_lake}/reports/eval-" in printed
    assert f"splits of {s3_lake}" in printed
    assert str(stage.cache_root()) not in printed
    assert "".join(said[str(local)]).count(str(local)) >= 4  # the local lake's said as before


#: every command that takes --lake (test_every_lake_command_is_run_here checks the list)
LAKE_COMMANDS = ("ingest", "split", "splits", "train", "runs", "infer", "eval", "diff",
                 "crossval", "layout", "attention", "sql", "catalog")


def test_every_lake_command_is_run_here():
    """The commands the tests run on an s3 lake are all those that take --lake."""
    from riotlog.app.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    taking = {n for n, p in sub.choices.items()
              if any("--lake" in a.option_strings for a in p._actions)}
    assert taking == set(LAKE_COMMANDS)


def test_train_publishes_its_run_and_every_lake_command_runs_on_s3(
        s3_lake, tmp_path, capsys, one_torch_thread):
    """A tiny train on an s3 lake publishes its run folder (the objects are the stage's files,
    and a fresh stage reads the run back); runs, infer with the run, attention (its log named
    by URL), crossval --dry-run, layout, sql and catalog run on the s3 lake and name it."""
    built = make_training_lake(tmp_path / "made", n_seq=4)
    upload(built, s3_lake)
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps(tiny("riot", epochs_cycle2=0).to_dict()))
    code, out, err = cli(capsys, "train", "--lake", s3_lake, "--split", "seq", "--model", "riot",
                         "--config", str(config), "--name", "t1")
    assert code == 0, (out, err)
    run_keys = {k for k in store.Store(s3_lake).list() if k.startswith("runs/t1/")}
    assert "runs/t1/" + names.RUN_INFO in run_keys and len(run_keys) >= 3, run_keys
    staged = next(p for p in stage.cache_root().iterdir() if p.is_dir())
    for key in run_keys:
        assert (staged / key).read_bytes() == store.Store(s3_lake).get(key)[0], key
    assert (staged / names.LAKE_TABLES / names.TABLE_SAMPLES).is_dir()
    assert not list((staged / names.LAKE_LOGS).glob("*.mcap"))  # training reads no log
    assert str(stage.cache_root()) not in out + err
    shutil.rmtree(stage.cache_root())  # read back by a stage that never saw it written

    code, out, err = cli(capsys, "runs", "--lake", s3_lake)
    assert code == 0 and "t1" in out, (out, err)
    log = sorted(k for k in store.Store(s3_lake).list() if k.endswith(".mcap"))[0]
    steps = [("infer", "t1", "--split", "seq", "--part", "test"),
             ("attention", "t1", "--log", f"{s3_lake}/{log}", "--at", "0.5"),
             ("crossval", "--folds", "2", "--model", "riot", "--config", str(config), "--dry-run"),
             ("layout", str(tmp_path / "layout.json")),
             ("sql", "select count(*) as n from sequences"),
             ("catalog",)]
    for argv in steps:
        code, out, err = cli(capsys, *argv, "--lake", s3_lake)
        assert code == 0, (argv, out, err)
        assert str(stage.cache_root()) not in out + err, (argv, out, err)
    keys = set(store.Store(s3_lake).list())
    assert any(k.startswith("reports/attention-t1/") for k in keys), keys
    assert "lake.duckdb" in keys
    staged = next(p for p in stage.cache_root().iterdir() if p.is_dir())
    assert sum("t1" in logs.log_versions(p) for p in (staged / "logs").glob("*.mcap")) == 1


# --- kills


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> Path:
    """The kill tests' tree: two sequences of 6 s."""
    base = tmp_path_factory.mktemp("s3-pair")
    synth.synthesize(base, seed=1, sequences=2, minutes=0.1)
    return base / synth.OXIOD_ROOT


@pytest.fixture(scope="module")
def base(pair, tmp_path_factory) -> Path:
    """The pair ingested into a local lake (uploaded where a test wants it on S3)."""
    from riotlog.ingest import pipeline

    lake = tmp_path_factory.mktemp("s3-base") / "lake"
    pipeline.ingest(pair, lake)
    return lake


def reset(url: str, lake: Path | None = None, cache: Path | None = None) -> None:
    """The bucket's lake emptied (then ``lake``'s files uploaded), the stages' cache
    emptied (then ``cache`` copied in: a stage as an earlier command left it)."""
    s = store.Store(url)
    for key in s.list():
        s.delete(key)
    if lake is not None:
        upload(lake, url)
    shutil.rmtree(stage.cache_root(), ignore_errors=True)
    if cache is not None:
        shutil.copytree(cache, stage.cache_root())


def snapshot(tmp_path: Path, name: str) -> Path:
    """A copy of the stages' cache as it is now."""
    return Path(shutil.copytree(stage.cache_root(), tmp_path / name))


def killed_at_every_write(url: str, tmp_path: Path, n_writes: int, argv: tuple[str, ...],
                          reset_to, reference: dict[str, str], capsys) -> None:
    """For each write 1..n_writes and once past the last: the lake reset (``reset_to()``),
    ``riotlog ARGV`` killed at that write (SIGKILL, a process of its own; past the last it
    completes); then every object is whole (logs read with their CRCs, Parquet files read),
    no temporary file is an object, and ``riotlog ARGV --no-wait`` run again (at once: the
    killed writer's lease is taken over; every other time from a fresh stage, as another
    machine would) leaves the bucket equal to an unkilled run's, byte for byte."""
    for at in range(1, n_writes + 2):
        reset_to()
        p = riotlog(*argv, env={atomic.KILL_AT_ENV: str(at)})
        _, err = p.communicate(timeout=120)
        assert p.returncode == (0 if at > n_writes else -9), (at, err)
        left = whole(url, tmp_path)
        if at <= n_writes:  # the killed writer's lease stays: the next one takes it over
            assert LEASE in left, at
            del left[LEASE]
        assert not [k for k in left if stage.private(k)], at  # no lock, no temporary file
        beyond = set(left) - set(reference)  # only the journal of what a repair must check
        assert all(k.startswith(names.LAKE_JOURNAL + "/") for k in beyond), (at, beyond)
        if at % 2 == 0:  # repaired from another machine: the bucket says all there is
            shutil.rmtree(stage.cache_root(), ignore_errors=True)
        code, out, err = cli(capsys, *argv, "--no-wait")  # the killed one's lease: taken over
        assert code == 0, (at, out, err)
        assert objects(url) == reference, at


def test_ingest_killed_at_every_write_leaves_whole_objects_and_is_repaired(
        s3_lake, pair, tmp_path, monkeypatch, capsys):
    """ingest into an empty s3 lake, killed at each of its atomic writes: every object in the
    bucket is whole, and the next ingest completes the lake to an unkilled ingest's bytes."""
    from tests.helpers.kills import count_writes

    argv = ("ingest", str(pair), "--lake", s3_lake)
    assert cli(capsys, *argv)[0] == 0
    reference = objects(s3_lake)
    assert sum(k.endswith(".mcap") for k in reference) == 2
    reset(s3_lake)
    n = count_writes(monkeypatch, lambda: main(list(argv)))
    assert n == 4 * 2  # nothing to download: a log, two tables and the sequences table each
    killed_at_every_write(s3_lake, tmp_path, n, argv, lambda: reset(s3_lake), reference, capsys)


def test_infer_killed_at_every_write_leaves_whole_objects_and_is_repaired(
        s3_lake, base, tmp_path, monkeypatch, capsys):
    """infer pdr on an s3 lake whose stage is in step (nothing to download), killed at each
    of its atomic writes (a journal entry, a log, a table a sequence): every object whole,
    and the next infer pdr repairs the lake to an unkilled run's bytes."""
    from tests.helpers.kills import count_writes

    logs_ = [f"{s3_lake}/{names.LAKE_LOGS}/{p.name}"
             for p in sorted((base / names.LAKE_LOGS).glob("*.mcap"))]
    argv = ("infer", "pdr", "--lake", s3_lake, "--log", *logs_)
    reset(s3_lake, base)
    assert cli(capsys, "runs", "--lake", s3_lake)[0] == 0  # the stage pulled, in step
    warm = snapshot(tmp_path, "warm")
    assert cli(capsys, *argv)[0] == 0
    reference = objects(s3_lake)
    assert set(reference) > set(files(base))
    reset(s3_lake, base, warm)
    n = count_writes(monkeypatch, lambda: main(list(argv)))
    assert n == 3 * 2
    killed_at_every_write(s3_lake, tmp_path, n, argv, lambda: reset(s3_lake, base, warm),
                          reference, capsys)
    reset(s3_lake, base, warm)  # interrupted (Ctrl-C) instead: the lease let go at once
    p = riotlog(*argv, env={atomic.KILL_AT_ENV: "2:INT"})
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and err.endswith("riotlog: interrupted\n"), err
    assert LEASE not in whole(s3_lake, tmp_path)
    assert cli(capsys, *argv, "--no-wait")[0] == 0
    assert objects(s3_lake) == reference


def staged_folder() -> Path:
    """The one stage folder of the cache."""
    (folder,) = [p for p in stage.cache_root().iterdir() if p.is_dir()]
    return folder


def staged(folder: Path) -> dict[str, str]:
    """A stage's copies of the lake: relative path -> sha256 (its own files left out)."""
    return {k: v for k, v in files(folder).items() if not stage.private(k)}


def log_urls(url: str, lake: Path) -> list[str]:
    return [f"{url}/{names.LAKE_LOGS}/{p.name}"
            for p in sorted((lake / names.LAKE_LOGS).glob("*.mcap"))]


def test_killed_while_pulling_a_stale_stage_the_next_command_downloads_what_differs(
        s3_lake, base, tmp_path, monkeypatch, capsys):
    """A stage in step with the lake, then the lake changed from another machine (infer pdr:
    two logs rewritten, two tables new); a command pulling the stale stage killed at its first
    download, or at its second: the next command downloads exactly the objects the stage
    still lacks (the one downloaded before the kill not again), and its copies are the
    lake's objects."""
    reset(s3_lake, base)
    assert cli(capsys, "runs", "--lake", s3_lake)[0] == 0
    stale = snapshot(tmp_path, "stale")
    with monkeypatch.context() as m:
        m.setenv(stage.CACHE_ENV, str(tmp_path / "elsewhere"))
        assert cli(capsys, "infer", "pdr", "--lake", s3_lake, "--log",
                   *log_urls(s3_lake, base))[0] == 0
    now = objects(s3_lake)
    before = staged(next(p for p in stale.iterdir() if p.is_dir()))
    changed = sorted(k for k in now if before.get(k) != now[k])
    assert len(changed) == 4, changed
    downloads: list[str] = []
    get_to = store.Store.get_to

    def spied(self, key, path):
        downloads.append(key)
        return get_to(self, key, path)

    monkeypatch.setattr(store.Store, "get_to", spied)
    for at in (1, 2):
        shutil.rmtree(stage.cache_root())
        shutil.copytree(stale, stage.cache_root())
        # runs pulls every object (splits, sql and ingest pull only a few)
        p = riotlog("runs", "--lake", s3_lake, env={atomic.KILL_AT_ENV: str(at)})
        _, err = p.communicate(timeout=120)
        assert p.returncode == -9, err
        downloads.clear()
        code, out, err = cli(capsys, "runs", "--lake", s3_lake)
        assert code == 0, (out, err)
        assert downloads == changed[at - 1:], at
        assert staged(staged_folder()) == now


# --- two writers

#: a writer holding the lake's lock (its lease) until a line on stdin; then, if asked,
#: ``infer stationary`` into every log before letting go. ``elsewhere``: as if on another
#: machine (its pid then says nothing here; a lease left behind must expire)
HOLDER = """
import sys
from riotlog import stage
from riotlog.app import estimators
from riotlog.lake import lock
from riotlog.schemas import names
url, then, where = sys.argv[1:4]
if where == "elsewhere":
    stage._machine = lambda: "another-machine"
with stage.lake_stage(url) as local:
    with lock.lake_locked(local, "riotlog test-holder"):
        print("held", flush=True)
        sys.stdin.readline()
        if then == "infer":
            estimators.infer("stationary", local, log_paths=sorted(
                (local / names.LAKE_LOGS).glob("*.mcap")), log=None)
"""


def holder(url: str, then: str = "", where: str = "here", env: dict | None = None):
    p = subprocess.Popen([sys.executable, "-c", HOLDER, url, then, where], cwd=REPO,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env={**os.environ, **(env or {})})
    assert p.stdout.readline() == "held\n", p.stderr.read()
    return p


def test_a_second_writer_is_refused_with_no_wait_or_waits_and_loses_nothing(
        s3_lake, base, tmp_path, monkeypatch, capsys):
    """While a writer holds an s3 lake (its cache folder too): a second infer --no-wait is
    refused in one line naming the holder (pid, host, command), exit status 2, nothing
    written, and it ran in a temporary stage of its own, since removed; without --no-wait
    it waits, says for whom, and once the first has written its estimates and let go runs
    on what the first wrote: every log then holds both versions."""
    import socket

    reset(s3_lake, base)
    before = objects(s3_lake)
    folders: list[Path] = []
    init = stage.Stage.__init__

    def spied(self, url, local):
        init(self, url, local)
        folders.append(self.local)

    monkeypatch.setattr(stage.Stage, "__init__", spied)
    first = holder(s3_lake, "infer")
    try:
        argv = ("infer", "pdr", "--lake", s3_lake, "--log", *log_urls(s3_lake, base))
        code, out, err = cli(capsys, *argv, "--no-wait")
        assert code == 2, (out, err)
        assert err.count("\n") == 1, err
        assert (f"riotlog: error: {s3_lake}/{LEASE}: held by pid {first.pid} on "
                f"{socket.gethostname()} (riotlog test-holder); not waiting (--no-wait)") in err
        assert {k: v for k, v in objects(s3_lake).items() if k != LEASE} == before
        (used,) = folders
        assert stage.cache_root() not in used.parents and not used.exists()

        second = riotlog(*argv)
        line = second.stderr.readline()
        assert line.startswith(f"riotlog: waiting for pid {first.pid} on "), line
        assert line.rstrip().endswith(f"to release {s3_lake}/{LEASE}"), line
        first.stdin.write("\n")
        first.stdin.flush()
        assert first.wait(timeout=60) == 0, first.stderr.read()
        out, err = second.communicate(timeout=120)
        assert second.returncode == 0, err
    finally:
        first.kill()
    for path in base.joinpath(names.LAKE_LOGS).glob("*.mcap"):
        got = tmp_path / path.name
        store.Store(s3_lake).get_to(f"{names.LAKE_LOGS}/{path.name}", got)
        assert set(logs.log_versions(got)) == {"stationary", "pdr"}, path.name
    assert LEASE not in store.Store(s3_lake).list()
    folders.clear()
    assert cli(capsys, "runs", "--lake", s3_lake)[0] == 0  # the cache, whole: in step
    assert folders == [staged_folder()]
    assert staged(staged_folder()) == objects(s3_lake)


def test_a_killed_holders_lease_is_taken_over(s3_lake, base, monkeypatch, capsys):
    """A holder killed (SIGKILL) leaves its lease: on this machine the next writer takes it
    over at once (its pid is no more); a holder's from another machine is waited out
    (RIOTLOG_LEASE_S) and then taken over; --no-wait is refused meanwhile."""
    reset(s3_lake, base)
    argv = ("infer", "pdr", "--lake", s3_lake, "--log", *log_urls(s3_lake, base))
    monkeypatch.setenv(stage.LEASE_ENV, "4")
    first = holder(s3_lake)
    first.send_signal(signal.SIGKILL)
    first.wait()
    assert LEASE in store.Store(s3_lake).list()
    code, out, err = cli(capsys, *argv, "--no-wait")  # not a moment's wait
    assert code == 0, (out, err)
    assert "waiting" not in err

    first = holder(s3_lake, where="elsewhere")
    first.send_signal(signal.SIGKILL)
    first.wait()
    left = json.loads(store.Store(s3_lake).get(LEASE)[0])
    code, out, err = cli(capsys, *argv, "--no-wait")
    assert code == 2 and f"held by pid {first.pid} on " in err, err
    code, out, err = cli(capsys, *argv)
    assert code == 0, (out, err)
    assert time.time() >= left["expires"]  # waited it out
    assert err.startswith(f"riotlog: waiting for pid {first.pid} on "), err
    assert LEASE not in store.Store(s3_lake).list()


def test_an_object_changed_behind_the_stage_fails_the_publish_in_one_line(
        s3_lake, base, monkeypatch, capsys):
    """Another client PUTs a log while infer works on its stage's copy: infer's publish of
    that log fails in one line (Conflict), exit status 2; the other client's object stays."""
    reset(s3_lake, base)
    key = f"{names.LAKE_LOGS}/{sorted(p.name for p in (base / names.LAKE_LOGS).glob('*'))[0]}"
    refresh = stage.Stage.refresh

    def behind(self, include=None):
        n = refresh(self, include)
        store.Store(s3_lake).put(key, b"another client's bytes")
        return n

    monkeypatch.setattr(stage.Stage, "refresh", behind)
    code, out, err = cli(capsys, "infer", "pdr", "--lake", s3_lake,
                         "--log", *log_urls(s3_lake, base))
    assert code == 2, (out, err)
    assert err == (f"riotlog: error: {s3_lake}/{key}: another writer changed it since it was "
                   "read\n"), err
    assert store.Store(s3_lake).get(key)[0] == b"another client's bytes"


# --- the stage's own bookkeeping


def test_a_stale_copy_or_an_unpublished_leftover_in_the_cache_is_never_published(
        s3_lake, base, pair, capsys):
    """ingest pulls only the sequences table: a log the cache holds an older copy of (the lake
    changed elsewhere since), and a file a killed command committed to the cache but never
    published, are not pushed at its end; the stage drops both."""
    reset(s3_lake, base)
    assert cli(capsys, "runs", "--lake", s3_lake)[0] == 0
    folder = staged_folder()
    key = f"{names.LAKE_LOGS}/{sorted(p.name for p in (base / names.LAKE_LOGS).glob('*'))[0]}"
    store.Store(s3_lake).put(key, b"a newer log, from elsewhere")
    ghost = folder / names.LAKE_LOGS / "ghost.mcap"
    ghost.write_bytes(b"committed here, then killed before its PUT")
    code, out, err = cli(capsys, "ingest", str(pair), "--lake", s3_lake)
    assert code == 0 and "0 ingested, 2 unchanged" in out, (out, err)
    assert store.Store(s3_lake).get(key)[0] == b"a newer log, from elsewhere"
    assert f"{names.LAKE_LOGS}/ghost.mcap" not in store.Store(s3_lake).list()
    assert not ghost.exists() and not (folder / key).exists()


def test_what_a_command_writes_without_an_atomic_commit_is_published_when_it_succeeds(
        s3_lake, base):
    """A file written directly (not through riotlog.atomic) is published at the block's end,
    and a file deleted directly has its object deleted; after an error neither happens, and
    the next stage drops the unpublished file. A folder committed whole (write_folder) is
    published file by file at once."""
    reset(s3_lake, base)
    s = store.Store(s3_lake)
    log = f"{names.LAKE_LOGS}/{sorted(p.name for p in (base / names.LAKE_LOGS).glob('*'))[0]}"
    with pytest.raises(RuntimeError):
        with stage.lake_stage(s3_lake) as local:
            (local / "notes.txt").write_text("direct")
            (local / log).unlink()
            raise RuntimeError("the command failed")
    assert "notes.txt" not in s.list() and log in s.list()
    with stage.lake_stage(s3_lake) as local:
        assert not (local / "notes.txt").exists() and (local / log).exists()
        atomic.write_folder(local / "runs" / "r1", {"run.json": b"{}", "b.bin": b"x"})
        assert {"runs/r1/run.json", "runs/r1/b.bin"} <= set(s.list())
        (local / "notes.txt").write_text("direct")
        (local / log).unlink()
    keys = set(s.list())
    assert "notes.txt" in keys and log not in keys and LEASE not in keys


def test_a_lease_whose_renewals_fail_stops_the_publishing_before_it_runs_out(
        s3_lake, monkeypatch):
    """The store refusing every renewal: once the lease may have expired (less a margin)
    nothing more is published, in one line; a renewal that landed though its answer was
    lost is recognised as this writer's own, and the lease goes on."""
    monkeypatch.setenv(stage.LEASE_ENV, "3")  # renewed every second
    ran_out = "lease ran out before it could be renewed"
    with pytest.raises(stage.RiotlogError, match=ran_out), \
            stage.lake_stage(s3_lake) as local:  # b.txt left to push: refused too
        s = stage.active(local)
        put = s.store.put
        failing = {"lost": 0, "refused": False}

        def flaky(key, data, **kw):
            if key == LEASE and kw.get("if_etag"):
                if failing["refused"]:
                    raise store.StoreError(f"{key}: the store did not answer")
                if failing["lost"]:
                    failing["lost"] -= 1
                    put(key, data, **kw)  # landed, but its answer was lost
                    raise store.StoreError(f"{key}: the answer was lost")
            return put(key, data, **kw)

        monkeypatch.setattr(s.store, "put", flaky)
        with stage.lease(s, LEASE, "riotlog test"):
            failing["lost"] = 1
            time.sleep(1.6)  # the lost answer, then a renewal refused and the owner checked
            assert not failing["lost"] and s.lease_lost is None
            atomic.write_bytes(local / "a.txt", b"a")
            failing["refused"] = True
            time.sleep(3.2)
            with pytest.raises(stage.RiotlogError, match=ran_out):
                atomic.write_bytes(local / "b.txt", b"b")
            failing["refused"] = False
    assert set(store.Store(s3_lake).list()) == {"a.txt"}  # and the lease, still its own, gone
