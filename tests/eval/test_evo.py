"""evo (the odometry evaluation tool) agrees with riotlog eval on a real sequence.

Our TUM exports (``riotlog export``) run through evo's own command-line tools, with the
settings that match ours (x-y plane, no alignment, Δt = 1 s = 100 frames over every pair):
evo's APE and RPE RMSEs are our ATE and RTE. Needs the real OxIOD sample.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.core.trajectory import Plane
from evo.main_rpe import rpe as evo_rpe
from evo.tools import file_interface
from riotlog.ingest import pipeline
from riotlog.schemas import names

from riotlog.app import estimators
from riotlog.eval import evaluate, export

SEQ = "handheld-data1-2"
VERSION = "pdr"
BIN = Path(sys.executable).parent


def _evo(tool: str, *args: str, tmp: Path) -> float:
    """Run evo's ``tool`` (evo_ape, evo_rpe) on TUM files; returns its RMSE (m)."""
    exe = BIN / tool
    if not exe.exists():
        exe = Path(shutil.which(tool) or tool)
    res = tmp / f"{tool}-{len(list(tmp.glob('*.zip')))}.zip"
    env = {**os.environ, "HOME": str(tmp), "MPLBACKEND": "Agg"}  # evo keeps settings in ~/.evo
    p = subprocess.run([str(exe), "tum", *args, "--save_results", str(res), "--no_warnings"],
                       capture_output=True, text=True, env=env, timeout=120, check=False)
    assert p.returncode == 0, p.stdout + p.stderr
    return float(file_interface.load_res_file(res).stats["rmse"])


@pytest.fixture(scope="module")
def lake(oxiod_sample: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("evo")
    syn = base / "root" / "handheld" / "data1" / "syn"
    syn.mkdir(parents=True)
    for name in ("imu2.csv", "vi2.csv"):
        (syn / name).symlink_to(oxiod_sample / "handheld" / "data1" / "syn" / name)
    pipeline.ingest(base / "root", base / "lake")
    estimators.infer(VERSION, base / "lake", log_paths=[base / "lake" / "logs" / f"{SEQ}.mcap"],
                     log=lambda *a: None)
    return base / "lake"


def test_evo_ape_and_rpe_equal_our_ate_and_rte(lake: Path, tmp_path: Path) -> None:
    log = lake / names.LAKE_LOGS / f"{SEQ}.mcap"
    res = evaluate.evaluate(lake, versions=[VERSION], out=tmp_path / "report", plots=False)
    m = next(r for r in res.metrics if r.version == VERSION and r.seq_id == SEQ)
    gt, est = tmp_path / "gt.tum", tmp_path / "est.tum"
    export.export_tum(log, names.EXPORT_GT, gt, repaired=True, positions_only=True)
    export.export_tum(log, VERSION, est, positions_only=True)
    ape = _evo("evo_ape", str(gt), str(est), "--pose_relation", "trans_part",
               "--project_to_plane", "xy", tmp=tmp_path)
    rpe = _evo("evo_rpe", str(gt), str(est), "--pose_relation", "trans_part",
               "--delta", "100", "--delta_unit", "f", "--all_pairs",
               "--project_to_plane", "xy", tmp=tmp_path)
    assert m.ate_m > 0.5 and m.rte_m > 0.1  # a real estimate, not a trivial zero
    assert ape == pytest.approx(m.ate_m, rel=1e-9)
    assert rpe == pytest.approx(m.rte_m, rel=1e-9)

    # with the orientations kept, evo's RPE is another metric: each displacement is taken
    # in the frame of the pose it starts from, so heading errors enter it
    gt_q, est_q = tmp_path / "gt-q.tum", tmp_path / "est-q.tum"
    export.export_tum(log, names.EXPORT_GT, gt_q, repaired=True)
    export.export_tum(log, VERSION, est_q)
    ref, est_traj = sync.associate_trajectories(file_interface.read_tum_trajectory_file(gt_q),
                                                file_interface.read_tum_trajectory_file(est_q))
    rpe_q = evo_rpe(ref, est_traj, evo_metrics.PoseRelation.translation_part, delta=100,
                    delta_unit=evo_metrics.Unit.frames, all_pairs=True,
                    project_to_plane=Plane.XY).stats["rmse"]
    assert abs(rpe_q - m.rte_m) > 0.01 * m.rte_m


def test_repaired_is_for_the_ground_truth_only(lake: Path, tmp_path: Path) -> None:
    from riotlog.errors import RiotlogError

    with pytest.raises(RiotlogError, match="ground truth"):
        export.export_tum(lake / names.LAKE_LOGS / f"{SEQ}.mcap", VERSION, tmp_path / "x.tum",
                          repaired=True)
    assert not (tmp_path / "x.tum").exists()
