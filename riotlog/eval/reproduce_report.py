"""``riotlog reproduce``'s report, ``DIR/report.md``: for each evaluated split, the paper's
Table 1 in its layout (:mod:`riotlog.eval.table1`), the published figures beside ours, read
from the lake's ``metrics`` and ``sequences`` views (:mod:`riotlog.lake.catalog`).

It renders what ``eval`` measured; the only figures it makes are Table 1's column means.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from riotlog.eval import table1
from riotlog.schemas import names


@dataclass(frozen=True)
class Section:
    """One split's tables: its title, the eval report its metrics are from (the folder's name
    under ``LAKE/reports/``, the ``report`` column of the ``metrics`` view), and each
    model's honest version on it, ``(kind, version)`` in the tables' order."""

    title: str
    report: str
    versions: tuple[tuple[str, str], ...]


def _intro(root: Path, models: list[str], label: str) -> list[str]:
    return [f"# Reproduction of the RIOT paper's Table 1 on {root}", "",
            (f"Models {', '.join(models)} with the `{label}` configurations; metrics in the x-y "
             "plane, ATE and RTE (Δt = 1 s) in metres, sample-weighted means over the "
             "evaluated sequences that have each column's value, `(n)` sequences. "
             "*Published*: the paper's Table 1. *honest*: each window's priors are the "
             "model's own estimates, from the ground-truth pose at the first sample only. "
             "*truth priors (NOT honest)*: the ground-truth position priors of every window, "
             "the test-time protocol that gives figures of the paper's magnitude "
             "(docs/models.md). `stationary`: never moving from the first pose."), ""]


def _metrics(lake: Path, report: str) -> list[dict]:
    """Every (version, sequence) row of one eval report, with the sequence's columns."""
    from riotlog.lake import catalog

    return catalog.run_query(lake, (
        "SELECT m.version, m.seq_id, m.n_samples, m.ate_m, m.rte_m, s.user, s.attachment, "
        "s.activity, s.device FROM metrics m JOIN sequences s USING (seq_id) "
        f"WHERE m.report = '{report}' ORDER BY m.version, m.seq_id")).to_pylist()


def _section(lake: Path, models: list[str], section: Section) -> list[str]:
    rows = _metrics(lake, section.report)
    by_version: dict[str, list[dict]] = {}
    for r in rows:
        by_version.setdefault(r["version"], []).append(r)
    ours = []
    for kind, v in section.versions:
        title = table1.MODEL_TITLES.get(kind, kind)
        ours.append(table1.our_row(f"{title}, ours, honest (`{v}`)", by_version.get(v, [])))
        tv = v + names.TRUTH_PRIORS_SUFFIX
        ours.append(table1.our_row(f"{title}, ours, truth priors, NOT honest (`{tv}`)",
                                   by_version.get(tv, [])))
    ours.append(table1.our_row(f"`{names.VERSION_STATIONARY}`, ours",
                               by_version.get(names.VERSION_STATIONARY, [])))
    seqs = sorted({r["seq_id"] for r in rows})
    return table1.markdown(section.title, ours, models) + [
        (f"Evaluated sequences ({len(seqs)}): {', '.join(seqs) or 'none'}; the full "
         f"report with plots: `lake/{names.LAKE_REPORTS}/{section.report}/"
         f"{names.REPORT_MARKDOWN}`."), ""]


def markdown(lake: Path, root: Path, models: list[str], label: str,
             sections: list[Section]) -> str:
    """The report of a reproduction of ``root`` into ``lake``: models ``models`` with the
    ``label`` configurations, a Table 1 a section."""
    lines = _intro(root, models, label)
    for section in sections:
        lines += _section(lake, models, section)
    return "\n".join(lines)
