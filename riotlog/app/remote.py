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
from riotlog.errors import RiotlogError
from riotlog.schemas import names


def _only(*keys: str) -> Callable[[str], bool]:
    return lambda key: key in keys


def _under(*folders: str, keys: tuple[str, ...] = ()) -> Callable[[str], bool]:
    """The objects directly in ``folders`` (not in their subfolders), and ``keys``."""
    return lambda key: key in keys or key.rpartition("/")[0] in folders


_SEQUENCES = f"{names.LAKE_TABLES}/{names.TABLE_SEQUENCES}.parquet"

#: what a command pulls of the lake before it starts (None: everything)
PULLS: dict[str, Callable[[str], bool] | None] = {
    # ingest reads the sequences table; it knows the logs and tables it may skip by listing
    "ingest": _only(_SEQUENCES),
    # the views read the objects where they are (riotlog.lake.catalog): the listing is enough
    "sql": _only(),
    "catalog": _only(),
    # a split hashes every byte of the three tables it reads, and its query reads the copies
    "split": _under(f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}",
                    f"{names.LAKE_TABLES}/{names.TABLE_WINDOWS}", keys=(_SEQUENCES,)),
    "splits": _under(names.LAKE_SPLITS, keys=(_SEQUENCES,)),
    # training reads the tables, its split and its run, never a log or an estimate
    "train": lambda key: not key.startswith((f"{names.LAKE_LOGS}/",
                                             f"{names.LAKE_TABLES}/{names.TABLE_ESTIMATES}/")),
}


def _inside(value: object, url: str, local: str) -> object:
    """An argument naming an object of the lake (``s3://bucket/lake/logs/x.mcap``) as the
    path of its file in the stage; anything else as it is."""
    if isinstance(value, list):
        return [_inside(v, url, local) for v in value]
    if isinstance(value, str) and store.is_url(value):
        if value.rstrip("/") == url:
            return local
        if value.startswith(url + "/"):
            return local + "/" + value[len(url) + 1:]
    return value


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


#: the arguments that may name objects anywhere (ingest's ROOT: a tree kept as objects)
URL_ARGUMENTS = ("root",)


def _refuse_urls(args: argparse.Namespace, url: str | None) -> None:
    """An ``s3://`` argument that is no object of the ``s3://`` lake (or given with a local
    lake) in one line, before anything is written: the command would take it for a folder
    named ``s3:``."""
    for name, value in vars(args).items():
        if name in ("lake", *URL_ARGUMENTS):
            continue
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and store.is_url(v) and not (
                    url is not None and (v.rstrip("/") == url or v.startswith(url + "/"))):
                where = f"inside the lake {url}" if url else "with an s3:// --lake"
                raise RiotlogError(f"{v}: an s3:// path here must be an object {where} "
                                   "(or give a local path)")


@contextmanager
def lake_args(args: argparse.Namespace) -> Iterator[None]:
    """Where ``args.lake`` is an ``s3://`` URL, the block runs with ``args.lake`` the local
    folder of its stage (and ``args.lake_url`` the URL); other arguments naming objects of
    the lake (``--log s3://bucket/lake/logs/x.mcap``, ``--out s3://bucket/lake/reports/r``)
    name their files in the stage."""
    url = getattr(args, "lake", None)
    if not store.is_url(url):
        _refuse_urls(args, None)
        yield
        return
    url = store.Store(url).url  # one spelling: no trailing slash
    _refuse_urls(args, url)
    of_args = PULLS_OF_ARGS.get(args.command)
    include = of_args(args) if of_args else PULLS.get(args.command)
    with stage.lake_stage(url, include=include) as local:
        for name, value in vars(args).items():
            if name != "lake":
                setattr(args, name, _inside(value, url, str(local)))
        args.lake, args.lake_url = str(local), url
        yield
