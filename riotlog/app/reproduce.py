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
6. the report ``DIR/report.md``: for each split, the paper's Table 1 layout with the
   published figures beside ours (:mod:`riotlog.eval.table1`), from the lake's metrics
   through :mod:`riotlog.lake.catalog`.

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
MODEL_KINDS = ("riot", "ariot", "gru")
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

def _stages(root: Path, out: Path, models: list[str], configs: dict[str, Any], label: str,
            resume: bool, jobs: int, plots: bool, log: Callable[[str], None]) -> list[Stage]:
    from riotlog.lake import splits, tables

    lake = out / LAKE_DIR
    seqs = tables.sequences_path(lake)
    runs_dir = lake / names.LAKE_RUNS

    def split_file(name: str) -> Path:
        return splits.split_path(lake, name)

    def version(kind: str, split: str) -> str:
        return f"{kind}-{label}-{split}"

    stages: list[Stage] = []

    # 1. ingest
    def ingest(bar) -> None:
        from riotlog.ingest import pipeline

        report = pipeline.ingest(root, lake, jobs=jobs,
                                 on_progress=lambda r, done, total: bar.update(done, total))
        if report.failed:
            raise RiotlogError(f"ingest of {root}: {len(report.failed)} sequences failed "
                               f"(riotlog ingest {root} --lake {lake} says which and why)")

    stages.append(Stage("ingest", lambda: _sha_json(["ingest", tree_fingerprint(root)]), ingest,
                        seqs.is_file))

    # 2. splits
    def make_builtin(name: str) -> Callable[[Any], None]:
        def run(bar) -> None:
            info = splits.make_split(lake, name)
            log(f"  split {name}: " + ", ".join(f"{k} {v}" for k, v in info.counts.items())
                + f" windows; leakage {sum(info.leakage.values())}")
        return run

    for name in TRAIN_SPLITS:
        stages.append(Stage(
            f"split {name}",
            lambda name=name: None if not seqs.is_file() else _sha_json(
                ["split", sha256_file(seqs), splits.builtin_sql(name)]),
            make_builtin(name), lambda name=name: split_file(name).is_file()))

    def unseen(bar) -> None:
        import duckdb

        rows = duckdb.connect().execute(
            "SELECT seq_id FROM read_parquet(?) GROUP BY seq_id HAVING bool_and(split = ?) "
            "ORDER BY seq_id", [str(split_file(SPLIT_PAPER)), names.SPLIT_TEST]).fetchall()
        ids = [r[0] for r in rows]
        if not ids:
            raise RiotlogError(f"split {SPLIT_PAPER} of {lake} holds out no whole sequence: "
                               "nothing unseen to evaluate the paper's protocol on")
        listed = ", ".join("'" + i.replace("'", "''") + "'" for i in ids)
        splits.make_split(lake, SPLIT_PAPER_UNSEEN, sql=(
            f"-- the whole sequences split {SPLIT_PAPER} holds out (every window test) as test;\n"
            f"-- the others, whose windows {SPLIT_PAPER} trains on, as train\n"
            f"SELECT seq_id, CASE WHEN seq_id IN ({listed}) THEN '{names.SPLIT_TEST}' "
            f"ELSE '{names.SPLIT_TRAIN}' END AS split FROM sequences"))
        log(f"  split {SPLIT_PAPER_UNSEEN}: {len(ids)} unseen sequences: {', '.join(ids)}")

    stages.append(Stage(f"split {SPLIT_PAPER_UNSEEN}",
                        lambda: _files_key([split_file(SPLIT_PAPER)]), unseen,
                        lambda: split_file(SPLIT_PAPER_UNSEEN).is_file()))

    # 3. training
    def config_json(kind: str) -> Any:
        c = configs[kind]
        return c if isinstance(c, str) else c.to_dict()

    def train(kind: str, split: str) -> Callable[[Any], None]:
        def run(bar) -> None:
            from riotlog.train import trainer

            v = version(kind, split)
            folder = runs_dir / v
            again = folder.exists() and not (resume and (folder / names.RUN_CHECKPOINT).is_file())
            if again:
                log(f"  {v}: an unfinished run is there; training it again from the start "
                    "(--resume continues its checkpoint)")
                shutil.rmtree(folder)
            trainer.train_run(lake, split, kind, config=configs[kind], name=v,
                              resume=folder.exists(), progress=bar.update, log=log)
        return run

    def trained(kind: str, split: str) -> bool:
        info = runs_dir / version(kind, split) / names.RUN_INFO
        if not info.is_file() or not (info.parent / names.RUN_BEST).is_file():
            return False
        d = json.loads(info.read_text())
        return d.get("epochs") == d.get("epochs_planned")

    def half_trained(kind: str, split: str) -> str | None:
        info = runs_dir / version(kind, split) / names.RUN_INFO
        if not info.is_file():
            return None
        d = json.loads(info.read_text())
        return (f"interrupted after {d.get('epochs')} of {d.get('epochs_planned')} epochs: "
                + ("continues its checkpoint" if resume else "starts again (--resume continues)"))

    for split in TRAIN_SPLITS:
        for kind in models:
            stages.append(Stage(
                f"train {version(kind, split)}",
                lambda kind=kind, split=split: None if not split_file(split).is_file() else
                _sha_json(["train", kind, config_json(kind), sha256_file(split_file(split))]),
                train(kind, split), lambda kind=kind, split=split: trained(kind, split),
                lambda kind=kind, split=split: half_trained(kind, split)))

    # 4. inference
    def estimated(v: str, split: str) -> bool:
        folder = tables.tables_dir(lake) / names.TABLE_ESTIMATES / v
        return folder.is_dir() and any(folder.glob("*.parquet"))

    def infer(name: str, split: str, priors: str) -> Callable[[Any], None]:
        def run(bar) -> None:
            from riotlog.app import estimators

            estimators.infer(name, lake, split=split, priors=priors, log=None)
        return run

    for split in TRAIN_SPLITS:
        ev = EVAL_SPLIT[split]
        for kind in models:
            v = version(kind, split)
            for priors, written in ((names.PRIORS_ESTIMATED, v),
                                    (names.PRIORS_TRUTH, v + names.TRUTH_PRIORS_SUFFIX)):
                what = "honest" if priors == names.PRIORS_ESTIMATED else "truth priors, NOT honest"
                stages.append(Stage(
                    f"infer {written} ({what})",
                    lambda v=v, ev=ev, priors=priors: _files_key(
                        [runs_dir / v / names.RUN_BEST, split_file(ev)]) and _sha_json(
                        ["infer", priors, _files_key([runs_dir / v / names.RUN_BEST,
                                                      split_file(ev)])]),
                    infer(v, ev, priors), lambda w=written, ev=ev: estimated(w, ev)))
    for split in TRAIN_SPLITS:
        ev = EVAL_SPLIT[split]
        stages.append(Stage(
            f"infer {names.VERSION_STATIONARY} on {ev}",
            lambda ev=ev: _files_key([split_file(ev)]) and _sha_json(
                ["infer-baseline", ev, _files_key([split_file(ev)])]),
            infer(names.VERSION_STATIONARY, ev, names.PRIORS_ESTIMATED),
            lambda ev=ev: estimated(names.VERSION_STATIONARY, ev)))

    # 5. eval
    def eval_versions(split: str) -> list[str]:
        vs = [names.VERSION_STATIONARY]
        for kind in models:
            vs += [version(kind, split), version(kind, split) + names.TRUTH_PRIORS_SUFFIX]
        return vs

    def eval_dir(split: str) -> Path:
        return lake / names.LAKE_REPORTS / f"{names.REPORT_EVAL_PREFIX}{EVAL_SPLIT[split]}"

    def eval_key(split: str) -> str | None:
        folders = [tables.tables_dir(lake) / names.TABLE_ESTIMATES / v
                   for v in eval_versions(split)]
        files = [p for f in folders for p in sorted(f.glob("*.parquet"))]
        if not split_file(EVAL_SPLIT[split]).is_file() or not all(f.is_dir() for f in folders):
            return None
        return _sha_json(["eval", plots, _files_key(files + [split_file(EVAL_SPLIT[split])])])

    def evaluate_split(split: str) -> Callable[[Any], None]:
        def run(bar) -> None:
            from riotlog.eval import evaluate

            evaluate.evaluate(lake, versions=eval_versions(split), split=EVAL_SPLIT[split],
                              out=eval_dir(split), plots=plots, progress=bar.update)
        return run

    for split in TRAIN_SPLITS:
        stages.append(Stage(f"eval {EVAL_SPLIT[split]}", lambda split=split: eval_key(split),
                            evaluate_split(split),
                            lambda split=split: (eval_dir(split) / names.REPORT_MARKDOWN).is_file()))

    # 6. the report
    report_path = out / REPORT_FILE

    def report_key() -> str | None:
        mets = [eval_dir(s) / names.REPORT_METRICS for s in TRAIN_SPLITS]
        return _files_key(mets) and _sha_json(["report", models, _files_key(mets)])

    def write_report(bar) -> None:
        text = report_markdown(lake, root, models, label,
                               {s: eval_dir(s).name for s in TRAIN_SPLITS},
                               {s: [(k, version(k, s)) for k in models] for s in TRAIN_SPLITS})
        atomic.write_bytes(report_path, text.encode())

    stages.append(Stage("report", report_key, write_report, report_path.is_file))
    return stages


