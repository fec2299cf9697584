"""``riotlog eval --ray``: one task a sequence on a local Ray cluster of two CPUs, on a local
lake and on an object-store lake (moto's S3 server on 127.0.0.1): the same metrics table as
serial evaluation, whatever versions each log holds.

The commands run through ``riotlog.app.cli.main`` in this process, which joins the module's
cluster (tests/helpers/cluster.py) rather than starting one a command."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from riotlog import store
from riotlog.app import cli
from riotlog.schemas import names
from tests.helpers.lakes import make_lake, samples, seq_ids, write_version


@pytest.fixture(scope="module")
def base_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three sequences with the baselines, and a version only the first one's log holds (its
    ground truth shifted by 1 m): the other logs get rows of NaNs for it."""
    lake = make_lake(tmp_path_factory.mktemp("eval-ray"), sequences=3, minutes=0.3)
    first = seq_ids(lake)[0]
    s = samples(lake, first)
    write_version(lake, first, "extra", s["t_ns"], s["pos"] + 1.0)
    return lake


def evaluate(lake: str | Path, out: Path, *extra: str) -> int:
    return cli.main(["eval", "--lake", str(lake), "--out", str(out), "--no-plots", *extra])


def metrics_rows(path: Path) -> list[dict]:
    return pq.read_table(path).to_pylist()


def test_through_ray_the_metrics_table_is_serial_evals(ray_cluster, base_lake, tmp_path,
                                                       monkeypatch):
    assert evaluate(base_lake, tmp_path / "serial") == 0
    monkeypatch.chdir(base_lake.parent)  # a lake given relative to a folder the workers are not in
    assert evaluate(Path(base_lake.name), tmp_path / "ray", "--ray", "--jobs", "2") == 0
    serial = (tmp_path / "serial" / names.REPORT_METRICS).read_bytes()
    spread = (tmp_path / "ray" / names.REPORT_METRICS).read_bytes()
    assert spread == serial
    rows = metrics_rows(tmp_path / "ray" / names.REPORT_METRICS)
    versions = {r["version"] for r in rows}
    assert versions == {names.VERSION_STATIONARY, names.VERSION_PDR, "extra"}
    assert len(rows) == 3 * len(seq_ids(base_lake))  # "extra" too, NaN where a log lacks it
    assert sum(r["version"] == "extra" and r["n_samples"] > 0 for r in rows) == 1


def test_asked_for_versions_and_an_s3_lake_give_serial_evals_table(ray_cluster, base_lake, s3_lake,
                                                                   tmp_path):
    s = store.Store(s3_lake)
    for p in sorted(base_lake.rglob("*")):
        if p.is_file():
            s.put(p.relative_to(base_lake).as_posix(), p)
    local = tmp_path / "local"
    assert evaluate(base_lake, local, "--version", names.VERSION_PDR) == 0
    assert cli.main(["eval", "--lake", s3_lake, "--no-plots", "--version", names.VERSION_PDR,
                     "--ray", "--jobs", "2"]) == 0
    made = [k for k in s.list(names.LAKE_REPORTS) if k.endswith(f"/{names.REPORT_METRICS}")]
    assert len(made) == 1  # LAKE/reports/eval-<time>/, published by the command
    got, _ = s.get(made[0])
    assert got == (local / names.REPORT_METRICS).read_bytes()
    assert pq.read_table(io.BytesIO(got))["version"].unique().to_pylist() == [
        names.VERSION_STATIONARY, names.VERSION_PDR]
    cache = tmp_path / "stage-cache"  # the command's stage pulled no log (the tasks did)
    assert not list(cache.rglob("*.mcap"))
