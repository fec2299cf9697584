"""The RIOT paper's Table 1, its published figures, and ours in the same layout.

The paper's Table 1 (paper/riot-paper.tex, ``tab1``) has a column pair (ATE, RTE, metres,
x-y plane) for each held-out variable value: users 2 to 5, pocket, running, slow walking,
trolley, handbag, handheld, iPhone 5 and iPhone 6, and a row a model (GRU, ARIOT, RIOT).
Ours: for each column, the sample-weighted mean of the metrics of the evaluated sequences
that have that value (``sequences.user = 'user2'``, ``attachment = 'pocket'``, ...), with the
number of sequences it averages; a dash where no evaluated sequence has it.

The paper's figures were made with ground-truth position priors at test time (see
docs/models.md, "The paper's figures explained"); a row of ours that used them says so.
"""

from __future__ import annotations

from dataclasses import dataclass

#: (title, sequences column, value), in the paper's order
COLUMNS = (
    ("User 2", "user", "user2"), ("User 3", "user", "user3"), ("User 4", "user", "user4"),
    ("User 5", "user", "user5"), ("Pocket", "attachment", "pocket"),
    ("Running", "activity", "running"), ("Slow Walking", "activity", "slow walking"),
    ("Trolley", "attachment", "trolley"), ("Handbag", "attachment", "handbag"),
    ("Handheld", "attachment", "handheld"), ("iPhone 5", "device", "iPhone 5"),
    ("iPhone 6", "device", "iPhone 6"),
)

#: model kind -> (ATE, RTE) a column, in COLUMNS' order, as published (metres)
PAPER = {
    "gru": ((0.0796, 0.0110), (0.0692, 0.0100), (0.0757, 0.0121), (0.0856, 0.0114),
            (0.1013, 0.125), (0.1589, 0.0171), (0.2634, 0.0077), (0.0881, 0.0116),
            (0.2021, 0.0112), (7.352, 0.0357), (0.1172, 0.0138), (0.1133, 0.0110)),
    "ariot": ((0.0994, 0.0093), (0.0934, 0.0088), (0.0960, 0.0094), (0.1027, 0.0100),
              (0.1059, 0.0088), (0.1279, 0.0144), (0.1082, 0.0060), (0.1033, 0.0099),
              (0.1096, 0.0091), (0.3196, 0.0129), (0.1046, 0.0090), (0.1036, 0.0089)),
    "riot": ((0.0681, 0.0090), (0.0655, 0.0085), (0.0654, 0.0091), (0.0721, 0.0096),
             (0.0676, 0.0085), (0.0990, 0.0140), (0.0660, 0.0058), (0.0690, 0.0096),
             (0.0694, 0.0089), (0.4438, 0.0109), (0.0690, 0.0086), (0.0667, 0.0085)),
}
MODEL_TITLES = {"gru": "GRU", "ariot": "ARIOT", "riot": "RIOT"}


@dataclass(frozen=True)
class Row:
    """A row of ours: a label, and per column (ATE, RTE, sequences) or None."""

    label: str
    cells: tuple[tuple[float, float, int] | None, ...]


def our_row(label: str, metrics: list[dict]) -> Row:
    """``metrics``: one dict a sequence of one version, with the sequence's columns and
    ``n_samples``, ``ate_m``, ``rte_m``; NaN metrics are left out of the means."""
    cells = []
    for _title, column, value in COLUMNS:
        rows = [m for m in metrics if m.get(column) == value
                and m["ate_m"] == m["ate_m"] and m["rte_m"] == m["rte_m"]]
        w = sum(m["n_samples"] for m in rows)
        if not rows or w == 0:
            cells.append(None)
            continue
        cells.append((sum(m["ate_m"] * m["n_samples"] for m in rows) / w,
                      sum(m["rte_m"] * m["n_samples"] for m in rows) / w, len(rows)))
    return Row(label, tuple(cells))


def _fmt(x: float) -> str:
    return f"{x:.4f}" if abs(x) < 10 else f"{x:.2f}"


def markdown(title: str, rows: list[Row], models: list[str]) -> list[str]:
    """Two tables of six column pairs each, as the paper prints it: for each model its
    published row, then ours (each cell ``ATE / RTE`` m, with ``(n)`` sequences)."""
    out = [f"### {title}", ""]
    for half in (COLUMNS[:6], COLUMNS[6:]):
        idx = [COLUMNS.index(c) for c in half]
        out.append("| model | " + " | ".join(f"{c[0]} ATE / RTE (m)" for c in half) + " |")
        out.append("|---" * (len(half) + 1) + "|")
        for kind in models:
            if kind in PAPER:
                out.append(f"| {MODEL_TITLES.get(kind, kind)}, published | " + " | ".join(
                    f"{_fmt(PAPER[kind][i][0])} / {_fmt(PAPER[kind][i][1])}" for i in idx) + " |")
        for r in rows:
            cells = []
            for i in idx:
                c = r.cells[i]
                cells.append("–" if c is None else f"{_fmt(c[0])} / {_fmt(c[1])} ({c[2]})")
            out.append(f"| {r.label} | " + " | ".join(cells) + " |")
        out.append("")
    return out
