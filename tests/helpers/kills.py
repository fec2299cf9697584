"""Kill-safety checks: a command's atomic writes counted, then the command killed (SIGKILL,
atomic's kill hook) at each of them in turn, on copies of a lake."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

from riotlog import atomic


def count_writes(monkeypatch, run: Callable[[], object]) -> int:
    """How many atomic writes ``run()`` makes (atomic's kill hook counts them, kills nothing)."""
    writes: list[int] = []
    with monkeypatch.context() as m:
        m.setattr(atomic, "_maybe_killed", lambda: writes.append(1))
        run()
    return len(writes)


def kill_at_every_write(lake: Path, tmp_path: Path, n_writes: int,
                        run_killed: Callable[[Path, dict], tuple[int, str]],
                        after_kill: Callable[[Path, int], None],
                        consistent: Callable[[Path], None]) -> None:
    """For each write 1..``n_writes`` and once past the last, on a fresh copy of ``lake``:
    ``run_killed(copy, env)`` (a process of its own; returns its exit status and stderr) with
    ``env`` killing it at that write. Killed at a write it must die by SIGKILL, and
    ``after_kill(copy, at)`` checks what the kill left and runs the repair; past the last
    write it must complete. ``consistent(copy)`` must hold after either."""
    for at in range(1, n_writes + 2):
        copy = Path(shutil.copytree(lake, tmp_path / f"at-{at}"))
        code, err = run_killed(copy, {atomic.KILL_AT_ENV: str(at)})
        if at > n_writes:
            assert code == 0, err  # no write left to be killed at
        else:
            assert code == -9, (at, err)
            after_kill(copy, at)
        consistent(copy)
        shutil.rmtree(copy)
