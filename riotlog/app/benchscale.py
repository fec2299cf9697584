"""``riotlog bench scale``: the engine and the object store against the same work done here.

On the sequences of an OxIOD tree (``--root``; ``$RIOTLOG_OXIOD_ROOT`` or ``../shared/oxiod``
unless given: the 32 sequences of OxIOD), with an S3 server of its own on 127.0.0.1 (moto's
server mode: :class:`S3Server`) and a local Ray cluster of :data:`JOBS` CPUs, started once and
kept for every round, two comparisons, each repeat running both sides back to back in
alternating order (:func:`riotlog.timing.interleaved`):

* ingest: ``riotlog ingest ROOT --lake s3://BUCKET/lake --ray --jobs 2`` (every sequence a
  Ray task writing its objects itself, the driver committing the sequences table) against
  ``riotlog ingest ROOT --lake FOLDER --jobs 2``; each round into a new, empty lake (the last
  round's objects and the stage's cache removed before the clock starts, as ``bench ingest``
  does); ``ingest_ratio`` = Ray on S3 / jobs on the folder, target <= :data:`TARGET_RATIO`.
* inferring: ``riotlog infer stationary`` of every sequence of those lakes, ``--ray --jobs 2``
  on the S3 lake against ``--jobs 2`` on the folder; ``infer_ratio`` likewise.

Each side is what the command does, called in this process: an ``s3://`` lake through
:func:`riotlog.app.remote.lake_args` (the driver's stage pulled, every commit published),
then the library function the command calls. The startup of the cluster and of the server
is reported apart (``ray_start_s``): a cluster is started once for many commands. The Ray
workers stay warm from round to round (their imports done) while a ``--jobs`` pool is
spawned by every command: the first round of each side is in ``rounds``.

``ray_task_overhead_ms``: :data:`OVERHEAD_TASKS` empty tasks through
:func:`riotlog.engine.run` on the same cluster (after a first batch that starts its
workers), the wall time a task; the median of ``repeats`` batches.

``requests_per_sequence`` (and ``bytes_up_per_sequence``, ``bytes_down_per_sequence``): the
object-store requests of a round of the Ray ingest and of the Ray infer (the driver's and
those its tasks send back with their results: :func:`riotlog.store.stats`), per sequence.
The folder sides send none. With the sequences' durations (the lake's sequences table),
``cpu_s_per_sequence_minute`` is each side's median wall time times its CPUs over the
minutes recorded: what ``docs/scaling.md`` extrapolates from.

Spread: (max - min) / median of the repeats, for each median reported.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import secrets
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

from riotlog.errors import RiotlogError
from riotlog.timing import DEFAULT_REPEATS, interleaved, spread, summarise

TARGET_RATIO = 1.5  #: Ray on the S3 lake / ``--jobs 2`` on a folder, ingest and infer alike
JOBS = 2  #: the CPUs of both sides: Ray's local cluster and the --jobs pool
OVERHEAD_TASKS = 200  #: empty tasks a measure of Ray's per-task overhead
ESTIMATOR = "stationary"
ROOT_ENV = "RIOTLOG_OXIOD_ROOT"
DEFAULT_ROOT = "../shared/oxiod"
BUCKET = "riotlog-bench"
SERVER_START_S = 60.0


def default_root() -> Path:
    return Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)


# --- the S3 server -------------------------------------------------------------------------------
class S3Server:
    """moto's S3 server on a free port of 127.0.0.1, its output in ``log``; ``env`` points a
    client (and riotlog's store) at it."""

    def __init__(self, log: Path) -> None:
        try:
            import moto.server  # noqa: F401 - its presence, before a process is started for it
        except ImportError as e:
            raise RiotlogError("bench scale: moto's S3 server is not installed "
                               "(pip install 'moto[server]')") from e
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(self.port)],
            stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + SERVER_START_S
        while True:
            try:
                urllib.request.urlopen(self.endpoint + "/moto-api/", timeout=1)
                break
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    self.stop()
                    raise RiotlogError(f"bench scale: moto's S3 server did not start on "
                                       f"{self.endpoint}; its output: {log}")
                time.sleep(0.1)
        secret = secrets.token_hex(8)  # moto takes any credentials; these are the bench's own
        self.env = {"AWS_ENDPOINT_URL": self.endpoint, "AWS_ACCESS_KEY_ID": "riotlog-bench",
                    "AWS_SECRET_ACCESS_KEY": secret, "AWS_REGION": "us-east-1"}

    def bucket(self, name: str) -> str:
        urllib.request.urlopen(urllib.request.Request(f"{self.endpoint}/{name}", method="PUT"),
                               timeout=10)
        return name

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


