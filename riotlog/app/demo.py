"""``riotlog demo``: the main job on the built-in default, a synthetic OxIOD dataset.

Synthesise a dataset in OxIOD's format, ingest it into a lake, build the demo's split (one
sequence of each placement to test, on a mount family its training holds), train the small
GRU and RIOT configurations, estimate the test sequences with both runs and the baselines,
evaluate them, diff the two learned versions, and report what was made and how to open a
log in Foxglove.
"""

from __future__ import annotations

import shlex
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from riotlog.app import console
from riotlog.errors import EXIT_ERROR, RiotlogError
from riotlog.schemas import names

if TYPE_CHECKING:
    from riotlog.ingest.synth import SynthSequence

MARKER = ".riotlog-demo"
DATA_FOLDER = "oxiod"  #: OUT/oxiod/: the synthetic dataset, in OxIOD's format
LAKE_FOLDER = "lake"  #: OUT/lake/: the lake made from it
LAYOUT_FILE = "layout.json"  #: LAKE/layout.json: the Foxglove layout of the demo's runs
REPORT_NAME = "demo"  #: LAKE/reports/eval-demo/ (the diff's folder is named by its versions)
#: The scene folders the demo's sequences cycle through (synth.SCENE_FOLDERS): two in the
#: hand and two on a trolley, then five in a pocket and five in a bag, one more than there are
#: mount families (synth_motion.MOUNTS, which a placement's sequences take in turn), so that
#: the last pocket and the last bag are carried as the first ones are.
SCENES = ("handheld/data1", "trolley/data1") * 2 + ("pocket/data1", "handbag/data1") * 5
SEQUENCES = len(SCENES)
MINUTES = 1.0
SPLIT = "demo"
MODELS = ("gru", "riot")  #: trained with their small configurations (gru-small, riot-small)
BASELINES = ("stationary", "pdr")
STEPS = 7


