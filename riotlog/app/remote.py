"""Commands on an object-store lake: ``--lake s3://bucket/prefix`` through a local stage.

Every command that takes ``--lake`` accepts an ``s3://`` URL. The command then works on the
lake's stage (:mod:`riotlog.stage`): the objects it reads are pulled into the stage's folder
(kept in ``RIOTLOG_CACHE``, so a second command downloads only what changed), every file it
commits is published as one object at the moment it lands, and the lake's lock is a lease
object too. What each command pulls is :data:`PULLS`' say; the rest is known by its listing
and pulled where it is read (:func:`riotlog.stage.local`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from riotlog import stage, store
from riotlog.schemas import names


def _only(*keys: str) -> Callable[[str], bool]:
    return lambda key: key in keys


#: what a command pulls of the lake before it starts (None: everything)
PULLS: dict[str, Callable[[str], bool] | None] = {
    # ingest reads the sequences table; it knows the logs and tables it may skip by listing
    "ingest": _only(f"{names.LAKE_TABLES}/{names.TABLE_SEQUENCES}.parquet"),
}


def _without_logs(args: argparse.Namespace) -> Callable[[str], bool] | None:
    """infer and eval in tasks (``--ray``, ``--jobs``): each task pulls its own log; the
    command itself reads the small tables only."""
    if getattr(args, "ray", None) is None and getattr(args, "jobs", 1) == 1:
        return None
    left_out = (f"{names.LAKE_LOGS}/", f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/",
                f"{names.LAKE_TABLES}/{names.TABLE_WINDOWS}/")
    return lambda key: not key.startswith(left_out)


#: what a command pulls where that depends on its arguments (before :data:`PULLS`)
PULLS_OF_ARGS: dict[str, Callable[[argparse.Namespace], Callable[[str], bool] | None]] = {
    "infer": _without_logs,
    "eval": _without_logs,
}


@contextmanager
def lake_args(args: argparse.Namespace) -> Iterator[None]:
    """Where ``args.lake`` is an ``s3://`` URL, the block runs with ``args.lake`` the local
    folder of its stage (and ``args.lake_url`` the URL)."""
    url = getattr(args, "lake", None)
    if not store.is_url(url):
        yield
        return
    of_args = PULLS_OF_ARGS.get(args.command)
    include = of_args(args) if of_args else PULLS.get(args.command)
    with stage.lake_stage(url, include=include) as local:
        args.lake, args.lake_url = str(local), url
        yield
