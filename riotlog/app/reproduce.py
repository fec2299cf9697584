"""``riotlog reproduce ROOT --out DIR``: from the published OxIOD archive to the paper's Table 1.

The stages, in order, all under ``DIR`` (the lake is ``DIR/lake``):

1. ingest ROOT;
2. the official split (built-in ``oxiod``: the dataset's Train.txt / Test.txt), the paper's
   protocol split (built-in ``paper``: unseen whole sequences plus random windows, which
   leaks and says so) and ``paper-unseen``, its unseen sequences alone as test and the
   others as train (the only part of the paper's test set that measures generalisation, so
   the only one evaluated; nothing is trained on it);
3. train each model on each of the two splits (``<model>-<config>-<split>``);
4. honest inference on the split's test sequences (the run's own priors), the ground-truth
   priors inference beside it (``<version>-truth-priors``: NOT honest, the protocol that
   gives figures of the paper's magnitude, marked so everywhere), and the stationary
   baseline;
5. eval of each split's test sequences (``lake/reports/eval-<split>/``);
6. the report ``DIR/report.md`` (:mod:`riotlog.eval.reproduce_report`): for each split, the
   paper's Table 1 layout with the published figures beside ours (:mod:`riotlog.eval.table1`),
   from the lake's metrics through :mod:`riotlog.lake.catalog`.

Each stage is made by a function of its own (``_ingest_stage``, ``_train_stage``, ...) from
the :class:`_Setup` they share; :func:`_stages` lists them in this order.

Each stage has a key: the sha256 of its inputs (the source files' names, sizes and times
for ingest; the files a stage reads and its parameters for the others). ``DIR/reproduce.json``
records the key of every stage done, written after each one; a stage whose key is recorded
and whose outputs exist is skipped, so a run killed at any point continues where it stopped.
``resume``: a training run killed half-way continues from its checkpoint (without it, that
run starts again). ``dry_run``: the plan, what is done and what is to do; nothing written.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from riotlog import atomic
from riotlog.app import console
from riotlog.errors import RiotlogError
from riotlog.lake.tables import sha256_file
from riotlog.schemas import names

STATE_FILE = "reproduce.json"
REPORT_FILE = "report.md"
LAKE_DIR = "lake"
CONFIGS = ("small", "paper")
MODEL_KINDS = names.MODEL_KINDS
SPLIT_OFFICIAL = "oxiod"  #: riotlog/lake/splits_sql/oxiod.sql
SPLIT_PAPER = "paper"  #: riotlog/lake/splits_sql/paper.sql
SPLIT_PAPER_UNSEEN = "paper-unseen"  #: the paper split's whole held-out sequences, as test
TRAIN_SPLITS = (SPLIT_OFFICIAL, SPLIT_PAPER)
EVAL_SPLIT = {SPLIT_OFFICIAL: SPLIT_OFFICIAL, SPLIT_PAPER: SPLIT_PAPER_UNSEEN}
SPLIT_TITLES = {SPLIT_OFFICIAL: "official split (OxIOD's Train.txt / Test.txt, no leakage)",
                SPLIT_PAPER: "the paper's protocol (trained on its split; evaluated on the "
                             "whole held-out sequences only)"}

_DONE, _TODO = "done", "to do"


@dataclass
class Stage:
    """A stage: ``key()`` hashes its inputs (None: they do not exist yet), ``run()`` does it,
    ``outputs()`` says whether what it made is still there."""

    name: str
    key: Callable[[], str | None]
    run: Callable[[Any], None]  #: called with a progress bar (update(done, total))
    outputs: Callable[[], bool]
    #: what is left of an interrupted run of the stage, if anything (for the plan)
    partial: Callable[[], str | None] = lambda: None


@dataclass
class PlanLine:
    index: int
    name: str
    status: str
    why: str = ""


@dataclass
class ReproduceResult:
    out: Path
    plan: list[PlanLine]
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    report: Path | None = None


# --- hashing --------------------------------------------------------------------------------

def _sha_json(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _files_key(paths: list[Path]) -> str | None:
    if not paths or not all(p.is_file() for p in paths):
        return None
    return _sha_json([[p.name, sha256_file(p)] for p in sorted(paths)])


def tree_fingerprint(root: Path) -> str:
    """Names (relative to ``root``), sizes and modification times of every file under it."""
    rows = []
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = p.stat()
            rows.append([p.relative_to(root).as_posix(), st.st_size, st.st_mtime_ns])
    return _sha_json(rows)


# --- the configuration of a reproduction --------------------------------------------------------

def _config_for(kind: str, config: str | Any) -> Any:
    """A built-in's name ``<kind>-<config>`` for ``small`` / ``paper``; a RunConfig as given."""
    if isinstance(config, str):
        if config not in CONFIGS:
            raise RiotlogError(f"--config {config!r}: expected one of {', '.join(CONFIGS)}")
        return f"{kind}-{config}"
    return config


