"""``s3://`` arguments on the command line (riotlog/app/remote.py): inside an ``s3://`` lake
they name its objects; anywhere else they are refused in one line before anything is
written (a command took them for a folder named ``s3:``, and pyarrow's traceback followed);
ingest's ROOT may name any bucket."""

from __future__ import annotations

import pytest

from riotlog.app import cli


@pytest.mark.parametrize("argv", [
    ["eval", "--lake", "LAKE", "--out", "s3://elsewhere/report", "--no-plots"],
    ["info", "s3://elsewhere/logs/x.mcap"],
    ["layout", "--lake", "LAKE", "s3://elsewhere/layout.json"],
])
def test_an_s3_path_with_a_local_lake_is_one_line_and_writes_nothing(argv, tmp_path, monkeypatch,
                                                                      capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "LAKE").mkdir()
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "s3://elsewhere/" in err and "with an s3:// --lake" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["LAKE"]  # no folder "s3:"


def test_an_s3_path_outside_the_s3_lake_is_refused_and_roots_anywhere_are_taken(
        s3_lake, tmp_path, capsys):
    bucket = s3_lake.split("/")[2]
    assert cli.main(["eval", "--lake", s3_lake, "--out", f"s3://{bucket}/other/r"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"inside the lake {s3_lake}" in err
    # ingest's ROOT names a tree kept as objects, in any bucket: an empty one is its own error
    assert cli.main(["ingest", f"s3://{bucket}/raw", "--lake", str(tmp_path / "lake")]) == 2
    err = capsys.readouterr().err
    assert "an s3:// path here" not in err and f"s3://{bucket}/raw" in err, err
