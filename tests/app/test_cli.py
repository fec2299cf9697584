"""The command line: help everywhere, a fast --help, one-line errors."""

from __future__ import annotations

import argparse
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


def test_every_model_train_offers_is_one_the_trainer_builds():
    import argparse

    from riotlog.train.config import builtin_config
    from riotlog.train.models import build_model

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    model = next(a for a in sub.choices["train"]._actions if a.dest == "model")
    assert list(model.choices) == ["riot", "ariot", "gru"]  # the paper's three
    for kind in model.choices:
        cfg = builtin_config(f"{kind}-small")
        assert cfg.model.kind == kind
        assert sum(p.numel() for p in build_model(cfg.model).parameters()) > 0


def test_every_log_option_of_infer_counts() -> None:
    a = build_parser().parse_args(["infer", "pdr", "--lake", "L", "--log", "a.mcap",
                                   "--log", "b.mcap", "c.mcap"])
    assert a.log == ["a.mcap", "b.mcap", "c.mcap"]


def _value(action: argparse.Action, i: int = 0) -> str:
    """A value ``action`` accepts: its i-th choice, a number for a typed one, else a name."""
    if action.choices:
        return list(action.choices)[i]
    return str(30 * (i + 1)) if action.type in (int, float) else f"v{i}"


def _list_options() -> list[tuple[str, argparse.Action, list[str]]]:
    """Every option of every command that gathers a list, with the arguments its command
    needs besides it: (command, option, [positionals..., required options...])."""
    out = []
    for command, sp in sorted(_subparsers().items()):
        needed = [_value(a) for a in sp._actions
                  if not a.option_strings and a.nargs not in ("?", "*")]
        needed += [x for a in sp._actions if a.option_strings and a.required
                   for x in (a.option_strings[0], _value(a))]
        for a in sp._actions:
            if a.option_strings and (a.nargs in ("+", "*") or isinstance(a, argparse._AppendAction)):
                out.append((command, a, needed))
    return out


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    return next(a for a in build_parser()._actions if a.dest == "command").choices


def test_the_list_options_are_found():
    found = {(c, a.option_strings[0]) for c, a, _ in _list_options()}
    assert {("attention", "--at"), ("eval", "--version"), ("layout", "--version"),
            ("layout", "--attention"), ("infer", "--log"), ("split", "--param"),
            ("reproduce", "--models")} <= found


@pytest.mark.parametrize("command, option, needed", _list_options(),
                         ids=[f"{c}{a.option_strings[0]}" for c, a, _ in _list_options()])
def test_every_list_option_takes_its_values_both_ways(command, option, needed):
    """``--at 30 60 90``, ``--at 30 --at 60 --at 90`` and ``--at 30 60 --at 90`` give one
    list (a repeated option once dropped the earlier values), before or after the
    positionals (which an untyped option gives back)."""
    flag = option.option_strings[0]
    v = [_value(option, i) for i in range(3)]
    convert = option.type or str
    forms = [[flag, *v], [flag, v[0], flag, v[1], flag, v[2]], [flag, v[0], v[1], flag, v[2]]]
    for form in forms:
        args = build_parser().parse_args([command, *needed, *form])
        assert getattr(args, option.dest) == [convert(x) for x in v], form
        assert not [k for k in vars(args) if k.startswith("_")]  # the parser's own notes
        if option.type is not None:
            continue  # a typed option's values are its own: a name after them is refused
        args = build_parser().parse_args([command, *form, *needed])
        assert getattr(args, option.dest) == [convert(x) for x in v], form
        for positional in (a for a in _subparsers()[command]._actions if not a.option_strings):
            assert getattr(args, positional.dest) == _value(positional), form


def test_a_positional_after_a_list_option_is_its_own():
    p = build_parser()
    a = p.parse_args(["layout", "--version", "v1", "v2", "--attention", "v1", "l.json"])
    assert (a.version, a.attention, a.out) == (["v1", "v2"], ["v1"], "l.json")
    a = p.parse_args(["infer", "--log", "a.mcap", "b.mcap", "pdr", "--lake", "L"])
    assert (a.log, a.run, a.lake) == (["a.mcap", "b.mcap"], "pdr", "L")


@pytest.mark.parametrize("argv, message", [
    (["layout", "--version", "l.json"], "the following arguments are required: OUT.json"),
    (["layout", "--version"], "argument --version: expected at least one argument"),
    (["attention", "--log", "L", "--at", "30", "1"],
     "the following arguments are required: RUN"),
    (["attention", "r", "--log", "L", "--at", "30", "x"],
     "argument --at: invalid float value: 'x'"),
], ids=["nothing-left-to-give-back", "no-value", "a-number-is-no-name", "bad-value"])
def test_a_list_option_s_errors_are_argparse_s(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(argv)
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"riotlog {argv[0]}: error: {message}"


def _ingested_log(tree, lake) -> str:
    from riotlog.ingest import pipeline

    pipeline.ingest(tree, lake)
    return str(sorted((lake / "logs").glob("*.mcap"))[0])


def test_replay_stopped_by_ctrl_c_exits_130_in_one_line(tiny_tree, tmp_path):
    """The README's exit status 130 for Ctrl-C: the server listening (its port answers),
    SIGINT, and the process says so in one line and exits 130 (it once exited 0)."""
    import re
    import selectors
    import signal
    import time

    from websockets.sync.client import connect

    from riotlog.schemas import names

    log = _ingested_log(tiny_tree, tmp_path / "lake")
    proc = subprocess.Popen([sys.executable, "-m", "riotlog", "replay", log, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        port = None
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while port is None and time.monotonic() < deadline and proc.poll() is None:
                if sel.select(timeout=deadline - time.monotonic()):
                    m = re.search(r"ws://127\.0\.0\.1:(\d+)", proc.stdout.readline())
                    port = int(m.group(1)) if m else None
        assert port, f"no URL printed within 60 s: {proc.poll()} {proc.stderr.read() if proc.poll() is not None else ''}"
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[names.WS_SUBPROTOCOL],
                     open_timeout=10) as ws:
            ws.recv(timeout=10)  # it listens, and speaks: its serverInfo
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert err.splitlines() == ["riotlog: interrupted: the server stopped"], err
