"""The command line: help everywhere, a fast --help, one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from riotlog.app.cli import build_parser


def _commands() -> list[str]:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sorted(sub.choices)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "riotlog.app.cli", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("command", _commands())
def test_every_command_has_help(command):
    r = _run(command, "--help")
    assert r.returncode == 0
    assert r.stdout.startswith(f"usage: riotlog {command}")
    assert len(r.stdout.splitlines()) > 3


def test_version_and_top_level_help():
    assert _run("--version").stdout.strip().startswith("riotlog ")
    r = _run("--help")
    for command in _commands():
        assert command in r.stdout


def test_help_does_not_import_the_heavy_modules():
    code = ("import sys; from riotlog.app.cli import build_parser; build_parser(); "
            "heavy = [m for m in ('numpy', 'polars', 'pyarrow', 'torch', 'duckdb', 'mcap', "
            "'foxglove', 'matplotlib') if m in sys.modules]; print(heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr


def test_errors_are_one_line_with_exit_status_2(tmp_path):
    r = _run("info", str(tmp_path / "missing.mcap"))
    assert r.returncode == 2
    assert r.stderr.strip() == f"riotlog: error: {tmp_path / 'missing.mcap'}: no such file"
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 100)
    r = _run("info", str(bad))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
    r = _run("ingest", str(tmp_path / "nowhere"), "--lake", str(tmp_path / "lake"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"riotlog: error: {tmp_path / 'nowhere'}") and "not a folder" in r.stderr
    assert not (tmp_path / "lake").exists()


@pytest.mark.parametrize("argv", [["info"], ["diff", "a", "b"], ["eval", "--lake", "x", "--nope"],
                                  ["bench", "everything"], ["nonsense"]],
                         ids=["missing-arg", "missing-option", "unknown-flag", "bad-choice",
                              "unknown-command"])
def test_bad_arguments_exit_2_in_one_usage_line(argv, capsys):
    from riotlog.app import cli

    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == cli.EXIT_ERROR == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith("riotlog") and "error:" in err.splitlines()[-1]


def test_os_errors_are_one_line_and_bugs_keep_their_traceback_both_exit_2(tmp_path, capsys,
                                                                           monkeypatch):
    from riotlog.app import cli

    def unwritable(a):
        raise PermissionError(13, "Permission denied", str(tmp_path / "lake"))

    monkeypatch.setattr(cli, "_cmd_info", unwritable)
    assert cli.main(["info", "x.mcap"]) == 2
    assert capsys.readouterr().err == f"riotlog: error: {tmp_path / 'lake'}: Permission denied\n"

    def bug(a):
        return {}["missing"]

    monkeypatch.setattr(cli, "_cmd_info", bug)
    assert cli.main(["info", "x.mcap"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "KeyError" in err and "a bug in riotlog" in err


def test_the_cli_knows_the_models_the_trainer_knows():
    from riotlog.app.cli import MODELS
    from riotlog.train.config import MODEL_KINDS

    assert tuple(MODEL_KINDS) == MODELS


def test_every_log_option_of_infer_counts() -> None:
    a = build_parser().parse_args(["infer", "pdr", "--lake", "L", "--log", "a.mcap",
                                   "--log", "b.mcap", "c.mcap"])
    assert a.log == ["a.mcap", "b.mcap", "c.mcap"]