def run(out: Path, seed: int = 0) -> int:
    from riotlog.ingest import pipeline, synth

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not (out / MARKER).exists():
        raise RiotlogError(f"{out} exists and was not made by riotlog demo; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("made by riotlog demo\n")
    data = out / DATA_FOLDER
    lake = out / LAKE_FOLDER
    if data.exists():
        shutil.rmtree(data)  # made by an earlier demo (the marker says so): regenerate
    console.out(f"1/{STEPS} synth: {SEQUENCES} sequences of {MINUTES:g} min in OxIOD's format "
                f"-> {data}")
    with console.progress("synth", "sequences") as bar:
        made = synth.synthesize(data, seed=seed, sequences=SEQUENCES, minutes=MINUTES,
                                scenes=SCENES, progress=bar.update)
    console.out(f"2/{STEPS} ingest -> {lake}")
    with console.progress("ingest", "sequences") as bar:
        report = pipeline.ingest(data, lake, jobs=2,
                                 on_progress=lambda r, done, total: bar.update(done, total))
    console.print_ingest_report(report)
    if report.interrupted:  # Ctrl-C: stop here (exit status 130), not train on a part
        raise KeyboardInterrupt
    if report.failed:
        return EXIT_ERROR  # the demo's own synthetic data must all ingest
    from riotlog.lake import splits
    from riotlog.train import runs, trainer

    info = splits.make_split(lake, SPLIT, sql=split_sql(made))
    console.out(f"3/{STEPS} split {SPLIT}: " + ", ".join(f"{k} {v}" for k, v in info.counts.items())
                + " windows")
    versions = []
    for kind in MODELS:
        version = f"demo-{kind}"
        if runs.run_dir(lake, version).exists():
            shutil.rmtree(runs.run_dir(lake, version))  # made by an earlier demo: train again
        console.out(f"4/{STEPS} train {kind} ({kind}-small) -> {runs.run_dir(lake, version)}")
        with console.progress(f"train {version}", "steps") as bar:
            summary = trainer.train_run(lake, SPLIT, kind, config=f"{kind}-small", name=version,
                                        progress=bar.update, log=console.out)
        versions.append((version, summary))
    from riotlog.eval import diff
    from riotlog.eval import evaluate
    from riotlog.app import estimators

    test_logs = []
    for version in [v for v, _ in versions] + list(BASELINES):
        console.out(f"5/{STEPS} infer {version} on the test sequences of {SPLIT}")
        test_logs = estimators.infer(version, lake, split=SPLIT, log=None).logs
    console.out(f"6/{STEPS} eval")
    ev = evaluate.evaluate(lake, split=SPLIT, name=REPORT_NAME)
    for line in evaluate.format_summary(ev):
        console.out("  " + line)
    still = ev.weighted.get(names.VERSION_STATIONARY, {}).get("ate_m")
    for version, _ in versions:
        ate = ev.weighted[version]["ate_m"]
        verdict = "beats" if ate < still else "does NOT beat"
        console.out(f"  {version} {verdict} standing still on ATE: {ate:.3f} m against {still:.3f} m")
    (va, _), (vb, _) = versions
    console.out(f"7/{STEPS} diff {va} {vb} (riotlog diff exits 1 on a regression; the demo reports it)")
    d = diff.diff(lake, va, vb, split=SPLIT)
    for line in diff.format_summary(d):
        console.out("  " + line)
    from riotlog.view import layout

    layout_path = layout.write_layout(lake / LAYOUT_FILE, [v for v, _ in versions], lake=lake)
    first = test_logs[0]
    rows = sum(s.n_rows for s in made)
    console.out("")
    console.out(f"made: {len(made)} sequences, {rows:,} IMU rows; logs in "
                f"{lake / names.LAKE_LOGS}, tables in {lake / names.LAKE_TABLES}")
    for version, summary in versions:
        console.out(f"run {version}: best validation loss {summary.best_val_loss:.5f} m^2 "
                    f"(epoch {summary.best_epoch} of {summary.epochs})")
    console.out(f"the report:          {ev.paths['report']}")
    console.out(f"the diff:            {d.paths['report']}")
    console.out(f"look inside a log:   riotlog info {first}")
    console.out(f"list splits, runs:   riotlog splits --lake {lake}; riotlog runs --lake {lake}")
    console.out(f"query the tables:    riotlog sql --lake {shlex.quote(str(lake))} \"select "
                "seq_id, attachment, activity, distance_m from sequences\"")
    console.out(f"open in Foxglove:    drag {first} onto https://app.foxglove.dev (or open it "
                f"in Foxglove or Lichtblick), then Layouts > Import from file: {layout_path}")
    console.out(f"replay it live:      riotlog replay {first}")
    return 0


def held_out(made: list[SynthSequence]) -> list[SynthSequence]:
    """The sequences the demo tests on: of each placement, the last whose placement and mount
    family (``SynthSequence.mount``; None for the hand and the trolley) another sequence
    has, which then trains. A placement none of whose families repeats is trained on only."""
    held = []
    for attachment in dict.fromkeys(s.attachment for s in made):
        same = [s for s in made if s.attachment == attachment]
        twins = [s for s in same if sum(o.mount == s.mount for o in same) >= 2]
        if twins:
            held.append(twins[-1])
    return held


def split_sql(made: list[SynthSequence]) -> str:
    """The demo's split: :func:`held_out`'s sequences test; of every other sequence its last
    round(0.15 n) windows are val (n its window count), the rest train, as in the built-in
    one-per-placement (whose md5 pick could test a mount family no training sequence has)."""
    from riotlog.ingest import oxiod

    ids = [oxiod.sequence_id(s.folder, s.index) for s in held_out(made)]
    listed = ", ".join("'" + i.replace("'", "''") + "'" for i in ids) or "NULL"
    return f"""-- demo: of each placement, one sequence to test on a mount family its training holds
-- (riotlog.app.demo.held_out); the others train, their last 15% of windows val.
WITH others AS (
    SELECT seq_id, win, count(*) OVER (PARTITION BY seq_id) AS n
    FROM windows
    WHERE seq_id NOT IN ({listed})
)
SELECT seq_id, win, 'test' AS split
FROM windows
WHERE seq_id IN ({listed})
UNION ALL
SELECT seq_id, win, CASE WHEN win >= n - round(0.15 * n) THEN 'val' ELSE 'train' END
FROM others
"""
