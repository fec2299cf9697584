"""The run folder ``LAKE/runs/<version>/``: what a training run leaves, and reading it back.

``checkpoint.pt``  the latest state, rewritten at the end of every epoch (see
                   :func:`riotlog.train.trainer.train_run`): ``model_args``, ``config``
                   (the full RunConfig dict), ``model`` (state dict), ``optimizer`` (state
                   dict of the current stage's Adam), ``stage``, ``epoch`` (epochs done),
                   ``cycle``, ``step`` (optimizer steps done), ``best_val_loss``,
                   ``best_epoch``, ``norm`` (:class:`~riotlog.train.data.NormStats` dict),
                   ``rng`` (torch CPU and CUDA generator states), ``history`` (the rows of
                   history.parquet), and ``version``, ``model_kind``, ``split``.
``best.pt``        the weights of the epoch with the lowest validation loss, with
                   ``model_args``, ``config``, ``norm``, ``epoch``, ``cycle``, ``val_loss``.
``run.json``       version, model kind, config, split name, the split's SQL hash and table
                   hashes, code version (riotlog version and git commit), normalisation
                   statistics, window counts, best validation loss and epoch, epochs done of
                   epochs planned, created and updated times (UTC, ISO 8601): one
                   :class:`riotlog.schemas.runinfo.RunInfo`, written by :func:`write_info`
                   and read by :func:`read_info`.
``history.parquet`` one row an epoch (:data:`HISTORY_SCHEMA`).

An ensemble's folder (``riotlog train --seeds N``, :mod:`riotlog.train.ensemble`) holds its
``run.json`` alone, whose ``ensemble`` field lists the member runs (their own folders) and
the sha256 of each one's weights (:func:`weights_sha256`); :func:`write_ensemble` writes it,
the folder and the file in one rename.

Both ``.pt`` files are written with ``torch.save`` and hold tensors, numbers, strings,
None, lists and dicts only: they are read with ``torch.load(..., weights_only=True)``, so
loading a checkpoint runs no pickled code. Every file is written atomically.
"""

from __future__ import annotations

import io
import re
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from riotlog.schemas import names, runinfo
from riotlog.schemas.runinfo import RunInfo
from riotlog.schemas.tables import HISTORY_SCHEMA

import riotlog
from riotlog import atomic
from riotlog.train.config import RunConfig, schedule
from riotlog.errors import InputError, RiotlogError

_VERSION_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def runs_dir(lake: Path) -> Path:
    return Path(lake) / names.LAKE_RUNS


def run_dir(lake: Path, version: str) -> Path:
    return runs_dir(lake) / version


def check_version(version: str) -> str:
    """A run version names a folder and the ``/est/<version>/...`` channels: no slashes."""
    if not _VERSION_RE.match(version):
        raise RiotlogError(f"run name {version!r}: expected letters, digits, '.', '_' or '-', "
                           "starting with a letter or digit")
    return version


# -- writing -------------------------------------------------------------------------------------


def write_pt(path: Path, obj: dict[str, Any]) -> None:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic.write_bytes(path, buf.getvalue())


def write_info(path: Path, info: RunInfo) -> None:
    atomic.write_bytes(path, runinfo.encode(info))


def write_ensemble(lake: Path, info: RunInfo) -> None:
    """The ensemble ``info.version``'s folder with its run.json: a new folder appears whole
    (:func:`riotlog.atomic.write_folder`), an existing ensemble's run.json is replaced."""
    d = run_dir(lake, info.version)
    if (d / names.RUN_INFO).is_file():
        write_info(d / names.RUN_INFO, info)
    else:
        atomic.remove_stale_beside(d)
        atomic.write_folder(d, {names.RUN_INFO: runinfo.encode(info)})


def weights_file(lake: Path, version: str) -> Path:
    """The file :func:`load_run` reads by default: best.pt, else checkpoint.pt."""
    d = run_dir(lake, version)
    best = d / names.RUN_BEST
    return best if best.is_file() else d / names.RUN_CHECKPOINT


def weights_sha256(lake: Path, version: str) -> str:
    """sha256 (hex) of run ``version``'s :func:`weights_file`: an ensemble records its
    members' to notice one trained again."""
    import hashlib

    path = weights_file(lake, version)
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        raise RiotlogError(f"{path}: no such checkpoint") from None
    return h.hexdigest()