# --- the report ----------------------------------------------------------------------------------

def report_markdown(lake: Path, root: Path, models: list[str], label: str,
                    reports: dict[str, str], versions: dict[str, list[tuple[str, str]]]) -> str:
    """``DIR/report.md``: a Table 1 a split, from the lake's ``metrics`` and ``sequences``
    views."""
    from riotlog.eval import table1
    from riotlog.lake import catalog

    lines = [f"# Reproduction of the RIOT paper's Table 1 on {root}", "",
             (f"Models {', '.join(models)} with the `{label}` configurations; metrics in the x-y "
             "plane, ATE and RTE (Δt = 1 s) in metres, sample-weighted means over the "
             "evaluated sequences that have each column's value, `(n)` sequences. "
             "*Published*: the paper's Table 1. *honest*: each window's priors are the "
             "model's own estimates, from the ground-truth pose at the first sample only. "
             "*truth priors (NOT honest)*: the ground-truth position priors of every window, "
             "the test-time protocol that gives figures of the paper's magnitude "
             "(docs/models.md). `stationary`: never moving from the first pose."), ""]
    for split, report in reports.items():
        rows = catalog.run_query(lake, (
            "SELECT m.version, m.seq_id, m.n_samples, m.ate_m, m.rte_m, s.user, s.attachment, "
            "s.activity, s.device FROM metrics m JOIN sequences s USING (seq_id) "
            f"WHERE m.report = '{report}' ORDER BY m.version, m.seq_id")).to_pylist()
        by_version: dict[str, list[dict]] = {}
        for r in rows:
            by_version.setdefault(r["version"], []).append(r)
        ours = []
        for kind, v in versions[split]:
            title = table1.MODEL_TITLES.get(kind, kind)
            ours.append(table1.our_row(f"{title}, ours, honest (`{v}`)", by_version.get(v, [])))
            tv = v + names.TRUTH_PRIORS_SUFFIX
            ours.append(table1.our_row(f"{title}, ours, truth priors, NOT honest (`{tv}`)",
                                       by_version.get(tv, [])))
        ours.append(table1.our_row(f"`{names.VERSION_STATIONARY}`, ours",
                                   by_version.get(names.VERSION_STATIONARY, [])))
        seqs = sorted({r["seq_id"] for r in rows})
        lines += table1.markdown(SPLIT_TITLES[split], ours, models)
        lines += [(f"Evaluated sequences ({len(seqs)}): {', '.join(seqs) or 'none'}; the full "
                   f"report with plots: `lake/{names.LAKE_REPORTS}/{report}/"
                   f"{names.REPORT_MARKDOWN}`."), ""]
    return "\n".join(lines)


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
    stages = _stages(root, out, models, configs, label, resume, jobs, plots, log)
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