@contextlib.contextmanager
def _environ(env: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``env`` set while the block runs (the Ray workers take the
    driver's ``AWS_*`` and ``RIOTLOG_*`` when the cluster starts)."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# --- the commands, as the CLI runs them ----------------------------------------------------------
@contextlib.contextmanager
def _lake(command: str, lake: str, ray: str | None) -> Iterator[tuple[Path, str | None]]:
    """The lake as ``riotlog COMMAND --lake LAKE --jobs 2 [--ray]`` has it: (its local
    folder, its URL where it is on the object store), through the CLI's own wrapper (what
    the driver pulls depends on ``--ray`` and ``--jobs``)."""
    from riotlog.app import remote

    args = argparse.Namespace(command=command, lake=lake, ray=ray, jobs=JOBS)
    with remote.lake_args(args):
        yield Path(args.lake), getattr(args, "lake_url", None)


def _ingest(root: Path, lake: str, ray: str | None) -> None:
    from riotlog.ingest import pipeline

    with _lake("ingest", lake, ray) as (local, url):
        report = pipeline.ingest(root, local, jobs=JOBS, ray=ray, lake_url=url)
    if report.failed:
        raise RiotlogError(f"bench scale: ingest into {lake} failed: {report.failed[0].error}")


def _infer(lake: str, ray: str | None) -> None:
    from riotlog.app import estimators

    with _lake("infer", lake, ray) as (local, url):
        report = estimators.infer(ESTIMATOR, local, jobs=JOBS, ray=ray, lake_url=url, log=None)
    if report.failed:
        raise RiotlogError(f"bench scale: infer {ESTIMATOR} on {lake} failed: {report.failed[0]}")


def _clear(url: str) -> None:
    """Every object under ``url`` deleted, and the stages of this process's cache (the
    bench's own: ``RIOTLOG_CACHE`` is its temporary folder's)."""
    from riotlog import stage, store

    s = store.Store(url)
    for key in s.list():
        s.delete(key)
    shutil.rmtree(stage.cache_root(), ignore_errors=True)


def _bytes(folder: Path) -> int:
    """Bytes of the lake's files under ``folder`` (its lock files and stage files not)."""
    from riotlog import stage

    return sum(p.stat().st_size for p in folder.rglob("*")
               if p.is_file() and not stage.private(p.relative_to(folder).as_posix()))


def _noop() -> None:
    return None


def _task_overhead(tasks: int) -> float:
    """Seconds a task of ``tasks`` empty ones through :func:`riotlog.engine.run` on the
    running cluster."""
    from riotlog import engine

    failed: list[BaseException] = []

    def done(i: int, result: object, error: BaseException | None) -> None:
        if error is not None:
            failed.append(error)

    t0 = time.perf_counter()
    engine.run(_noop, [()] * tasks, done, jobs=JOBS, ray=engine.RAY_LOCAL)
    seconds = time.perf_counter() - t0
    if failed:
        raise RiotlogError(f"bench scale: an empty Ray task failed: {failed[0]}")
    return seconds / tasks


def _per_sequence(counts: dict[str, int], n: int) -> tuple[float, float, float]:
    return (round(counts["requests"] / n, 1), round(counts["bytes_up"] / n),
            round(counts["bytes_down"] / n))


# --- the bench -----------------------------------------------------------------------------------
def bench_scale(root: Path | None = None, repeats: int = DEFAULT_REPEATS) -> dict:
    try:
        import ray as ray_module
    except ImportError as e:
        raise RiotlogError("bench scale: Ray is not installed (pip install 'riotlog[cluster]')") from e

    from riotlog import engine, store
    from riotlog.ingest import oxiod
    from riotlog.lake import tables
    from riotlog.schemas import names

    root = Path(root) if root is not None else default_root()
    if not root.is_dir():
        raise RiotlogError(f"{root}: no OxIOD tree here (give --root OXIOD or set {ROOT_ENV})")
    n = len(oxiod.discover(root).sequences)
    if not n:
        raise RiotlogError(f"{root}: no syn/imuK.csv + viK.csv (or tangoK.csv) pairs under it")
    if ray_module.is_initialized():
        raise RiotlogError("bench scale: Ray is initialised in this process already; the bench "
                           "starts its own cluster")
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="riotlog-bench-scale-")))
        t0 = time.perf_counter()
        server = S3Server(tmp / "moto.log")
        stack.callback(server.stop)
        url = f"s3://{server.bucket(BUCKET)}/lake"
        stack.enter_context(_environ({**server.env, "RIOTLOG_CACHE": str(tmp / "stages")}))
        engine.ray_init(engine.RAY_LOCAL, JOBS)
        stack.callback(ray_module.shutdown)
        _task_overhead(JOBS)  # the cluster's workers started
        start_s = time.perf_counter() - t0
        overheads = [_task_overhead(OVERHEAD_TASKS) for _ in range(repeats)]

        folder = tmp / "lake"
        counts: dict[str, dict[str, int]] = {}
        sizes: dict[str, int] = {}

        def ray_ingest() -> float:
            _clear(url)
            store.reset_stats()
            t = time.perf_counter()
            _ingest(root, url, engine.RAY_LOCAL)
            seconds = time.perf_counter() - t
            counts["ingest"] = store.stats()
            return seconds

        def jobs_ingest() -> float:
            shutil.rmtree(folder, ignore_errors=True)
            t = time.perf_counter()
            _ingest(root, str(folder), None)
            seconds = time.perf_counter() - t
            sizes["lake"], sizes["logs"] = _bytes(folder), _bytes(folder / names.LAKE_LOGS)
            return seconds

        def ray_infer() -> float:
            store.reset_stats()
            t = time.perf_counter()
            _infer(url, engine.RAY_LOCAL)
            seconds = time.perf_counter() - t
            counts["infer"] = store.stats()
            return seconds

        ingest = interleaved({"ray_s3": ray_ingest, "jobs_folder": jobs_ingest}, repeats)
        infer = interleaved({"ray_s3": ray_infer,
                             "jobs_folder": lambda: _infer(str(folder), None)}, repeats)
        rows = tables.read_sequences(folder).to_pylist()
    minutes = sum(r["duration_s"] for r in rows) / 60.0
    ing, inf = summarise(ingest, "ray_s3", "jobs_folder"), summarise(infer, "ray_s3", "jobs_folder")
    per = {k: _per_sequence(counts[k], n) for k in ("ingest", "infer")}
    return {
        "root": str(root), "sequences": n, "sequence_minutes": round(minutes, 2),
        "jobs": JOBS, "repeats": repeats, "ray_start_s": round(start_s, 2),
        "ingest": ing, "ingest_ratio": round(ing["ray_s3_s"] / ing["jobs_folder_s"], 3),
        "infer": inf, "infer_ratio": round(inf["ray_s3_s"] / inf["jobs_folder_s"], 3),
        "target_ratio": TARGET_RATIO,
        "ray_task_overhead_ms": round(statistics.median(overheads) * 1e3, 3),
        "ray_task_overhead_spread": round(spread(overheads), 3),
        "overhead_tasks": OVERHEAD_TASKS,
        "lake_bytes_per_sequence": round(sizes["lake"] / n),
        "log_bytes_per_sequence": round(sizes["logs"] / n),
        "requests_per_sequence": {k: v[0] for k, v in per.items()},
        "bytes_up_per_sequence": {k: v[1] for k, v in per.items()},
        "bytes_down_per_sequence": {k: v[2] for k, v in per.items()},
        "cpu_s_per_sequence_minute": {
            side: {k: round(s[f"{k}_s"] * JOBS / minutes, 4) for k in ("ray_s3", "jobs_folder")}
            for side, s in (("ingest", ing), ("infer", inf))},
        "rounds": {"ingest": {k: [round(x, 3) for x in v] for k, v in ingest.items()},
                   "infer": {k: [round(x, 3) for x in v] for k, v in infer.items()}},
    }