def write_history(path: Path, rows: list[dict[str, Any]]) -> None:
    table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in HISTORY_SCHEMA} for r in rows],
                                 schema=HISTORY_SCHEMA)
    atomic.write_parquet(path, table)


# -- reading -------------------------------------------------------------------------------------


def read_pt(path: Path, map_location: Any = "cpu") -> dict[str, Any]:
    """A checkpoint, with ``weights_only=True``; a one-line error if it is missing or bad."""
    import torch

    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except FileNotFoundError:
        raise RiotlogError(f"{path}: no such checkpoint") from None
    except Exception as exc:  # a truncated file, or one holding more than plain data
        raise RiotlogError(f"{path}: not a riotlog checkpoint ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0] if str(exc) else ''})") from exc
    if not isinstance(obj, dict) or "model_args" not in obj or "model" not in obj:
        raise RiotlogError(f"{path}: not a riotlog checkpoint (no model_args / model)")
    return obj


def read_info_file(path: Path) -> RunInfo:
    """A run.json; a one-line :class:`InputError` naming the file (and the line or the key)
    where it is not one."""
    try:
        return runinfo.decode(Path(path).read_bytes())
    except runinfo.RunInfoError as exc:
        raise InputError(path, exc.line, exc.detail) from exc


def read_info(lake: Path, version: str) -> RunInfo:
    path = run_dir(lake, version) / names.RUN_INFO
    if not path.exists():
        known = [r["version"] for r in list_runs(lake)]
        raise RiotlogError(f"{path}: no run {version!r} in {lake} (runs: {', '.join(known) or 'none'})")
    return read_info_file(path)


def read_history(lake: Path, version: str) -> pa.Table:
    return pq.read_table(run_dir(lake, version) / names.RUN_HISTORY)


def list_runs(lake: Path) -> list[dict[str, Any]]:
    """One dict a run (version, model, split, epochs, epochs_planned, best_val_loss,
    best_epoch, created, members: an ensemble's member versions, else None), oldest first.
    Folders without a readable run.json, or with one that is not one, are left out."""
    out = []
    folder = runs_dir(lake)
    if not folder.is_dir():
        return out
    for d in sorted(folder.iterdir()):
        if atomic.TMP_MARK in d.name:  # an ensemble folder not renamed into place
            continue
        path = d / names.RUN_INFO
        if not path.is_file():
            continue
        try:
            info = runinfo.decode(path.read_bytes())
        except (OSError, runinfo.RunInfoError):
            continue
        row = {k: getattr(info, k) for k in ("version", "model", "split", "epochs",
                                             "epochs_planned", "best_val_loss", "best_epoch",
                                             "created")}
        row["version"] = d.name  # the folder names the run, even a copied one
        row["members"] = [m.version for m in info.members] or None
        out.append(row)
    return sorted(out, key=lambda r: (str(r["created"]), str(r["version"])))


def load_run(lake: Path, version: str, *, which: str = "best", device: str = "cpu"):
    """``(model in eval mode, its RunInfo (run.json), NormStats)`` of run ``version``.

    ``which``: "best" (best.pt, the lowest validation loss) or "last" (checkpoint.pt).
    Feed the model ``norm.apply(inputs)`` and window-relative priors; see
    :mod:`riotlog.train.data`.

    An ensemble (run.json's ``ensemble``): an :class:`~riotlog.train.ensemble.Ensemble` of
    its members (each loaded with ``which``), the ensemble's run.json and its first
    member's NormStats (the Ensemble re-standardises for members whose own differ). A
    member missing, or whose best.pt is not the one the ensemble recorded (trained again
    since), is a one-line error.
    """
    from riotlog.train.data import NormStats
    from riotlog.train.models import model_from_args

    if which not in ("best", "last"):
        raise ValueError(f"which must be 'best' or 'last', got {which!r}")
    info = read_info(lake, version)
    if info.members:
        return _load_ensemble(lake, version, info, which, device)
    d = run_dir(lake, version)
    path = d / (names.RUN_BEST if which == "best" else names.RUN_CHECKPOINT)
    if which == "best" and not path.exists():
        path = d / names.RUN_CHECKPOINT
    ckpt = read_pt(path, map_location=device)
    model = model_from_args(ckpt["model_args"])
    model.load_state_dict(ckpt["model"])
    model.to(device)
    model.eval()
    return model, info, NormStats.from_dict(ckpt["norm"])