def _config_label(config: str | Any) -> str:
    return config if isinstance(config, str) else "custom"


def parse_models(text: str | list[str] | tuple[str, ...]) -> list[str]:
    """``riot,gru``, ``["riot", "gru"]`` or ``["riot,gru", "ariot"]``: the models, once each."""
    items = [m for t in ([text] if isinstance(text, str) else text) for m in t.split(",")]
    models = [m.strip() for m in items if m.strip()]
    bad = [m for m in models if m not in MODEL_KINDS]
    if bad or not models:
        raise RiotlogError(f"--models {','.join(items)!r}: expected some of "
                           f"{', '.join(MODEL_KINDS)}, space- or comma-separated")
    return list(dict.fromkeys(models))


# --- the stages ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Setup:
    """What the stages of one reproduction share: where it reads and writes, and how."""

    root: Path
    out: Path
    models: list[str]
    configs: dict[str, Any]  #: model kind -> a built-in's name or a RunConfig
    label: str
    resume: bool
    jobs: int
    plots: bool
    log: Callable[[str], None]

    @property
    def lake(self) -> Path:
        return self.out / LAKE_DIR

    @property
    def sequences(self) -> Path:
        from riotlog.lake import tables

        return tables.sequences_path(self.lake)

    @property
    def runs_dir(self) -> Path:
        return self.lake / names.LAKE_RUNS

    def split_file(self, name: str) -> Path:
        from riotlog.lake import splits

        return splits.split_path(self.lake, name)

    def version(self, kind: str, split: str) -> str:
        return f"{kind}-{self.label}-{split}"

    def estimates(self, version: str) -> Path:
        from riotlog.lake import tables

        return tables.tables_dir(self.lake) / names.TABLE_ESTIMATES / version

    def eval_dir(self, split: str) -> Path:
        return self.lake / names.LAKE_REPORTS / f"{names.REPORT_EVAL_PREFIX}{EVAL_SPLIT[split]}"

    def eval_versions(self, split: str) -> list[str]:
        vs = [names.VERSION_STATIONARY]
        for kind in self.models:
            v = self.version(kind, split)
            vs += [v, v + names.TRUTH_PRIORS_SUFFIX]
        return vs


def _ingest_stage(s: _Setup) -> Stage:
    def run(bar) -> None:
        from riotlog.ingest import pipeline

        report = pipeline.ingest(s.root, s.lake, jobs=s.jobs,
                                 on_progress=lambda r, done, total: bar.update(done, total))
        if report.interrupted:  # Ctrl-C: a part of the lake, not recorded as done
            raise KeyboardInterrupt
        if report.failed:
            raise RiotlogError(f"ingest of {s.root}: {len(report.failed)} sequences failed "
                               f"(riotlog ingest {s.root} --lake {s.lake} says which and why)")

    return Stage("ingest", lambda: _sha_json(["ingest", tree_fingerprint(s.root)]), run,
                 s.sequences.is_file)


