"""Timing a measured path against its floor on a noisy machine: repeats of both sides
interleaved (the order alternating from round to round, so drift in the machine's speed hits
both alike), medians reported with their spread, and the ratio of each round's pair.

Every ``riotlog bench`` reports through these: ``spread`` is (max - min) / median.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

#: repeats of each side a bench runs unless told: with 3, three runs in a row of ``bench logs``
#: disagreed by 12-13% on its ratios, with 5 by 7-8%
DEFAULT_REPEATS = 5


def spread(xs: list[float]) -> float:
    """(max - min) / median."""
    m = statistics.median(xs)
    return (max(xs) - min(xs)) / m if m else 0.0


def timed(fn: Callable[[], float | None]) -> float:
    """Seconds of one call of ``fn``: the time it returns, or (None) its wall time."""
    t0 = time.perf_counter()
    got = fn()
    return got if got is not None else time.perf_counter() - t0


def median_of(reads: int, fn: Callable[[], float | None]) -> float:
    """The median of ``reads`` :func:`timed` calls: for a side so short that one call swings
    with whatever else the machine does meanwhile."""
    return statistics.median(timed(fn) for _ in range(reads))


def interleaved(sides: dict[str, Callable[[], float | None]], repeats: int
                ) -> dict[str, list[float]]:
    """Run each side ``repeats`` times, one of each a round, the order alternating from round
    to round; a side returns its own time (s) or None to be timed whole."""
    names_ = list(sides)
    out: dict[str, list[float]] = {k: [] for k in names_}
    for r in range(repeats):
        for k in (names_ if r % 2 == 0 else names_[::-1]):
            out[k].append(timed(sides[k]))
    return out


def summarise(times: dict[str, list[float]], measured: str, floor: str) -> dict:
    """Medians and spreads of both sides and their ratio, measured / floor, with the ratio of
    each round's pair (its median and spread)."""
    pairs = [a / b for a, b in zip(times[measured], times[floor])]
    return {f"{measured}_s": round(statistics.median(times[measured]), 4),
            f"{measured}_spread": round(spread(times[measured]), 3),
            f"{floor}_s": round(statistics.median(times[floor]), 4),
            f"{floor}_spread": round(spread(times[floor]), 3),
            "pair_ratio_median": round(statistics.median(pairs), 3),
            "pair_ratio_spread": round(spread(pairs), 3)}