def _load_ensemble(lake: Path, version: str, info: RunInfo, which: str, device: str):
    from riotlog.train.ensemble import from_members

    loaded = []
    for m in info.members:
        if not (run_dir(lake, m.version) / names.RUN_INFO).is_file():
            raise RiotlogError(f"ensemble {version}: member run {m.version} is missing from "
                               f"{runs_dir(lake)}")
        sha = weights_sha256(lake, m.version)
        if sha != m.sha256:
            raise RiotlogError(f"ensemble {version}: member {m.version} was trained again since "
                               f"the ensemble was made ({weights_file(lake, m.version).name} "
                               f"sha256 {sha[:12]}, recorded {m.sha256[:12]}); run its riotlog "
                               f"train --seeds {len(info.members)} --name {version} again")
        model, minfo, norm = load_run(lake, m.version, which=which, device=device)
        if minfo.members:
            raise RiotlogError(f"ensemble {version}: member {m.version} is an ensemble itself")
        loaded.append((model, minfo, norm))
    ens = from_members(version, loaded, info).to(device)
    ens.eval()
    return ens, info, loaded[0][2]


__all__ = [
    "HISTORY_SCHEMA",
    "check_version",
    "list_runs",
    "load_run",
    "read_history",
    "read_info",
    "read_info_file",
    "read_pt",
    "run_dir",
    "runs_dir",
    "weights_file",
    "weights_sha256",
    "write_ensemble",
    "write_history",
    "write_info",
    "write_pt",
]


# --- resuming a run ------------------------------------------------------------------------------
#: TrainConfig fields that may change on --resume: the rest must equal the run's.
RESUMABLE_CHANGES = ("epochs_cycle1", "epochs_cycle2", "epochs_attitude", "device", "num_workers")


def _first_difference(a: Any, b: Any, prefix: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b)):
            d = _first_difference(a.get(key), b.get(key), f"{prefix}{key}.")
            if d is not None:
                return d
        return None
    return None if a == b else (prefix[:-1], a, b)


def check_resumable(saved: RunConfig, new: RunConfig, done_cycles: list[int], where: Path) -> None:
    """A config may resume a run if only epochs, device or num_workers differ and its
    schedule starts with the cycles of the epochs already done."""
    old, now = saved.to_dict(), new.to_dict()
    for key in RESUMABLE_CHANGES:
        old["train"].pop(key, None)
        now["train"].pop(key, None)
    diff = _first_difference(old, now)
    if diff is not None:
        key, a, b = diff
        raise RiotlogError(f"{where}: cannot resume with this config: {key} is {b!r}, the run's is {a!r} "
                           f"(only {', '.join('train.' + k for k in RESUMABLE_CHANGES)} may change)")
    plan = schedule(new)
    if plan[: len(done_cycles)] != done_cycles:
        raise RiotlogError(f"{where}: cannot resume with this config: the run has done {len(done_cycles)} "
                           f"epochs of cycles {_runs_of(done_cycles)}, and the config's schedule is "
                           f"{_runs_of(plan)}")


def _runs_of(cycles: list[int]) -> str:
    """``[1, 1, 2]`` -> ``"[cycle 1 x 2, cycle 2 x 1]"``."""
    from itertools import groupby

    return "[" + ", ".join(f"cycle {c} x {len(list(g))}" for c, g in groupby(cycles)) + "]"


# --- provenance ---------------------------------------------------------------------------------
def git_commit() -> str | None:
    """The commit of the source tree riotlog is imported from, if git tracks it (an editable
    install of a checkout); None for an installed package, or where git is missing."""
    here = Path(riotlog.__file__).resolve().parent
    try:
        tracked = subprocess.run(["git", "ls-files", "--error-unmatch", "__init__.py"], cwd=here,
                                 capture_output=True, text=True, timeout=5, check=False)
        if tracked.returncode != 0:
            return None
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                           timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    out = r.stdout.strip()
    return out if r.returncode == 0 and out else None
