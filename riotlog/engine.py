"""Where per-sequence work runs: here, in ``--jobs N`` processes, or on a Ray cluster.

:func:`run` calls ``fn(*args)`` for every ``args`` of a list and hands each result (or the
exception it raised) to ``done`` in the order they finish, in the calling process: the
driver. ``fn`` and its arguments must be picklable module-level objects; its results
should be small (a row, a figure): the workers read and write the lake themselves.

``ray=None`` runs on this machine: in the calling process (``jobs=1``) or in a pool of
``jobs`` spawned processes. ``ray="local"`` starts a local Ray cluster of ``jobs`` CPUs
(all of this machine's where ``jobs`` is 1) for the call; ``ray="auto"`` joins the running
cluster ``ray start`` made (or the one ``RAY_ADDRESS`` names); any other value is a
cluster's address (``ray://host:10001``, ``host:6379``). One Ray task a call, one CPU each.
The workers get this process's object-store settings (``AWS_*``) and riotlog's own
(``RIOTLOG_*``) through Ray's runtime environment.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from riotlog.errors import RiotlogError

RAY_LOCAL = "local"  #: --ray without an address: a local cluster for the command
RAY_AUTO = "auto"
ENV_PREFIXES = ("AWS_", "RIOTLOG_", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

Done = Callable[[int, Any, BaseException | None], None]


def _ignore_interrupts() -> None:
    """A worker's start: a terminal's Ctrl-C reaches the whole process group, and the
    interrupt is the driver's to handle (it cancels what has not started)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_env() -> dict[str, str]:
    """The environment a worker needs from the driver's: the object store's endpoint and
    credentials, riotlog's settings."""
    return {k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIXES)}


def run(fn: Callable[..., Any], calls: Sequence[tuple], done: Done, *, jobs: int = 1,
        ray: str | None = None) -> None:
    """``fn(*calls[i])`` for every i, ``done(i, result, None)`` or ``done(i, None, error)`` as
    each finishes. ``KeyboardInterrupt`` cancels what has not started and is raised."""
    if jobs < 1:
        raise RiotlogError(f"--jobs must be at least 1 (got {jobs})")
    if not calls:
        return
    if ray is not None:
        _run_ray(fn, calls, done, jobs, ray)
    elif jobs == 1:
        for i, args in enumerate(calls):
            try:
                result = fn(*args)
            except (RiotlogError, OSError) as e:
                done(i, None, e)
            else:
                done(i, result, None)
    else:
        _run_pool(fn, calls, done, jobs)


def _run_pool(fn: Callable[..., Any], calls: Sequence[tuple], done: Done, jobs: int) -> None:
    # spawn, not fork: a fork of a process running polars' or zstd's threads can deadlock
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(calls), os.cpu_count() or 1),
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_interrupts)
    try:
        index: dict[Future, int] = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
        pending = set(index)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                e = f.exception()
                done(index[f], None if e else f.result(), e)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def ray_init(address: str, cpus: int) -> bool:
    """Connect to (or start) the cluster; whether this call started it (and must shut it
    down). A one-line error where Ray is missing or the cluster cannot be reached."""
    try:
        import ray
    except ImportError as e:
        raise RiotlogError("--ray: Ray is not installed (pip install 'riotlog[cluster]')") from e
    if ray.is_initialized():
        return False
    runtime_env = {"env_vars": worker_env()}
    quiet = logging.getLogger("ray")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # its start-up notes (token auth, ...) are not riotlog's lines
    try:
        if address == RAY_LOCAL:
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False,
                     runtime_env=runtime_env, configure_logging=False)
        else:  # "auto": the cluster `ray start` made here, or RAY_ADDRESS's
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False,
                     configure_logging=False)
    except ConnectionError as e:
        raise RiotlogError(f"--ray {address}: no Ray cluster there ({_first_line(e)})") from e
    finally:
        quiet.setLevel(level)
    return True


def _run_ray(fn: Callable[..., Any], calls: Sequence[tuple], done: Done, jobs: int,
             address: str) -> None:
    import ray

    started = ray_init(address, jobs if jobs > 1 else (os.cpu_count() or 1))
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        index = {task.remote(*args): i for i, args in enumerate(calls)}
        pending = list(index)
        try:
            while pending:
                finished, pending = ray.wait(pending, num_returns=1)
                for ref in finished:
                    try:
                        result, error = ray.get(ref), None
                    except ray.exceptions.RayTaskError as e:
                        result, error = None, _cause(e)
                    except ray.exceptions.RayError as e:  # a worker died, a node was lost
                        result, error = None, RiotlogError(f"a Ray worker failed: {e}")
                    done(index[ref], result, error)
        except KeyboardInterrupt:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def _first_line(e: BaseException) -> str:
    lines = str(e).strip().splitlines()
    return lines[0] if lines else type(e).__name__


def _cause(e: BaseException) -> BaseException:
    """The exception a task raised, out of Ray's wrapper."""
    cause = getattr(e, "cause", None)
    return cause if isinstance(cause, BaseException) else RiotlogError(str(e).splitlines()[-1])
