"""``riotlog infer --ray``: one task a log on a local Ray cluster of two CPUs, on a local lake
and on an object-store lake (moto's S3 server on 127.0.0.1); the files it writes are the
files serial inference writes, byte for byte, honestly, and one broken log fails alone.

The commands run through ``riotlog.app.cli.main`` in this process, which joins the module's
cluster (tests/helpers/cluster.py) rather than starting one a command."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from riotlog import store
from riotlog.app import cli
from riotlog.lake import estimates, logs, splits
from riotlog.schemas import names
from tests.helpers.honesty import corrupt_ground_truth_after_t0, estimated_poses
from tests.helpers.lakes import make_lake, seq_ids

ALL = "all-test"  #: a split of the test lake whose test part is every sequence
WRITTEN = (names.LAKE_LOGS, f"{names.LAKE_TABLES}/{names.TABLE_ESTIMATES}")


@pytest.fixture(scope="module")
def base_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    lake = make_lake(tmp_path_factory.mktemp("infer-ray"), sequences=3, minutes=0.3, versions=())
    split_all(lake)
    return lake


def split_all(lake: Path) -> None:
    splits.make_split(lake, ALL, sql=(  # a window of each sequence to train on, so a split
        "SELECT seq_id, win, CASE WHEN win = 0 THEN 'train' ELSE 'test' END AS split "
        "FROM windows"))


def copy(base: Path, to: Path) -> Path:
    return Path(shutil.copytree(base, to))


def infer(lake: str | Path, *extra: str) -> int:
    return cli.main(["infer", names.VERSION_PDR, "--lake", str(lake), "--split", ALL, *extra])


def digests(lake: Path) -> dict[str, str]:
    """sha256 of every log and estimates table, by lake-relative path."""
    return {p.relative_to(lake).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for top in WRITTEN for p in sorted((lake / top).rglob("*")) if p.is_file()}


def upload(lake: Path, url: str) -> None:
    s = store.Store(url)
    for p in sorted(lake.rglob("*")):
        if p.is_file():
            s.put(p.relative_to(lake).as_posix(), p)


def remote_digests(url: str) -> dict[str, str]:
    s = store.Store(url)
    return {k: hashlib.sha256(s.get(k)[0]).hexdigest() for k in sorted(s.list())
            if k.startswith(WRITTEN)}


def test_through_ray_the_logs_and_tables_are_serial_infers_byte_for_byte(ray_cluster, base_lake,
                                                                         tmp_path, monkeypatch):
    serial, spread = copy(base_lake, tmp_path / "serial"), copy(base_lake, tmp_path / "ray")
    assert infer(serial) == 0
    monkeypatch.chdir(tmp_path)  # a lake given relative to a folder the workers are not in
    assert infer(spread.name, "--ray", "--jobs", "2") == 0
    want = digests(serial)
    assert len(want) == 2 * len(seq_ids(base_lake))  # a log and a table a sequence
    assert digests(spread) == want
    assert digests(base_lake) != want  # the estimates were written, not copied


def test_on_an_s3_lake_workers_write_the_same_objects_and_the_driver_pulls_no_log(
        ray_cluster, base_lake, s3_lake, tmp_path):
    local = copy(base_lake, tmp_path / "local")
    assert infer(local) == 0
    serial_url, ray_url = f"{s3_lake}-serial", f"{s3_lake}-ray"
    upload(base_lake, serial_url)
    upload(base_lake, ray_url)
    assert infer(serial_url) == 0
    store.reset_stats()
    assert infer(ray_url, "--ray", "--jobs", "2") == 0
    requests = store.stats()["requests"]
    assert remote_digests(ray_url) == remote_digests(serial_url) == digests(local)
    left = store.Store(ray_url).list()
    assert not [k for k in left if k.startswith((names.LAKE_JOURNAL, names.LAKE_LOCKS))]
    cache = tmp_path / "stage-cache"  # the stages of both commands (s3_lake's RIOTLOG_CACHE)
    pulled = {p.name for p in cache.rglob("*.mcap")}
    assert pulled == {f"{s}.mcap" for s in seq_ids(base_lake)}  # the serial command's only
    assert len(list(cache.rglob("*.mcap"))) == len(pulled)
    # the workers' requests are counted in the command's: each GETs its log and PUTs it back
    assert requests > 2 * 2 * len(pulled)


def test_ground_truth_after_t0_does_not_change_the_estimates_through_ray(ray_cluster, base_lake,
                                                                         tmp_path):
    clean, corrupted = copy(base_lake, tmp_path / "clean"), copy(base_lake, tmp_path / "bad")
    for k, log in enumerate(sorted((corrupted / names.LAKE_LOGS).glob("*.mcap"))):
        corrupt_ground_truth_after_t0(log, seed=k)
    assert infer(clean, "--ray", "--jobs", "2") == 0
    assert infer(corrupted, "--ray", "--jobs", "2") == 0
    for s in seq_ids(base_lake):
        a = estimated_poses(names.VERSION_PDR, logs.log_path(clean, s))
        b = estimated_poses(names.VERSION_PDR, logs.log_path(corrupted, s))
        for x, y in zip(a, b):
            assert (x == y).all(), s


def test_a_broken_log_fails_alone_and_the_others_are_written(ray_cluster, base_lake, tmp_path,
                                                             capsys):
    lake = copy(base_lake, tmp_path / "lake")
    ids = seq_ids(lake)
    broken = logs.log_path(lake, ids[1])
    data = broken.read_bytes()
    broken.write_bytes(data[: len(data) // 2])  # cut off: a copy that stopped half way
    before = broken.read_bytes()
    capsys.readouterr()
    assert infer(lake, "--ray", "--jobs", "2") == 1
    err = capsys.readouterr().err
    assert f"riotlog: error: {broken}" in err
    assert f"1 of {len(ids)} sequences failed" in err
    assert broken.read_bytes() == before
    assert not estimates.estimates_path(lake, names.VERSION_PDR, ids[1]).exists()
    for s in (ids[0], ids[2]):
        assert names.VERSION_PDR in logs.log_versions(logs.log_path(lake, s))
        assert estimates.estimates_path(lake, names.VERSION_PDR, s).is_file()


def test_truth_priors_are_refused_in_one_line_with_ray(base_lake, tmp_path, capsys):
    lake = copy(base_lake, tmp_path / "lake")
    before = digests(lake)
    assert infer(lake, "--priors", "truth", "--ray") == 2
    err = capsys.readouterr().err.strip()
    assert err == ("riotlog: error: --priors truth (not honest) runs in one process: not "
                   "with --ray or --jobs")
    assert digests(lake) == before


def test_a_trained_run_goes_to_the_workers_as_its_files_on_an_s3_lake(ray_cluster, s3_lake,
                                                                      tmp_path):
    """A run (a tiny one of tests/helpers/training.py) inferred by workers that pulled its
    folder ``runs/<version>/`` into their stages writes what one process writes."""
    from riotlog.train import trainer
    from tests.helpers import training

    lake = training.make_lake(tmp_path / "made", n_seq=3)
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps(training.tiny("riot").to_dict()))
    trainer.train_run(lake, "seq", "riot", config=str(config), name="tiny", log=None)
    split_all(lake)
    upload(lake, s3_lake)
    serial = copy(lake, tmp_path / "serial")
    args = ["--split", ALL]
    assert cli.main(["infer", "tiny", "--lake", str(serial), *args]) == 0
    assert cli.main(["infer", "tiny", "--lake", s3_lake, *args, "--ray", "--jobs", "2"]) == 0
    want = {k: v for k, v in digests(serial).items() if "tiny" in k or k.startswith("logs/")}
    got = remote_digests(s3_lake)
    assert {k: got[k] for k in want} == want
    assert sum(f"{names.TABLE_ESTIMATES}/tiny/" in k for k in got) == 3


def test_on_an_s3_lake_the_command_repairs_what_a_killed_infer_left_without_its_logs(
        ray_cluster, base_lake, s3_lake, tmp_path, capsys):
    """A journal entry whose table is missing (an infer killed between the log and the
    table): ``infer --ray``, whose command pulls no log, pulls that one log to rebuild it."""
    lake = copy(base_lake, tmp_path / "lake")
    assert infer(lake) == 0
    s = seq_ids(lake)[0]
    table = estimates.estimates_path(lake, names.VERSION_PDR, s)
    want = pq.read_table(table)
    table_key, entry_key = estimates.written_keys(names.VERSION_PDR, s)
    (lake / entry_key).parent.mkdir(parents=True, exist_ok=True)
    (lake / entry_key).write_text(json.dumps({
        "version": names.VERSION_PDR, "seq_id": s,
        "log": logs.log_path(lake, s).relative_to(lake).as_posix(), "table": table_key}))
    table.unlink()
    upload(lake, s3_lake)
    capsys.readouterr()
    assert cli.main(["infer", names.VERSION_STATIONARY, "--lake", s3_lake, "--split", ALL,
                     "--ray", "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert "repaired " in out and f"{names.VERSION_PDR}/{s}.parquet: rebuilt from" in out
    bucket = store.Store(s3_lake)
    got, _ = bucket.get(table_key)
    assert pq.read_table(io.BytesIO(got)).equals(want)
    assert bucket.head(entry_key) is None
