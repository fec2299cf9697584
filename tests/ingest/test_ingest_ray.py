"""``riotlog ingest --ray``: one Ray task a sequence on a local cluster of two CPUs, into a
lake folder and into an ``s3://`` lake (moto's S3 server), and ``--jobs 2``'s process pool
on an ``s3://`` lake. Each gives the lake a ``--jobs 1`` ingest gives, byte for byte; a
sequence with bad input fails alone. Without Ray or moto these tests fail, not skip.

One cluster serves the module (a start costs seconds): ``ingest --ray`` finds Ray
initialised and uses it."""

from __future__ import annotations

from pathlib import Path

import pytest

from riotlog import engine, stage, store
from riotlog.app import cli
from riotlog.ingest import pipeline, synth
from riotlog.lake import logs, tables
from riotlog.schemas import names
from tests.helpers.lake_hashes import folder_hashes, store_hashes

N_SEQUENCES = 6


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tree")
    synth.synthesize(out, seed=7, sequences=4, minutes=0.2, nexus5=1, large_scale=1)
    return out


@pytest.fixture(scope="module")
def reference(tree, tmp_path_factory) -> dict[str, str]:
    """The files of a ``--jobs 1`` ingest of the tree into a lake folder, by sha256."""
    lake = tmp_path_factory.mktemp("reference") / "lake"
    report = pipeline.ingest(tree, lake, jobs=1)
    assert report.count(pipeline.STATUS_INGESTED) == N_SEQUENCES
    return folder_hashes(lake)


def test_ray_ingest_into_a_folder_equals_a_serial_ingest(ray_cluster, tree, reference, tmp_path,
                                                         monkeypatch):
    lake = tmp_path / "lake"
    engines: list[str | None] = []
    run = engine.run
    monkeypatch.setattr(engine, "run", lambda *a, **kw: (engines.append(kw.get("ray")),
                                                         run(*a, **kw))[1])
    seen: list[tuple[int, int]] = []
    report = pipeline.ingest(tree, lake, jobs=2, ray=engine.RAY_LOCAL,
                             on_progress=lambda r, done, total: seen.append((done, total)))
    assert report.count(pipeline.STATUS_INGESTED) == N_SEQUENCES and not report.failed
    assert seen == [(k, N_SEQUENCES) for k in range(1, N_SEQUENCES + 1)]
    assert engines == [engine.RAY_LOCAL]  # on the cluster, not in a pool
    assert folder_hashes(lake) == reference


@pytest.mark.parametrize("how", ["ray", "pool"])
def test_ingest_into_an_s3_lake_equals_a_serial_ingest_into_a_folder(
        how, request, s3_lake, tree, reference, capsys):
    """Each task writes its own sequence's objects; the driver counts their requests."""
    if how == "ray":
        request.getfixturevalue("ray_cluster")
    store.reset_stats()
    status = cli.main(["ingest", str(tree), "--lake", s3_lake, "--jobs", "2",
                       *(["--ray"] if how == "ray" else [])])
    assert status == 0, capsys.readouterr().err
    assert f"{N_SEQUENCES} ingested, 0 unchanged, 0 failed" in capsys.readouterr().out
    made = store.stats()
    assert store_hashes(s3_lake) == reference
    listed = store.Store(s3_lake).list()
    table = tables.sequences_path(Path()).as_posix()  # the driver's own
    by_tasks = sum(o.size for k, o in listed.items() if k != table)
    assert made["bytes_up"] >= by_tasks  # the tasks' uploads, counted here
    # a sequence: its 3 objects and the sequences table PUT, nothing looked up (the driver's
    # listing says what exists); the lake's listing and lease a few more, once
    assert 4 * N_SEQUENCES <= made["requests"] <= 4 * N_SEQUENCES + 8, made


