"""What ``riotlog info`` says of a log beyond its records: what its clock means (how precisely
the recording is dated) and where its ground truth is present, from the ``riotlog.sequence``
metadata record (older logs lack some keys: what is not there is not invented)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

from riotlog.lake import recording
from riotlog.mcap.reader import LogInfo, info
from riotlog.schemas import names

#: ground truth that starts or ends this much later or earlier than the log, or pauses this
#: long, is said to (the tolerance of the GT_SPANS_KEY spans, whose gaps under it do not split)
GT_TOLERANCE_S = 1.0


@dataclass
class LogDescription:
    info: LogInfo
    time: dict  #: what the clock means: :func:`clock`
    ground_truth: dict | None  #: where the ground truth is: :func:`ground_truth`; None: not said

    def to_dict(self) -> dict:
        return {**self.info.to_dict(), "time": self.time, "ground_truth": self.ground_truth}


def describe(path: Path, *, verify: bool = False) -> LogDescription:
    """The log at ``path``: its summary (:func:`riotlog.mcap.reader.info`), its clock and its
    ground truth's spans."""
    i = info(Path(path), verify=verify)
    seq = i.record(names.METADATA_SEQUENCE)
    return LogDescription(i, clock(seq, i.start_ns), ground_truth(seq, i))


def _precision_ns(text: str | None) -> int | None:
    try:
        return int(Decimal(text) * names.NS_PER_S) if text else None
    except InvalidOperation:
        return None


def clock(seq: dict[str, str], first_ns: int) -> dict:
    """What the log's time means, from its sequence record (``first_ns``: the first message's
    time, where the record says nothing): the source, the first sample's time and the file's,
    the date as far as it is known, the precision (s) and the unit the start is rounded to.
    ``source`` None: not a riotlog log (no sequence record), nothing said of its clock."""
    source = seq.get(names.TIME_SOURCE_KEY) or (names.TIME_SOURCE_NONE if seq else None)
    start = int(seq.get(names.START_NS_KEY) or first_ns)
    precision = _precision_ns(seq.get(names.TIME_PRECISION_KEY))
    if source in (names.TIME_SOURCE_NONE, None):
        precision = None
    return {"source": source, "start_ns": start, "start_time": recording.rfc3339(start),
            "start_ns_file": int(seq.get(names.START_NS_FILE_KEY) or start),
            "date": seq.get(names.START_DATE_KEY) or recording.start_date(start, precision),
            "precision_s": None if precision is None else precision / names.NS_PER_S,
            "rounded_to": recording.start_unit(precision),
            "note": seq.get(names.TIME_NOTE_KEY)}


def time_text(t: dict) -> str:
    """The clock in a few words: ``date 2017-07 (±58 days)``, ``from <RFC 3339> (±5 ms)``."""
    if t["source"] == names.TIME_SOURCE_NONE:
        return "undated (from 0, 1970-01-01)"
    prec = ("" if t["precision_s"] is None
            else f" (±{recording.precision_text(round(t['precision_s'] * names.NS_PER_S))})")
    if t["rounded_to"] is None:
        return f"from {t['start_time']}{prec}"
    return f"date {t['date']}{prec}, log time from {recording.rfc3339(t['start_ns'], short=True)}"


def ground_truth(seq: dict[str, str], i: LogInfo) -> dict | None:
    """Where the ground truth is, from the GT_SPANS_KEY spans: the spans (s from the log's
    first sample), the log's duration, how late it starts, how early it ends and its pauses
    ([from_s, to_s]); ``error``: the key is not a list of [start_s, end_s]. None: the log
    does not say."""
    text = seq.get(names.GT_SPANS_KEY)
    if text is None:
        return None
    try:
        duration = float(seq.get("duration_s") or (i.end_ns - i.start_ns) / names.NS_PER_S)
    except ValueError:
        duration = (i.end_ns - i.start_ns) / names.NS_PER_S
    try:
        spans = [[float(a), float(b)] for a, b in json.loads(text)]
    except (ValueError, TypeError):
        return {"spans_s": None, "log_s": duration,
                "error": f"{names.GT_SPANS_KEY} is {text!r}: expected a JSON list of "
                         f"[start_s, end_s]"}
    out = {"spans_s": spans, "log_s": duration,
           "present_s": round(sum(b - a for a, b in spans), 2)}
    if spans:
        out.update(starts_late_s=round(spans[0][0], 2),
                   ends_early_s=round(max(duration - spans[-1][1], 0.0), 2),
                   pauses_s=[[a[1], b[0]] for a, b in zip(spans, spans[1:])])
    return out


def ground_truth_text(g: dict) -> str:
    """``12.3-150.4 s of 169.4 s (starts 12.3 s late, ends 19.0 s early)``."""
    if g.get("error"):
        return g["error"]
    if not g["spans_s"]:
        return f"none in {g['log_s']:.1f} s"
    spans = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in g["spans_s"])
    said = []
    if g["starts_late_s"] > GT_TOLERANCE_S:
        said.append(f"starts {g['starts_late_s']:.1f} s late")
    said += [f"pauses {b - a:.1f} s at {a:.1f} s" for a, b in g["pauses_s"]]
    if g["ends_early_s"] > GT_TOLERANCE_S:
        said.append(f"ends {g['ends_early_s']:.1f} s early")
    return f"{spans} s of {g['log_s']:.1f} s ({', '.join(said) or 'the whole log'})"
