"""``riotlog info``: every metadata record of a log, in file order; its clock; its ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riotlog.app import cli
from riotlog.lake import logs
from riotlog.schemas import names
from tests.helpers.lakes import make_lake, seq_ids

VERSIONS = ("stationary", "pdr")


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One synthetic sequence, estimated by two baselines through ``riotlog infer``."""
    lake = make_lake(tmp_path_factory.mktemp("info"), sequences=1, minutes=0.2, versions=())
    log = logs.log_path(lake, seq_ids(lake)[0])
    for v in VERSIONS:
        assert cli.main(["infer", v, "--lake", str(lake), "--log", str(log)]) == 0
    return lake


@pytest.fixture
def log(lake: Path) -> Path:
    return logs.log_path(lake, seq_ids(lake)[0])


def _info(log: Path, capsys, *options: str) -> str:
    capsys.readouterr()
    assert cli.main(["info", str(log), *options]) == 0
    return capsys.readouterr().out


def test_every_estimate_record_is_listed_in_file_order(log, capsys):
    # the mcap reader's own view of the file: the sequence's record, then one a version
    want = [(m.name, m.metadata.get("version")) for m in logs.open_bulk(log).metadata]
    assert want == [(names.METADATA_SEQUENCE, None),
                    *((names.METADATA_ESTIMATE, v) for v in VERSIONS)]
    got = json.loads(_info(log, capsys, "--json"))["metadata"]
    assert [(m["name"], m["metadata"].get("version")) for m in got] == want
    assert got[1]["metadata"]["method"] == VERSIONS[0] and got[2]["metadata"]["method"] == VERSIONS[1]
    text = _info(log, capsys)
    headings = [line for line in text.splitlines() if line.startswith("metadata ")]
    assert headings == [f"metadata {name}:" for name, _ in want]
    versions = [line.split(" = ")[1] for line in text.splitlines() if line.startswith("  version = ")]
    assert versions == list(VERSIONS)