def test_a_broken_csv_fails_its_sequence_only(ray_cluster, s3_lake, tree, tmp_path, capsys):
    import shutil

    broken = tmp_path / "tree"
    shutil.copytree(tree, broken)
    imu = broken / synth.OXIOD_ROOT / "handheld/data1/syn/imu1.csv"
    imu.write_text("1,2,3\n")
    status = cli.main(["ingest", str(broken), "--lake", s3_lake, "--ray", "--jobs", "2"])
    out, err = capsys.readouterr()
    assert status == 1, err
    errors = [line for line in err.splitlines() if line.startswith("riotlog: error:")]
    assert errors == [f"riotlog: error: {imu}:1: 3 columns, expected 16"], err
    assert f"{N_SEQUENCES - 1} ingested, 0 unchanged, 1 failed" in out
    listed = store.Store(s3_lake).list()
    made = {k for k in listed if k.startswith(names.LAKE_LOGS + "/")}
    assert len(made) == N_SEQUENCES - 1
    assert logs.log_path(Path(), "handheld-data1-1").as_posix() not in made
    assert not [k for k in listed if stage.private(k)]  # no temporary object, no lease left


def test_ctrl_c_cancels_the_tasks_and_the_next_run_completes(ray_cluster, tree, reference,
                                                             tmp_path):
    lake = tmp_path / "lake"

    def interrupt(result, done, total):
        raise KeyboardInterrupt

    try:
        report = pipeline.ingest(tree, lake, jobs=2, ray=engine.RAY_LOCAL, on_progress=interrupt)
    except KeyboardInterrupt:
        pytest.fail("the interrupt went through ingest: expected a report saying it stopped")
    assert report.interrupted and len(report.results) == 1
    again = pipeline.ingest(tree, lake, jobs=1)
    assert (again.count(pipeline.STATUS_UNCHANGED), again.count(pipeline.STATUS_INGESTED)) == (
        1, N_SEQUENCES - 1)
    assert folder_hashes(lake) == reference


def test_a_task_given_the_drivers_listing_makes_no_lookups(s3_lake, tree, reference, monkeypatch):
    """The driver's listing (taken under the lease) tells each task which of its objects exist:
    the task asks the store nothing before it writes them, and its PUTs stay conditional on
    those versions. Without it, the task looks each one up (3 HEADs)."""
    from riotlog.ingest import oxiod

    src = oxiod.discover(tree).sequences[0]
    keys = pipeline.output_keys(src.seq_id)
    heads: list[str] = []
    head = store.Store.head
    monkeypatch.setattr(store.Store, "head", lambda self, key: (heads.append(key),
                                                                head(self, key))[1])
    result, _ = pipeline.ingest_task(src, None, s3_lake, names.DEFAULT_WINDOW,
                                     names.DEFAULT_STRIDE, None, False,
                                     {k: None for k in keys})
    assert result.status == pipeline.STATUS_INGESTED and heads == []
    objects = store_hashes(s3_lake)
    assert {k: objects[k] for k in keys} == {k: reference[k] for k in keys}
    listing = store.Store(s3_lake).list()
    result, _ = pipeline.ingest_task(src, None, s3_lake, names.DEFAULT_WINDOW,
                                     names.DEFAULT_STRIDE, None, True,
                                     {k: listing[k] for k in keys})
    assert result.status == pipeline.STATUS_INGESTED and heads == []  # overwritten: If-Match
    stale = {k: store.Obj(listing[k].size, '"0"') for k in keys}
    with pytest.raises(store.Conflict, match="another writer changed it"):  # its sequence fails
        pipeline.ingest_task(src, None, s3_lake, names.DEFAULT_WINDOW, names.DEFAULT_STRIDE,
                             None, True, stale)
    assert store_hashes(s3_lake) == objects  # nothing overwritten
    pipeline.ingest_task(src, None, s3_lake, names.DEFAULT_WINDOW, names.DEFAULT_STRIDE, None,
                         True)
    assert sorted(heads) == sorted(keys)
