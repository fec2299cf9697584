"""``riotlog crossval``: K-fold cross-validation of a model over a lake, one pooled report.

The stages, in order, each skipped where what it makes is there and current:

1. the baselines (stationary, PDR) on every sequence: skipped for a log whose estimate of
   the baseline was stamped by this code (the ``riotlog.estimate`` record's
   ``names.ESTIMATE_MADE_FROM_KEY``);
2. for each fold I of K:

   a. the split ``NAME-foldI``: the built-in ``kfold`` with params folds=K, fold=I,
      seed=``fold_seed``; current where a split of that name was made by that built-in with
      those params from the lake's tables as they are now (their hashes);
   b. the run ``NAME-foldI`` trained on it (:func:`riotlog.train.trainer.train_run`; with
      ``seeds`` N > 1, an ensemble of N members): done where its ``run.json`` says it was
      trained on this very split (its SQL and table hashes), with a config that
      :func:`riotlog.train.runs.check_resumable` accepts, all the config's epochs done; a run
      with epochs left is resumed from its checkpoint; a run of another model, split or
      config is an error (nothing is retrained behind the user's back);
   c. ``riotlog infer NAME-foldI`` on the split's test part, then each variant
      ``NAME-foldI-VARIANT`` (``ekf``: the filter over the run's window steps): skipped
      where every test log holds the version stamped with the run's last update and this
      code;

3. the pooled evaluation and report (:mod:`riotlog.eval.crossval`), always made again (it
   reads the logs: seconds).

A killed crossval, run again, continues where it stopped: a killed training run resumes
from its last checkpoint, a killed infer is repaired by the next (its journal). ``dry_run``
prints what each stage would do and writes nothing. ``ray``: every infer and the pooled
evaluation run one task a sequence on that Ray cluster (training runs here, or under
``torchrun``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import riotlog
from riotlog.errors import RiotlogError
from riotlog.eval import crossval as pooled
from riotlog.lake import logs, splits, tables
from riotlog.odometry import infer as odometry_infer
from riotlog.odometry.estimator import Estimate, Estimator, SequenceInput
from riotlog.schemas import names

BUILTIN_SPLIT = "kfold"  #: riotlog/lake/splits_sql/kfold.sql
BASELINES = (names.VERSION_STATIONARY, names.VERSION_PDR)  #: estimated on every sequence
_VARIANT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._]*$")

Log = Callable[[str], None]
#: ``progress_for(label)``: a context manager yielding a ``(done, total)`` callback
ProgressFor = Callable[[str], AbstractContextManager[Callable[[int, int], None] | None]]


def _no_progress(label: str) -> AbstractContextManager[None]:
    return nullcontext(None)


@dataclass(frozen=True)
class Plan:
    """What a crossval is asked to do, checked."""

    lake: Path
    name: str
    model: str
    config: Any  #: the resolved RunConfig
    folds: int
    fold_seed: int
    seeds: int
    variants: tuple[str, ...]
    ray: str | None = None  #: the Ray cluster the infers and the evaluation run on (None: here)
    lake_url: str | None = None  #: the s3:// lake ``lake`` is the stage of

    def split(self, fold: int) -> str:
        return f"{self.name}{names.CROSSVAL_FOLD_INFIX}{fold}"

    def run(self, fold: int) -> str:
        return self.split(fold)

    def params(self, fold: int) -> dict[str, str]:
        return {"folds": str(self.folds), "fold": str(fold), "seed": str(self.fold_seed)}


def default_name(model: str, config: str | None) -> str:
    """The name a crossval's splits, runs and report take: the config's (``riot-small`` for
    ``--model riot``; a JSON file's stem; a built-in's name)."""
    if config is None:
        return f"{model}-small"
    return Path(config).stem if config.endswith(".json") or Path(config).exists() else config


def plan(lake: Path, *, folds: int, model: str, config: str | None = None, seeds: int = 1,
         name: str | None = None, variants: list[str] | tuple[str, ...] = (),
         fold_seed: int = 0, ray: str | None = None, lake_url: str | None = None) -> Plan:
    """The checked plan; a RiotlogError in one line for bad input, before anything is written."""
    from riotlog.train import runs
    from riotlog.train.config import MODEL_KINDS, resolve_config

    lake = Path(lake)
    if model not in MODEL_KINDS:
        raise RiotlogError(f"unknown model {model!r} (known: {', '.join(MODEL_KINDS)})")
    if folds < 2:
        raise RiotlogError(f"--folds {folds}: a cross-validation needs at least 2 folds")
    if seeds < 1:
        raise RiotlogError(f"--seeds {seeds}: expected 1 or more")
    for v in variants:
        if not _VARIANT.match(v):
            raise RiotlogError(f"--variant {v!r}: expected a suffix of letters, digits, '.' or "
                               "'_' (ekf: the version RUN-ekf)")
    if len(set(variants)) != len(variants):
        raise RiotlogError(f"--variant {' '.join(variants)}: a variant given twice")
    if seeds > 1:
        import inspect

        from riotlog.train import trainer

        if "seeds" not in inspect.signature(trainer.train_run).parameters:
            raise RiotlogError(f"--seeds {seeds}: this riotlog trains no ensembles "
                               "(riotlog.train.trainer.train_run takes no seeds)")
    cfg = resolve_config(model, config)
    name = runs.check_version(name or default_name(model, config))
    if not lake.is_dir():
        raise RiotlogError(f"{lake}: no such lake (make one with riotlog ingest ROOT --lake {lake})")
    seqs = tables.read_sequences(lake)
    n = seqs.num_rows
    if n == 0:
        raise RiotlogError(f"{tables.sequences_path(lake)}: no sequences (run riotlog ingest first)")
    windows = sorted({int(w) for w in seqs["window"].to_pylist()})
    if windows != [cfg.model.window]:
        raise RiotlogError(f"config model.window is {cfg.model.window}, but the lake's windows are "
                           f"{', '.join(map(str, windows))} samples long (ingest with --window "
                           f"{cfg.model.window}, or give a config of the lake's window)")
    if folds > n:
        raise RiotlogError(f"--folds {folds}: fold {n + 1} would hold out no sequence (the lake "
                           f"has {n}); give at most {n} folds")
    return Plan(lake, name, model, cfg, folds, fold_seed, seeds, tuple(variants), ray, lake_url)


def crossval(lake: Path, *, folds: int, model: str, config: str | None = None, seeds: int = 1,
             name: str | None = None, variants: list[str] | tuple[str, ...] = (),
             fold_seed: int = 0, out: Path | None = None, plots: bool = True,
             dry_run: bool = False, wait: bool = True, ray: str | None = None,
             lake_url: str | None = None, log: Log | None = print,
             progress_for: ProgressFor = _no_progress) -> pooled.CrossvalResult | None:
    """Run every stage of the module docstring not done yet; the pooled result (None with
    ``dry_run``: the plan is logged, nothing written). ``log`` gets a line a stage (and
    train's line an epoch); ``progress_for(label)`` gives a stage's progress callback.
    ``ray`` (a Ray address, or ``local``) and ``lake_url`` (the ``s3://`` lake ``lake`` is
    the stage of): where the infers and the pooled evaluation run their tasks."""
    p = plan(lake, folds=folds, model=model, config=config, seeds=seeds, name=name,
             variants=variants, fold_seed=fold_seed, ray=ray, lake_url=lake_url)
    say = log or (lambda line: None)
    mode = " (dry run: nothing is written)" if dry_run else ""
    say(f"crossval {p.name}: {p.folds} folds of {p.model} ({_config_label(config, p)}), kfold "
        f"seed {p.fold_seed}{f', {p.seeds} seeds a fold' if p.seeds > 1 else ''}{mode}")
    made_by = _code_stamp()
    _baselines_stage(p, made_by, dry_run, wait, say, progress_for)
    now = splits.table_hashes(p.lake)
    done: list[pooled.Fold] = []
    for i in range(1, p.folds + 1):
        where = f"fold {i}/{p.folds}"
        meta, test = _split_stage(p, i, now, dry_run, wait, say, where)
        if meta is None:  # dry run, the split to make
            say(f"{where}: run {p.run(i)}: to do after the split; infer to do after the run")
            continue
        trained = _train_stage(p, i, meta, dry_run, wait, say, where, progress_for)
        versions = _infer_stage(p, i, test, trained, made_by, dry_run, wait, say, where,
                                progress_for)
        done.append(pooled.Fold(i, tuple(test), versions, p.split(i), dict(meta["counts"])))
    if dry_run:
        say("pooled evaluation and report: made again at the end of every crossval")
        return None
    say(f"pooled evaluation of {sum(len(f.seq_ids) for f in done)} sequences")
    with progress_for("crossval eval") as bar:
        return pooled.evaluate_folds(p.lake, p.name, done, list(BASELINES), out=out,
                                     plots=plots, wait=wait, ray=p.ray, lake_url=p.lake_url,
                                     progress=bar)


def _config_label(config: str | None, p: Plan) -> str:
    return f"config {config}" if config else f"built-in {p.model}-small"


def _code_stamp() -> str:
    from riotlog.train import runs

    return f"riotlog {riotlog.__version__} {runs.git_commit() or 'uncommitted'}"


# --- estimates and their stamps -----------------------------------------------------------------
class _Stamped:
    """An estimator whose records say what its estimates were made from
    (``names.ESTIMATE_MADE_FROM_KEY``), so that a later crossval knows them current."""

    def __init__(self, inner: Estimator, made_from: str) -> None:
        self._inner = inner
        self.made_from = made_from

    @property
    def version(self) -> str:
        return self._inner.version

    def check(self, seqs: list[SequenceInput]) -> None:
        self._inner.check(seqs)

    def estimate(self, seqs: list[SequenceInput]) -> list[Estimate]:
        return self._inner.estimate(seqs)

    def info(self) -> dict[str, str]:
        return {**self._inner.info(), names.ESTIMATE_MADE_FROM_KEY: self.made_from}

    def windows(self, seqs: list[SequenceInput]) -> int:
        return self._inner.windows(seqs)


def made_from(log: Path, version: str) -> str | None:
    """What ``version``'s estimates in ``log`` were stamped as made from; None where the log
    lacks the version or its record lacks the stamp."""
    for m in logs.open_bulk(log).metadata:
        if m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == version:
            return m.metadata.get(names.ESTIMATE_MADE_FROM_KEY)
    return None


def _stale(paths: list[Path], version: str, stamp: str) -> list[Path]:
    return [p for p in paths if made_from(p, version) != stamp]


@dataclass(frozen=True)
class _StampedSpec:
    """The recipe of a :class:`_Stamped` estimator, for the workers of ``--ray``."""

    name: str
    made_from: str

    def build(self, lake: Path) -> Estimator:
        from riotlog.app import estimators

        return _Stamped(estimators.NamedEstimator(self.name).build(lake), self.made_from)

    def lake_prefixes(self, lake: Path) -> list[str]:
        from riotlog.app import estimators

        return estimators.NamedEstimator(self.name).lake_prefixes(lake)


def _infer(p: Plan, name: str, paths: list[Path], stamp: str, wait: bool) -> None:
    r = odometry_infer.infer(_StampedSpec(name, stamp), p.lake, log_paths=paths, wait=wait,
                             log=None, ray=p.ray, lake_url=p.lake_url)
    if r.failed:
        raise RiotlogError(f"infer {r.version}: {len(r.failed)} of {len(paths)} sequences "
                           f"failed; the first: {r.failed[0]}")


def _baselines_stage(p: Plan, stamp: str, dry_run: bool, wait: bool, say: Log,
                     progress_for: ProgressFor) -> None:
    seqs = tables.read_sequences(p.lake).to_pylist()
    paths = [p.lake / r["log_path"] for r in seqs]
    for b in BASELINES:
        _infer_stale(p, b, paths, stamp, dry_run, wait, say, progress_for,
                     f"baseline {b}", f"all {len(paths)} logs", f"{len(paths)} sequences")


# --- one fold -----------------------------------------------------------------------------------
def _split_current(p: Plan, fold: int, meta: dict[str, Any], now: dict[str, str]) -> str | None:
    """None if the saved split is this fold's kfold split of the lake as it is; else why not."""
    if meta.get("builtin") != BUILTIN_SPLIT:
        return f"made by {meta.get('builtin') or 'the user’s SQL'}, not the built-in {BUILTIN_SPLIT}"
    if dict(meta.get("params") or {}) != p.params(fold):
        got = " ".join(f"{k}={v}" for k, v in sorted((meta.get("params") or {}).items()))
        return f"made with params {got}"
    changed = [t for t, h in meta.get("tables", {}).items() if now.get(t) != h]
    if changed:
        return f"the lake's {', '.join(changed)} changed since it was made"
    return None


def _test_ids(table) -> list[str]:
    labels = table["split"].to_pylist()
    return list(dict.fromkeys(s for s, lab in zip(table["seq_id"].to_pylist(), labels)
                              if lab == names.SPLIT_TEST))


def _split_stage(p: Plan, fold: int, now: dict[str, str], dry_run: bool, wait: bool, say: Log,
                 where: str) -> tuple[dict[str, Any] | None, list[str]]:
    """(the split's record, its test sequences); (None, []) in a dry run where it is to be
    made."""
    name = p.split(fold)
    why = "not made yet"
    if splits.split_path(p.lake, name).is_file():
        table, meta = splits.load_split(p.lake, name)
        why = _split_current(p, fold, meta, now)
        if why is None:
            test = _test_ids(table)
            say(f"{where}: split {name}: current ({len(test)} test sequences)")
            return meta, _checked_test(p, fold, test)
    if dry_run:
        say(f"{where}: split {name}: to make ({why})")
        return None, []
    info = splits.make_split(p.lake, name, builtin=BUILTIN_SPLIT, params=p.params(fold),
                             wait=wait)
    table, meta = splits.load_split(p.lake, name)
    test = _checked_test(p, fold, _test_ids(table))
    say(f"{where}: split {name}: made ({why}): {len(test)} test sequences, windows "
        + ", ".join(f"{k} {v}" for k, v in info.counts.items()))
    return meta, test


def _checked_test(p: Plan, fold: int, test: list[str]) -> list[str]:
    if not test:
        raise RiotlogError(f"split {p.split(fold)}: fold {fold} of {p.folds} holds out no "
                           "sequence; give fewer --folds")
    return test


def _members(p: Plan, fold: int) -> list[tuple[str, Any]]:
    """(version, config) of each run fold ``fold`` trains: the run itself, or with seeds N > 1
    the ensemble's members ``RUN-s1`` .. ``RUN-sN`` (seeds ``seed + i - 1``)."""
    import dataclasses

    if p.seeds == 1:
        return [(p.run(fold), p.config)]
    cfg = p.config
    return [(f"{p.run(fold)}-s{i}",
             dataclasses.replace(cfg, train=dataclasses.replace(cfg.train,
                                                                seed=cfg.train.seed + i - 1)))
            for i in range(1, p.seeds + 1)]


def run_status(lake: Path, version: str, cfg: Any, model: str, split: str,
               meta: dict[str, Any]) -> tuple[str, str]:
    """("done" | "resume" | "train", why) of run ``version`` for a crossval that wants it
    trained on ``split`` (its record ``meta``) with ``cfg``; a RiotlogError where the run
    there is another one (model, split, config), which a crossval must not overwrite."""
    from riotlog.train import runs
    from riotlog.train.config import RunConfig, schedule

    rdir = runs.run_dir(lake, version)
    info_path = rdir / names.RUN_INFO
    if not (rdir / names.RUN_CHECKPOINT).is_file() or not info_path.is_file():
        return "train", "not trained yet"
    info = runs.read_info_file(info_path)
    fix = f"remove {rdir} or give crossval another --name"
    if info.model != model:
        raise RiotlogError(f"{info_path}: run {version} is a {info.model!r} model, not "
                           f"{model!r}; {fix}")
    if info.split != split or info.split_sql_sha256 != meta["sql_sha256"] \
            or dict(info.table_hashes or {}) != dict(meta["tables"]):
        raise RiotlogError(f"{info_path}: run {version} was trained on another split than "
                           f"{split} as it is now (its SQL or the lake's tables differ); {fix}")
    cycles = [int(c) for c in runs.read_history(lake, version).column("cycle").to_pylist()]
    saved = RunConfig.from_dict(info.config, source=info_path)
    runs.check_resumable(saved, cfg, cycles, info_path)
    planned = len(schedule(cfg))
    if len(cycles) >= planned:
        return "done", f"trained already ({len(cycles)}/{planned} epochs)"
    return "resume", f"resuming at epoch {len(cycles) + 1} of {planned}"


def _train_stage(p: Plan, fold: int, meta: dict[str, Any], dry_run: bool,
                 wait: bool, say: Log, where: str, progress_for: ProgressFor) -> bool:
    """Train the fold's run (or ensemble) unless done; whether it is there (False: dry run)."""
    from riotlog.train import runs

    version = p.run(fold)
    status = [run_status(p.lake, v, c, p.model, p.split(fold), meta) for v, c in _members(p, fold)]
    if p.seeds > 1 and not (runs.run_dir(p.lake, version) / names.RUN_INFO).is_file():
        status.append(("resume" if any(s != "train" for s, _ in status) else "train",
                       "the ensemble not written yet"))
    todo = [(s, why) for s, why in status if s != "done"]
    if not todo:
        say(f"{where}: run {version}: {status[0][1]}")
        return True
    if dry_run:
        say(f"{where}: run {version}: to train ({todo[0][1]})")
        return False
    say(f"{where}: run {version}: {'training' if todo[0][0] == 'train' else todo[0][1]}")
    from riotlog.train import trainer

    resume = any(s != "train" for s, _ in status)
    extra = {"seeds": p.seeds} if p.seeds > 1 else {}
    with progress_for(f"train {version}") as bar:
        trainer.train_run(p.lake, p.split(fold), p.model, config=p.config, name=version,
                          resume=resume, wait=wait, progress=bar, log=say, **extra)
    return True


def _run_stamp(p: Plan, fold: int, code: str) -> str:
    from riotlog.train import runs

    info = runs.read_info(p.lake, p.run(fold))
    return f"run {p.run(fold)} updated {info.updated}, {code}"


def _infer_stage(p: Plan, fold: int, test: list[str], trained: bool, code: str, dry_run: bool,
                 wait: bool, say: Log, where: str, progress_for: ProgressFor) -> dict[str, str]:
    """Infer the fold's run and variants on its test sequences unless current; label ->
    version (the pooled label: ``NAME`` and ``NAME-VARIANT``)."""
    run = p.run(fold)
    versions = {p.name: run, **{f"{p.name}-{v}": f"{run}-{v}" for v in p.variants}}
    if not trained:
        say(f"{where}: infer {', '.join(versions.values())}: to do after the run")
        return versions
    by_id = {r["seq_id"]: p.lake / r["log_path"] for r in tables.read_sequences(p.lake).to_pylist()}
    paths = [by_id[s] for s in test]
    stamp = _run_stamp(p, fold, code)
    for version in versions.values():
        _infer_stale(p, version, paths, stamp, dry_run, wait, say, progress_for,
                     f"{where}: infer {version}", f"its {len(paths)} test logs",
                     f"its {len(paths)} test sequences")
    return versions


def _infer_stale(p: Plan, version: str, paths: list[Path], stamp: str, dry_run: bool,
                 wait: bool, say: Log, progress_for: ProgressFor, label: str, logs_said: str,
                 seqs_said: str) -> None:
    """Infer ``version`` into those of ``paths`` whose estimate is not stamped ``stamp``."""
    stale = _stale(paths, version, stamp)
    if not stale:
        say(f"{label}: current in {logs_said}")
        return
    say(f"{label}: {'to do' if dry_run else 'estimating'} {len(stale)} of {seqs_said}")
    if not dry_run:
        with progress_for(f"infer {version}"):
            _infer(p, version, stale, stamp, wait)