def _builtin_split_stage(s: _Setup, name: str) -> Stage:
    from riotlog.lake import splits

    def key() -> str | None:
        if not s.sequences.is_file():
            return None
        return _sha_json(["split", sha256_file(s.sequences), splits.builtin_sql(name)])

    def run(bar) -> None:
        info = splits.make_split(s.lake, name)
        s.log(f"  split {name}: " + ", ".join(f"{k} {v}" for k, v in info.counts.items())
              + f" windows; leakage {sum(info.leakage.values())}")

    return Stage(f"split {name}", key, run, s.split_file(name).is_file)


def _unseen_split_stage(s: _Setup) -> Stage:
    """``paper-unseen``: the whole sequences split ``paper`` holds out, as test."""

    def run(bar) -> None:
        import duckdb

        from riotlog.lake import splits

        rows = duckdb.connect().execute(
            "SELECT seq_id FROM read_parquet(?) GROUP BY seq_id HAVING bool_and(split = ?) "
            "ORDER BY seq_id", [str(s.split_file(SPLIT_PAPER)), names.SPLIT_TEST]).fetchall()
        ids = [r[0] for r in rows]
        if not ids:
            raise RiotlogError(f"split {SPLIT_PAPER} of {s.lake} holds out no whole sequence: "
                               "nothing unseen to evaluate the paper's protocol on")
        listed = ", ".join("'" + i.replace("'", "''") + "'" for i in ids)
        splits.make_split(s.lake, SPLIT_PAPER_UNSEEN, sql=(
            f"-- the whole sequences split {SPLIT_PAPER} holds out (every window test) as test;\n"
            f"-- the others, whose windows {SPLIT_PAPER} trains on, as train\n"
            f"SELECT seq_id, CASE WHEN seq_id IN ({listed}) THEN '{names.SPLIT_TEST}' "
            f"ELSE '{names.SPLIT_TRAIN}' END AS split FROM sequences"))
        s.log(f"  split {SPLIT_PAPER_UNSEEN}: {len(ids)} unseen sequences: {', '.join(ids)}")

    return Stage(f"split {SPLIT_PAPER_UNSEEN}", lambda: _files_key([s.split_file(SPLIT_PAPER)]),
                 run, s.split_file(SPLIT_PAPER_UNSEEN).is_file)


def _train_stage(s: _Setup, kind: str, split: str) -> Stage:
    v = s.version(kind, split)
    folder = s.runs_dir / v

    def key() -> str | None:
        if not s.split_file(split).is_file():
            return None
        c = s.configs[kind]
        return _sha_json(["train", kind, c if isinstance(c, str) else c.to_dict(),
                          sha256_file(s.split_file(split))])

    def run(bar) -> None:
        from riotlog.train import trainer

        if folder.exists() and not (s.resume and (folder / names.RUN_CHECKPOINT).is_file()):
            s.log(f"  {v}: an unfinished run is there; training it again from the start "
                  "(--resume continues its checkpoint)")
            shutil.rmtree(folder)
        trainer.train_run(s.lake, split, kind, config=s.configs[kind], name=v,
                          resume=folder.exists(), progress=bar.update, log=s.log)

    def trained() -> bool:
        info = folder / names.RUN_INFO
        if not info.is_file() or not (folder / names.RUN_BEST).is_file():
            return False
        from riotlog.train.runs import read_info_file

        d = read_info_file(info)
        return d.epochs == d.epochs_planned

    def half_trained() -> str | None:
        info = folder / names.RUN_INFO
        if not info.is_file():
            return None
        from riotlog.train.runs import read_info_file

        d = read_info_file(info)
        return (f"interrupted after {d.epochs} of {d.epochs_planned} epochs: "
                + ("continues its checkpoint" if s.resume else "starts again (--resume continues)"))

    return Stage(f"train {v}", key, run, trained, half_trained)


