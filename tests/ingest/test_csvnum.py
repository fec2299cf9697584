"""riotlog.ingest.csvnum: OxIOD's numbers as text, against Python's own formatting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riotlog.ingest import csvnum
from riotlog.ingest.synth import HANDHELD, TROLLEY, synthesize


def expected_text(value: float, decimals: int, excel: bool) -> str:
    """OxIOD's spelling of ``value``: %.5g of it rounded to ``decimals`` (the spreadsheet
    style writes values below 1e-4 as %.2E)."""
    if excel and 0 < abs(value) < 1e-4:
        return f"{value:.2E}"
    text = f"{round(value, decimals):.5g}"
    return "0" if float(text) == 0 else text


@pytest.mark.parametrize("decimals", [csvnum.IMU_DECIMALS, csvnum.VICON_DECIMALS])
@pytest.mark.parametrize("excel", [False, True], ids=["percent-g", "spreadsheet"])
def test_formatter_matches_python_across_magnitudes(decimals: int, excel: bool) -> None:
    rng = np.random.default_rng(decimals)
    magnitude = 10.0 ** rng.uniform(-9.5, 2.99, 20_000)
    edges = np.array([0.0, 1e-8, 1e-6, 9.99995e-5, 1e-4, 0.099999, 0.1, 9.99996, 99.9996, 999.99])
    x = np.concatenate([magnitude, edges]) * rng.choice([-1.0, 1.0], 20_010)
    x = np.concatenate([x, -edges])
    lines = csvnum.lines([csvnum.text_cell("0")], x[None, :], decimals, excel).decode().splitlines()
    cells = [line.split(",")[1] for line in lines]
    values = np.array([float(c) for c in cells])
    # each text is the canonical spelling of the number it stands for ...
    assert cells == [expected_text(v, decimals, excel) for v in values]
    # ... and that number is x rounded to the last digit written (ties either way: the
    # value is rounded to `decimals` first, as OxIOD's files are, then to its digits)
    def last_unit(v: np.ndarray) -> np.ndarray:
        digits = np.where(excel & (np.abs(v) < 1e-4), 3, 5)
        exponent = np.floor(np.log10(np.where(v == 0, 1.0, np.abs(v))))
        return np.maximum(10.0 ** (exponent - digits + 1), 10.0 ** -decimals)

    unit = np.maximum(last_unit(values), last_unit(x))  # 9.998e-05 -> 1.00E-04 -> 0.0001
    assert np.all(np.abs(values - x) <= 0.5 * unit + 0.5 * 10.0 ** -decimals + 1e-12 * np.abs(x))
    assert np.array_equal(csvnum.rounded(x, decimals, excel), values)


@pytest.mark.parametrize("scientific", [False, True])
def test_frame_counters_are_spelled_as_python_spells_them(scientific: bool) -> None:
    """Integers, or %.5g where it spells the counter exactly (3.6155e+05 for 361550)."""
    rng = np.random.default_rng(1)
    frames = np.concatenate([rng.integers(1000, 10**7, 5000), [1000, 9999, 99_999, 100_000,
                             100_001, 361_550, 999_990, 1_000_000, 1_234_500, 9_999_900,
                             9_999_999]]).astype(np.int64)
    cells = csvnum.counter_cells(frames, scientific)
    grid = np.empty((frames.size, 2), dtype=cells.dtype)
    grid[:, 0] = cells
    grid[:, 1] = csvnum.text_cell("\n")
    got = grid.tobytes().translate(None, b"\0").decode().splitlines()

    def python(f: int) -> str:
        short = f"{f:.5g}"
        return short if scientific and float(short) == f else str(f)

    assert got == [f",{python(f)}" for f in frames.tolist()]
    assert scientific == any("e" in g for g in got)
    with pytest.raises(ValueError, match="Vicon frame counters"):
        csvnum.counter_cells(np.array([999, 2000]), scientific)


@pytest.mark.parametrize("attachment", [HANDHELD, TROLLEY], ids=["percent-g", "spreadsheet"])
def test_every_number_synthesize_writes_is_spelled_as_oxiod_spells_it(
        tmp_path: Path, attachment: str) -> None:
    sequences = synthesize(tmp_path, seed=3, sequences=4, minutes=0.1)
    s = next(s for s in sequences if s.attachment == attachment)
    excel = attachment == TROLLEY
    files = ((s.imu_path, 1, csvnum.IMU_DECIMALS), (s.vi_path, 2, csvnum.VICON_DECIMALS))
    for path, first, decimals in files:
        for line in path.read_text().splitlines():
            for cell in line.split(",")[first:]:
                assert cell == expected_text(float(cell), decimals, excel), path
