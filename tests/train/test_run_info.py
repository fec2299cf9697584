"""run.json's one typed definition (riotlog.schemas.runinfo.RunInfo): what the writer encodes
its readers decode, the catalog's ``runs`` view has its columns and values, a run written by
an earlier riotlog reads with its defaults, and a bad file is refused in one line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from riotlog.schemas import names, runinfo
from riotlog.schemas import tables as ts
from riotlog.schemas.runinfo import RunInfo

from riotlog import atomic
from riotlog.errors import RiotlogError
from riotlog.lake import catalog
from riotlog.train import runs

FULL = RunInfo(
    version="r1", model="ariot", split="by-seq", split_sql_sha256="ab" * 32,
    table_hashes={"samples": "cd" * 32}, window=100, stride=50, features=names.FEATURES_IMU6,
    input_frame=names.FRAME_INPUT_LEVEL, magnetic_field={"field_ut": "1.0,-15.0", "sequences": 3},
    config={"model": {"kind": "ariot", "d_model": 8}}, norm={"mean": [0.5], "std": [2.0]},
    ensemble={"members": [{"version": "r1-s1", "seed": 7, "sha256": "ef" * 32}]}, n_train=1200, n_val=300, code_version="0.1.0", git_commit=None, world_size=2, device="cpu",
    epochs=3, epochs_planned=5, cycle=1, steps=4_000_000_000, best_val_loss=0.125, best_epoch=2,
    seconds=12.5, created="2026-01-01T00:00:00+00:00", updated="2026-01-01T00:01:00+00:00")


def test_what_is_encoded_decodes_to_the_same_record_in_the_files_order():
    data = runinfo.encode(FULL)
    assert runinfo.decode(data) == FULL
    assert list(json.loads(data)) == [f.name for f in dataclasses.fields(RunInfo)]
    assert data.endswith(b"}\n")


def test_a_run_of_an_earlier_riotlog_reads_with_its_defaults_and_unknown_keys_are_ignored():
    old = runinfo.decode(json.dumps({"version": "v", "model": "riot", "split": "s",
                                     "window": 100, "best_val_loss": 1, "someday": [1]}))
    assert (old.stride, old.features, old.input_frame, old.magnetic_field) == (
        None, names.FEATURES_IMU9, names.FRAME_INPUT_BODY, None)
    assert old.best_val_loss == 1.0 and isinstance(old.best_val_loss, float)


@pytest.mark.parametrize(("content", "where", "expected"), [
    ('{"version": "v",\n "model": }', ":2:", "invalid JSON"),
    ('{"version": "v", "model": "riot", "split": "s"}', ": ", "key 'window': missing"),
    ('{"version": "v", "model": "riot", "split": "s", "window": "100"}', ": ",
     "key 'window': expected an integer, got '100'"),
    ('{"version": "v", "model": "riot", "split": "s", "window": 100, "epochs": true}', ": ",
     "key 'epochs': expected an integer, got True"),
    ('{"version": "v", "model": "riot", "split": "s", "window": 100, "config": [1]}', ": ",
     "key 'config': expected an object"),
    ('[1, 2]', ": ", "expected a JSON object"),
    ('{"version": "v", "model": "riot", "split": "s", "window": 100, "ensemble": {"members": []}}',
     ": ", "key 'ensemble': expected {\"members\": [{\"version\": str"),
    ('{"version": "v", "model": "riot", "split": "s", "window": 100, "ensemble": {"members": '
     '[{"version": "v-s1", "seed": "1", "sha256": "ab"}]}}', ": ", "key 'ensemble': member 1 is"),
])
def test_a_bad_run_json_is_refused_in_one_line_naming_the_file(tmp_path, content, where, expected):
    path = tmp_path / names.LAKE_RUNS / "v" / names.RUN_INFO
    path.parent.mkdir(parents=True)
    path.write_text(content)
    with pytest.raises(RiotlogError) as info:
        runs.read_info(tmp_path, "v")
    message = str(info.value)
    assert message.startswith(f"{path}{where}") and expected in message and "\n" not in message
    assert runs.list_runs(tmp_path) == []  # the listing leaves it out


def test_the_writer_the_readers_and_the_runs_view_share_the_fields(tmp_path):
    lake = tmp_path / "lake"
    atomic.write_parquet(lake / names.LAKE_TABLES / f"{names.TABLE_SEQUENCES}.parquet",
                         ts.SEQUENCES.empty_table())
    path = runs.run_dir(lake, FULL.version) / names.RUN_INFO
    runs.write_info(path, FULL)
    assert runs.read_info(lake, FULL.version) == FULL
    assert runs.list_runs(lake) == [{k: getattr(FULL, k) for k in (
        "version", "model", "split", "epochs", "epochs_planned", "best_val_loss", "best_epoch",
        "created")} | {"members": ["r1-s1"]}]
    view = catalog.run_query(lake, "select * from runs")
    assert view.column_names == [f.name for f in dataclasses.fields(RunInfo)]
    (row,) = view.to_pylist()
    jsons = {k for k, v in runinfo.SQL_COLUMNS.items() if v == "JSON"}
    assert {k: json.loads(v) if k in jsons and v is not None else v for k, v in row.items()} \
        == FULL.to_dict()
    # with no run at all the view is empty, with the same columns
    empty = tmp_path / "empty"
    atomic.write_parquet(empty / names.LAKE_TABLES / f"{names.TABLE_SEQUENCES}.parquet",
                         ts.SEQUENCES.empty_table())
    none = catalog.run_query(empty, "select * from runs")
    assert none.num_rows == 0 and none.column_names == view.column_names
    assert Path(path).read_bytes() == runinfo.encode(FULL)