def _infer_stage(s: _Setup, name: str, written: str, title: str, split: str, priors: str,
                 key: Callable[[], str | None]) -> Stage:
    """Estimate the test sequences of ``split`` with ``name`` (a run or a baseline), into the
    version ``written``."""

    def run(bar) -> None:
        from riotlog.app import estimators

        estimators.infer(name, s.lake, split=split, priors=priors, log=None)

    def estimated() -> bool:
        folder = s.estimates(written)
        return folder.is_dir() and any(folder.glob("*.parquet"))

    return Stage(title, key, run, estimated)


def _run_infer_stages(s: _Setup, kind: str, split: str) -> list[Stage]:
    """A run's honest inference on its split's evaluated sequences, and beside it the
    ground-truth priors one (NOT honest)."""
    v, ev = s.version(kind, split), EVAL_SPLIT[split]

    def key(priors: str) -> Callable[[], str | None]:
        def k() -> str | None:
            inputs = _files_key([s.runs_dir / v / names.RUN_BEST, s.split_file(ev)])
            return inputs and _sha_json(["infer", priors, inputs])
        return k

    return [_infer_stage(s, v, v, f"infer {v} (honest)", ev, names.PRIORS_ESTIMATED,
                         key(names.PRIORS_ESTIMATED)),
            _infer_stage(s, v, v + names.TRUTH_PRIORS_SUFFIX,
                         f"infer {v + names.TRUTH_PRIORS_SUFFIX} (truth priors, NOT honest)",
                         ev, names.PRIORS_TRUTH, key(names.PRIORS_TRUTH))]


def _baseline_infer_stage(s: _Setup, split: str) -> Stage:
    ev = EVAL_SPLIT[split]

    def key() -> str | None:
        inputs = _files_key([s.split_file(ev)])
        return inputs and _sha_json(["infer-baseline", ev, inputs])

    return _infer_stage(s, names.VERSION_STATIONARY, names.VERSION_STATIONARY,
                        f"infer {names.VERSION_STATIONARY} on {ev}", ev,
                        names.PRIORS_ESTIMATED, key)


def _eval_stage(s: _Setup, split: str) -> Stage:
    ev = EVAL_SPLIT[split]

    def key() -> str | None:
        folders = [s.estimates(v) for v in s.eval_versions(split)]
        files = [p for f in folders for p in sorted(f.glob("*.parquet"))]
        if not s.split_file(ev).is_file() or not all(f.is_dir() for f in folders):
            return None
        return _sha_json(["eval", s.plots, _files_key(files + [s.split_file(ev)])])

    def run(bar) -> None:
        from riotlog.eval import evaluate

        evaluate.evaluate(s.lake, versions=s.eval_versions(split), split=ev,
                          out=s.eval_dir(split), plots=s.plots, progress=bar.update)

    return Stage(f"eval {ev}", key, run, (s.eval_dir(split) / names.REPORT_MARKDOWN).is_file)


def _report_stage(s: _Setup) -> Stage:
    path = s.out / REPORT_FILE

    def key() -> str | None:
        mets = [s.eval_dir(split) / names.REPORT_METRICS for split in TRAIN_SPLITS]
        return _files_key(mets) and _sha_json(["report", s.models, _files_key(mets)])

    def run(bar) -> None:
        from riotlog.eval import reproduce_report

        sections = [reproduce_report.Section(
            SPLIT_TITLES[split], s.eval_dir(split).name,
            tuple((kind, s.version(kind, split)) for kind in s.models))
            for split in TRAIN_SPLITS]
        text = reproduce_report.markdown(s.lake, s.root, s.models, s.label, sections)
        atomic.write_bytes(path, text.encode())

    return Stage("report", key, run, path.is_file)


def _stages(s: _Setup) -> list[Stage]:
    """Every stage, in the order they run (the module docstring's)."""
    return [
        _ingest_stage(s),
        *(_builtin_split_stage(s, name) for name in TRAIN_SPLITS),
        _unseen_split_stage(s),
        *(_train_stage(s, kind, split) for split in TRAIN_SPLITS for kind in s.models),
        *(st for split in TRAIN_SPLITS for kind in s.models
          for st in _run_infer_stages(s, kind, split)),
        *(_baseline_infer_stage(s, split) for split in TRAIN_SPLITS),
        *(_eval_stage(s, split) for split in TRAIN_SPLITS),
        _report_stage(s),
    ]


