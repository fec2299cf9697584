"""``riotlog reproduce`` end to end on a small synthetic OxIOD tree with a tiny config: the
plan, every stage, the Table 1 report against the metrics it is made from, skipping by input
hashes (a second run does nothing, a lost output redoes its stage only, a changed source
redoes ingest), and one-line errors."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from riotlog.ingest import synth
from riotlog.schemas import names
from riotlog.train.config import RunConfig, builtin_config

from riotlog.app import reproduce
from riotlog.app.cli import main
from riotlog.errors import RiotlogError
from riotlog.eval import table1
from riotlog.lake import splits, tables

OXIOD = "Oxford Inertial Odometry Dataset"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny() -> RunConfig:
    cfg = builtin_config("riot-small-body")
    model = dataclasses.replace(cfg.model, d_model=16, d_ff=32, n_encoder_layers=1,
                                n_decoder_layers=1)
    return RunConfig(model, dataclasses.replace(cfg.train, batch_size=64, epochs_cycle1=1,
                                                epochs_cycle2=0, device="cpu"))


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("reproduce") / "oxiod"
    synth.synthesize(root, seed=0, sequences=8, minutes=0.2)
    for scene in ("handheld", "trolley"):  # one sequence each into the official test lists
        d = root / OXIOD / scene
        (d / "Test.txt").write_text((d / "Train.txt").read_text())
        (d / "Train.txt").write_text("")
    return root


@pytest.fixture(scope="module")
def done(tree: Path) -> tuple[Path, reproduce.ReproduceResult]:
    out = tree.parent / "out"
    r = reproduce.reproduce(tree, out, config={"riot": tiny()}, models=["riot"], plots=False,
                            jobs=1, log=lambda line: None)
    return out, r


def test_the_dry_run_plans_everything_and_writes_nothing(tree, tmp_path):
    out = tmp_path / "planned"
    r = reproduce.reproduce(tree, out, config={"riot": tiny()}, models=["riot"], dry_run=True)
    assert not out.exists()
    assert [p.status for p in r.plan] == ["to do"] * len(r.plan)
    stages = [p.name for p in r.plan]
    assert stages[0] == "ingest" and stages[-1] == "report"
    for s in ("split oxiod", "split paper", "split paper-unseen", "train riot-custom-oxiod",
              "train riot-custom-paper", "infer riot-custom-oxiod (honest)",
              "infer riot-custom-paper-truth-priors (truth priors, NOT honest)",
              "eval oxiod", "eval paper-unseen"):
        assert s in stages


def test_every_stage_ran_and_the_report_is_the_metrics(done):
    out, r = done
    assert r.ran == [p.name for p in r.plan] and r.skipped == []
    lake = out / reproduce.LAKE_DIR
    official = splits.load_split(lake, "oxiod")[1]
    paper = splits.load_split(lake, "paper")[1]
    assert sum(official["leakage"].values()) == 0 and sum(paper["leakage"].values()) > 0
    text = r.report.read_text()
    assert "RIOT, published" in text and "NOT honest (`riot-custom-oxiod-truth-priors`)" in text
    # the Handheld cell of our honest RIOT row on the official split, from metrics.parquet
    mets = pq.read_table(lake / names.LAKE_REPORTS / "eval-oxiod" / names.REPORT_METRICS)
    seqs = {s["seq_id"]: s for s in tables.read_sequences(lake).to_pylist()}
    rows = [m for m in mets.to_pylist() if m["version"] == "riot-custom-oxiod"
            and seqs[m["seq_id"]]["attachment"] == "handheld"]
    assert rows
    w = sum(m["n_samples"] for m in rows)
    ate = sum(m["ate_m"] * m["n_samples"] for m in rows) / w
    rte = sum(m["rte_m"] * m["n_samples"] for m in rows) / w
    # second half of the table: Slow Walking, Trolley, Handbag, Handheld, ...
    halves = [x for x in text.splitlines()
              if x.startswith("| RIOT, ours, honest (`riot-custom-oxiod`)")]
    handheld = halves[1].split("|")[2 + [c[0] for c in table1.COLUMNS[6:]].index("Handheld")]
    assert handheld.strip() == f"{table1._fmt(ate)} / {table1._fmt(rte)} ({len(rows)})"


def test_a_second_run_skips_everything_and_a_lost_output_redoes_its_stage(done, tree):
    out, first = done
    cfg = {"riot": tiny()}
    again = reproduce.reproduce(tree, out, config=cfg, models=["riot"], plots=False, jobs=1,
                                log=lambda line: None)
    assert again.ran == [] and len(again.skipped) == len(first.plan)
    (out / reproduce.LAKE_DIR / names.LAKE_REPORTS / "eval-oxiod" / names.REPORT_MARKDOWN).unlink()
    plan = reproduce.reproduce(tree, out, config=cfg, models=["riot"], plots=False,
                                dry_run=True).plan
    todo = [(p.name, p.why) for p in plan if p.status == "to do"]
    assert todo[0] == ("eval oxiod", "its outputs are gone")
    redo = reproduce.reproduce(tree, out, config=cfg, models=["riot"], plots=False, jobs=1,
                               log=lambda line: None)
    assert redo.ran[0] == "eval oxiod" and set(redo.ran) <= {"eval oxiod", "report"}
    # a changed source file: ingest is to do again, the rest waits for it
    src = next((tree / OXIOD / "handheld").rglob("imu*.csv"))
    st = src.stat()
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    plan = reproduce.reproduce(tree, out, config=cfg, models=["riot"], plots=False,
                                dry_run=True).plan
    assert (plan[0].status, plan[0].why) == ("to do", "its inputs changed")
    assert plan[1].why.startswith("after ingest")
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_bad_input_is_one_line(tree, tmp_path, capsys):
    with pytest.raises(RiotlogError, match="not a folder") as e:
        reproduce.reproduce(tmp_path / "none", tmp_path / "o", dry_run=True)
    assert str(tmp_path / "none") in str(e.value) and "\n" not in str(e.value)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("mine")
    assert main(["reproduce", str(tree), "--out", str(busy), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a reproduction folder" in err and str(busy) in err
    assert main(["reproduce", str(tree), "--out", str(tmp_path / "o"), "--models", "riot,lstm",
                 "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--models" in err and "lstm" in err, err


def test_the_cli_prints_the_plan(tree, tmp_path, capsys):
    assert main(["reproduce", str(tree), "--out", str(tmp_path / "o"), "--models", "gru",
                 "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "train gru-small-oxiod" in text and "dry run" in text
    assert not (tmp_path / "o").exists()


def test_models_are_named_space_or_comma_separated_once_each():
    assert reproduce.parse_models("riot,gru") == ["riot", "gru"]
    assert reproduce.parse_models(["riot,gru", "ariot", "riot"]) == ["riot", "gru", "ariot"]
    with pytest.raises(RiotlogError, match="--models 'riot,lstm': expected some of riot"):
        reproduce.parse_models(["riot", "lstm"])


def test_ctrl_c_in_ingest_stops_the_reproduction_and_records_no_ingest(tree, tmp_path):
    """Interrupted (SIGINT at the 11th atomic write: the first is reproduce.json, the next
    are ingest's, here in its third sequence), it exits 130 in one line and records no
    ingest: it once went on to split and train on two sequences of eight, and skipped ingest
    ever after. (Not earlier: a SIGINT while the first sequence's modules are imported on
    two threads can land in importlib's lock callback and hang Python.)"""
    import subprocess
    import sys

    from riotlog import atomic

    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "riotlog", "reproduce", str(tree), "--out", str(out),
                        "--models", "riot", "--jobs", "1"], capture_output=True, text=True,
                       timeout=300, env={**os.environ, atomic.KILL_AT_ENV: "11:INT"})
    assert r.returncode == 130, r.stderr
    assert r.stderr.splitlines() == ["riotlog: interrupted"]
    assert "ingest" not in (out / reproduce.STATE_FILE).read_text()
    assert 0 < len(list((out / reproduce.LAKE_DIR / names.LAKE_LOGS).glob("*.mcap"))) < 8