def format_scale(r: dict) -> list[str]:
    ok = lambda ratio: "meets" if ratio <= TARGET_RATIO else "MISSES"  # noqa: E731
    lines = [
        f"scale: {r['sequences']} sequences of {r['root']} ({r['sequence_minutes']:.1f} min "
        f"recorded), a local Ray cluster of {r['jobs']} CPUs and moto's S3 server on 127.0.0.1 "
        f"(started in {r['ray_start_s']:.1f} s, apart); {r['repeats']} interleaved repeats, "
        "medians (spread = (max - min) / median)",
    ]
    folder = f"--jobs {r['jobs']} on a local folder"
    for what, title in (("ingest", "ingest"), ("infer", f"infer {ESTIMATOR}")):
        s, ratio = r[what], r[f"{what}_ratio"]
        lines += [
            f"  {title}:",
            f"    {'--ray on the S3 lake':28}{s['ray_s3_s']:8.2f} s  (spread "
            f"{s['ray_s3_spread']:.2f})",
            f"    {folder:28}{s['jobs_folder_s']:8.2f} s  (spread "
            f"{s['jobs_folder_spread']:.2f})",
            f"    {what}_ratio {ratio:.3f}  (per round: median {s['pair_ratio_median']:.3f}, "
            f"spread {s['pair_ratio_spread']:.2f}; {ok(ratio)} the target <= {TARGET_RATIO:g})",
        ]
    req, up, down = (r["requests_per_sequence"], r["bytes_up_per_sequence"],
                     r["bytes_down_per_sequence"])
    lines.append(f"  ray_task_overhead_ms {r['ray_task_overhead_ms']:.2f} a task "
                 f"({r['overhead_tasks']} empty tasks; spread "
                 f"{r['ray_task_overhead_spread']:.2f})")
    for what, of in (("ingest", f"the lake's files of a sequence: "
                                f"{r['lake_bytes_per_sequence'] / 2**20:.2f} MiB"),
                     ("infer", f"its log before: {r['log_bytes_per_sequence'] / 2**20:.2f} MiB")):
        lines.append(f"  requests_per_sequence {what}: {req[what]:.1f} requests, "
                     f"{up[what] / 2**20:.2f} MiB up, {down[what] / 2**20:.2f} MiB down ({of})")
    return lines