# --- running -------------------------------------------------------------------------------------

def _read_state(path: Path) -> dict[str, str]:
    if not path.is_file():
        return {}
    try:
        return dict(json.loads(path.read_text())["stages"])
    except (ValueError, KeyError, TypeError) as e:
        raise RiotlogError(f"{path}: not a reproduction state ({e}); remove it to start over") from e


def _write_state(path: Path, state: dict[str, str]) -> None:
    atomic.write_bytes(path, (json.dumps({"stages": state}, indent=1) + "\n").encode())


def plan(stages: list[Stage], state: dict[str, str]) -> list[PlanLine]:
    out = []
    waiting = None
    for i, s in enumerate(stages, 1):
        if waiting is not None:
            out.append(PlanLine(i, s.name, _TODO, f"after {waiting}; skipped then if its inputs "
                                                  "are unchanged"))
            continue
        key = s.key()
        if key is not None and state.get(s.name) == key and s.outputs():
            out.append(PlanLine(i, s.name, _DONE, "inputs unchanged"))
            continue
        why = ("its inputs are not there yet" if key is None else
               (s.partial() or "never done") if s.name not in state else
               "its outputs are gone" if state.get(s.name) == key else "its inputs changed")
        out.append(PlanLine(i, s.name, _TODO, why))
        waiting = waiting or s.name
    return out


def reproduce(root: Path, out: Path, *, config: str | dict[str, Any] = "small",
              models: list[str] | None = None, resume: bool = False, dry_run: bool = False,
              jobs: int = 2, plots: bool = True,
              log: Callable[[str], None] = console.out) -> ReproduceResult:
    """Run (or with ``dry_run`` plan) the reproduction of ROOT into OUT.

    ``config``: ``small`` or ``paper`` (the built-in ``<model>-<config>`` configurations), or
    a dict model kind -> RunConfig (labelled ``custom``)."""
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise RiotlogError(f"{root}: not a folder (expected the OxIOD dataset root)")
    models = parse_models(models or list(MODEL_KINDS))
    if isinstance(config, dict):
        missing = [m for m in models if m not in config]
        if missing:
            raise RiotlogError(f"no config for {', '.join(missing)}")
        configs, label = {m: config[m] for m in models}, "custom"
    else:
        configs = {m: _config_for(m, config) for m in models}
        label = _config_label(config)
    if out.exists() and not out.is_dir():
        raise RiotlogError(f"--out {out}: exists and is not a folder")
    state_path = out / STATE_FILE
    if out.is_dir() and any(out.iterdir()) and not state_path.is_file():
        raise RiotlogError(f"--out {out}: not empty and holds no {STATE_FILE}: not a "
                           "reproduction folder; choose another")
    state = _read_state(state_path)
    stages = _stages(_Setup(root, out, models, configs, label, resume, jobs, plots, log))
    lines = plan(stages, state)
    result = ReproduceResult(out, lines)
    if dry_run:
        return result
    out.mkdir(parents=True, exist_ok=True)
    _write_state(state_path, state)
    n = len(stages)
    for i, s in enumerate(stages, 1):
        key = s.key()
        if key is not None and state.get(s.name) == key and s.outputs():
            log(f"[{i}/{n}] {s.name}: done, inputs unchanged")
            result.skipped.append(s.name)
            continue
        if key is None:
            raise RiotlogError(f"stage {s.name}: its inputs are missing after the stages "
                               "before it ran")
        log(f"[{i}/{n}] {s.name}")
        with console.progress(s.name, "") as bar:
            s.run(bar)
        state[s.name] = key
        _write_state(state_path, state)
        result.ran.append(s.name)
    result.report = out / REPORT_FILE
    return result


def format_plan(lines: list[PlanLine]) -> list[tuple[str, str, str, str]]:
    return [(str(p.index), p.name, p.status, p.why) for p in lines]
