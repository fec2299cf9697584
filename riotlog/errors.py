"""The one exception type riotlog raises for anything a user can fix.

The CLI turns a :class:`RiotlogError` into one line on stderr and exit status 1; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class RiotlogError(Exception):
    """A problem with the user's input or environment, described in one line."""


class InputError(RiotlogError):
    """Bad content in an input file: names the file, the line and what was expected."""

    def __init__(self, path: Path | str, line: int | None, message: str) -> None:
        self.path = Path(path)
        self.line = line
        self.detail = message
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {message}")


class QueryError(RiotlogError):
    """A user's SQL that DuckDB refused: the CLI exits with status 2, not 1, so a script can
    tell bad SQL from a bad lake."""

    exit_status = 2
