"""What the CLI prints: progress bars on stderr, tables and results on stdout."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table


# tables keep their columns when stdout is a file or a pipe
# no file given: rich writes to whatever sys.stdout / sys.stderr are at the time
_out = Console(highlight=False, width=None if sys.stdout.isatty() else 160)
_err = Console(stderr=True, highlight=False)


def out(text: str = "") -> None:
    _out.print(shown(text), markup=False, soft_wrap=True)


def err(text: str) -> None:
    """One line on stderr, never wrapped (tools and people grep these)."""
    print(shown(text), file=sys.stderr, flush=True)


def shown(text: str) -> str:
    """A message as printed: an object-store lake named by its URL, not its local stage."""
    from riotlog import stage

    return stage.shown(str(text))


class _Bar:
    def __init__(self, progress: Progress | None, task: int | None) -> None:
        self._p = progress
        self._t = task

    def update(self, done: int, total: int) -> None:
        if self._p is not None and self._t is not None:
            self._p.update(self._t, completed=done, total=total)


@contextmanager
def progress(label: str, unit: str) -> Iterator[_Bar]:
    """A progress bar on stderr (silent when stderr is not a terminal)."""
    if not _err.is_terminal:
        yield _Bar(None, None)
        return
    with Progress(TextColumn(f"{label}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn(unit), TimeElapsedColumn(), console=_err, transient=True) as p:
        yield _Bar(p, p.add_task(label, total=None))


def print_rows(columns, rows, title: str = "") -> None:
    """A table of strings: ``columns`` is the header, ``rows`` tuples of cells."""
    t = Table(title=shown(title) or None, title_justify="left")
    for c in columns:
        t.add_column(c)
    for r in rows:
        t.add_row(*[shown(str(x)) for x in r])
    _out.print(t)


def print_ingest_report(report) -> None:
    from riotlog.ingest.pipeline import STATUS_FAILED, STATUS_INGESTED, STATUS_UNCHANGED

    t = Table(title=shown(f"ingest into {report.lake}"), title_justify="left")
    for col, just in (("sequence", "left"), ("status", "left"), ("samples", "right"),
                      ("min", "right"), ("dist m", "right"), ("dup imu", "right"),
                      ("rep vicon", "right"), ("jumps", "right"), ("q flips", "right"),
                      ("log MB", "right")):
        t.add_column(col, justify=just)
    for r in report.results:
        if r.row is None:
            t.add_row(r.seq_id, r.status, *[""] * 8)
            continue
        w = r.row
        t.add_row(r.seq_id, r.status, f"{w['n_samples']:,}", f"{w['duration_s'] / 60:.1f}",
                  f"{w['distance_m']:.0f}", str(w["imu_duplicates"]), str(w["vicon_repeats"]),
                  str(w["vicon_jumps"]), str(w["quat_flips"]), f"{w['log_bytes'] / 1e6:.1f}")
    _out.print(t)
    for s in sorted({(str(s.path), s.reason) for s in report.skipped}):
        out(f"skipped {s[0]}: {s[1]}")
    failed = report.failed
    for r in failed:
        err(f"riotlog: error: {r.error}")
    summary = (f"{report.count(STATUS_INGESTED)} ingested, {report.count(STATUS_UNCHANGED)} "
               f"unchanged, {report.count(STATUS_FAILED)} failed")
    if report.skipped:
        summary += f", {len(report.skipped)} folders skipped"
    out(summary)
    if report.interrupted:
        err("riotlog: interrupted: run the same command again to finish")
    elif failed:
        err(f"riotlog: {len(failed)} of {len(report.results)} sequences failed (see above)")


def print_log_info(desc) -> None:
    """``desc``: a :class:`riotlog.lake.loginfo.LogDescription`."""
    from riotlog.lake import loginfo

    info = desc.info
    out(f"{info.path}  ({info.size_bytes / 1e6:.2f} MB, {info.chunks} chunks, "
        f"written by {info.library})")
    out(f"time  {loginfo.time_text(desc.time)}, {(info.end_ns - info.start_ns) / 1e9:.2f} s, "
        f"{info.messages:,} messages")
    if desc.time["note"]:
        out(f"      {desc.time['note']}")
    if desc.ground_truth is not None:
        out(f"ground truth  {loginfo.ground_truth_text(desc.ground_truth)}")
    t = Table(title="channels", title_justify="left")
    for col in ("id", "topic", "schema", "encoding", "messages"):
        t.add_column(col, justify="right" if col in ("id", "messages") else "left")
    for c in info.channels:
        t.add_row(str(c.id), c.topic, c.schema, c.encoding, f"{c.messages:,}")
    _out.print(t)
    for m in info.metadata:
        out(f"metadata {m.name}:")
        for k, v in m.metadata.items():
            out(f"  {k} = {v}")
    for a in info.attachments:
        out(f"attachment {a['name']} ({a['media_type']}, {a['bytes']:,} bytes)")
