"""OxIOD's numbers as text: whole columns of values spelled as OxIOD's CSV files spell them,
vectorised (no Python per row or per number).

OxIOD's publisher wrote about five significant digits: ``%.5g`` of values rounded to
:data:`IMU_DECIMALS` for the IMU and :data:`VICON_DECIMALS` for Vicon, and in trolley files
the spreadsheet style (``1.50E+11``, ``-4.70E-05``: ``excel``). :func:`lines` writes CSV lines
of such numbers after a few prefix cells (:func:`text_cell`, the Vicon frame counter's
:func:`counter_cells`); :func:`rounded` gives the numbers the text stands for.

A value's text is a 12-byte cell "," ["-"] text, NUL-padded; a row of cells is a CSV line
once the NULs are deleted (bytes.translate, for a whole block at once). A value is
rounded to five significant digits d0..d4 x 10^e, and its cell is the bitwise OR of two
cells with disjoint bytes from two small tables: A for the sign, the exponent and d0 d1
(and whether d2..d4 are all zero), B for the sign, the exponent and d2 d3 d4. The
tables stay in the CPU cache, so formatting costs some 25 ns a value and no Python.
"""

from __future__ import annotations

import functools

import numpy as np

IMU_DECIMALS = 6  #: IMU values are rounded to 1e-6 before their 5 significant digits
VICON_DECIMALS = 8  #: Vicon values to 1e-8
_FINEST = VICON_DECIMALS  #: magnitudes are counted in units of 10^-_FINEST
_EXPONENTS = _FINEST + 3  #: e from -_FINEST to 2: magnitudes below 1000
_ZERO = _EXPONENTS  #: the exponent row that spells 0
_CELL = np.dtype({"names": ["lo", "hi"], "formats": ["<u8", "<u4"], "offsets": [0, 8],
                  "itemsize": 12})  #: 12 bytes, as two words to OR
_POW10 = 10.0 ** np.arange(-30, 31)  #: _POW10[30 + k] = 10^k


def _layout(e: int, excel: bool) -> tuple[list[int | str], int | None]:
    """How %.5g spells d0.d1d2d3d4 x 10^e: digit indices and literal characters, and the
    first digit that %.5g cuts when it and all after it are zero (with the point, when
    no fractional digit is left); None if nothing is ever cut."""
    if e <= -5:
        if excel:  # spreadsheet style: always three digits, capital E
            return [0, ".", 1, 2, "E", "-", "0", str(-e)], None
        return [0, ".", 1, 2, 3, 4, "e", "-", "0", str(-e)], 1
    if e >= 0:
        if e == 4:
            return [*range(5)], None
        return [*range(e + 1), ".", *range(e + 1, 5)], e + 1
    return ["0", ".", *["0"] * (-e - 1), *range(5)], 0


def _half_cells(e: int, excel: bool, negative: bool, high: bool, digits: list[np.ndarray],
                zero_from: list[np.ndarray]) -> np.ndarray:
    """(rows, 12) uint8: the bytes that table A (``high``: sign, d0, d1, literals) or B
    (d2, d3, d4) owns in the cells of exponent ``e``. ``digits[i]`` holds digit i's values
    for the digits the table owns, ``zero_from[i]`` whether digits i..4 are all zero."""
    tokens, first_cut = _layout(e, excel)
    rows = digits[0 if high else 2].size
    out = np.zeros((rows, _CELL.itemsize), dtype=np.uint8)
    if high:
        out[:, 0] = ord(",")
        if negative:
            out[:, 1] = ord("-")
    start = 2 if negative else 1
    for j, token in enumerate(tokens):
        if isinstance(token, int):
            if (token < 2) != high:
                continue
            cut = zero_from[token] if first_cut is not None and token >= first_cut else False
            out[:, start + j] = np.where(cut, 0, 48 + digits[token])
        elif token == "." and first_cut is not None:
            if (first_cut < 2) == high:  # the owner of the first cuttable digit decides
                out[:, start + j] = np.where(zero_from[first_cut], 0, ord("."))
        elif high:
            out[:, start + j] = ord(token)
    return out


@functools.cache
def _cell_tables(excel: bool) -> dict[str, np.ndarray]:
    """Tables A and B, each as its cells' two words in contiguous arrays "a_lo", "a_hi",
    "b_lo", "b_hi" (fast to gather from). A's row for (e, d0d1, rest zero, sign) is
    ((e + _FINEST) * 90 + d0d1 - 10) * 4 + 2 * rest_zero + negative; B's row for
    (e, d2d3d4, sign) is ((e + _FINEST) * 1000 + d2d3d4) * 2 + negative. The exponent
    row _ZERO spells "0" (in A; its B cells are empty)."""
    hi = np.arange(10, 100)
    lo = np.arange(1000)
    d_lo = [lo // 100, lo // 10 % 10, lo % 10]
    z_lo = [lo == 0, lo % 100 == 0, lo % 10 == 0]  # digits i..4 zero, i = 2, 3, 4
    a = np.zeros((_EXPONENTS + 1, 90, 2, 2, _CELL.itemsize), dtype=np.uint8)
    b = np.zeros((_EXPONENTS + 1, 1000, 2, _CELL.itemsize), dtype=np.uint8)
    for k in range(_EXPONENTS):
        e = k - _FINEST
        for negative in (False, True):
            for rest_zero in (False, True):  # whether d2..d4 are all zero
                z_hi = [np.zeros(90, dtype=bool), (hi % 10 == 0) & rest_zero]
                a[k, :, int(rest_zero), int(negative)] = _half_cells(
                    e, excel, negative, True, [hi // 10, hi % 10], z_hi)
            b[k, :, int(negative)] = _half_cells(e, excel, negative, False,
                                                 [lo, lo, *d_lo], [lo, lo, *z_lo])
    a[_ZERO, :, :, :, 0] = ord(",")
    a[_ZERO, :, :, :, 1] = ord("0")
    cells_a = a.reshape(-1, _CELL.itemsize).view(_CELL).ravel()
    cells_b = b.reshape(-1, _CELL.itemsize).view(_CELL).ravel()
    return {f"{name}_{word}": np.ascontiguousarray(cells[word])
            for name, cells in (("a", cells_a), ("b", cells_b)) for word in ("lo", "hi")}


def _magnitudes(x: np.ndarray, decimals: int,
                excel: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|x| rounded as OxIOD rounds it: 5 significant digits but no finer than
    10^-decimals (3 significant digits below 1e-4 in the spreadsheet style). Returns
    ``zero``, ``e`` (float) and ``n5`` (float), the exponent and the five digits of the
    magnitude n5 x 10^(e - 4 - _FINEST)."""
    n = np.abs(x)
    n *= 10.0 ** decimals
    np.rint(n, out=n)  # units of 10^-decimals
    if decimals < _FINEST:
        n *= 10.0 ** (_FINEST - decimals)  # exact: integers below 2^53
    if excel:  # 3 significant digits from 1e-5 to 1e-4 (1000 to 9999 units)
        three = (n >= 10 ** (_FINEST - 5)) & (n < 10 ** (_FINEST - 4))
        n[three] = np.rint(n[three] * 0.1) * 10.0
    zero = n == 0.0
    e = np.maximum(n, 1.0)
    np.log10(e, out=e)
    np.floor(e, out=e)  # digit count - 1 (exact at powers of ten: checked below)
    n5 = _POW10.take(34 - e.astype(np.int64))
    n5 *= n
    np.rint(n5, out=n5)  # the five digits, or 100000 when rounding carried
    carry = n5 >= 100_000.0
    if carry.any():
        e += carry
        n5[carry] = 10_000.0
    return zero, e, n5


if np.any(np.floor(np.log10(_POW10[30:46])) != np.arange(16)):
    raise ImportError("np.log10 is inexact at powers of ten; riotlog.ingest.csvnum relies on it")


def _cell_keys(x: np.ndarray, decimals: int, excel: bool) -> tuple[np.ndarray, np.ndarray]:
    """Rows of tables A and B for the values ``x``."""
    zero, e, n5 = _magnitudes(x, decimals, excel)
    if e.max(initial=0.0) >= _EXPONENTS:
        raise ValueError(f"{np.abs(x).max()} is too large for the OxIOD number format")
    n5 = n5.astype(np.float32)  # exact: every number below is an integer < 2^24
    e = e.astype(np.float32)
    high = n5 * np.float32(1e-3)
    np.floor(high, out=high)  # d0 d1
    low = high * np.float32(-1000.0)
    low += n5  # d2 d3 d4
    # B: (e * 1000 + low) * 2 + negative, e counted from -_FINEST as in _cell_tables
    key_b = e * np.float32(2000.0)
    key_b += low
    key_b += low
    key_b += x < 0
    # A: ((e * 90 + high - 10) * 2 + (low == 0)) * 2 + negative
    key_a = e * np.float32(360.0)
    key_a += np.float32(4.0) * high
    key_a -= np.float32(40.0)
    key_a += np.float32(2.0) * (low == 0)
    key_a += x < 0
    if zero.any():
        key_a[zero] = _ZERO * 360
        key_b[zero] = _ZERO * 2000
    return key_a.astype(np.int64), key_b.astype(np.int64)


def rounded(x: np.ndarray, decimals: int, excel: bool) -> np.ndarray:
    """The numbers the text of ``x`` spells, so that columns computed from others (the
    gravity column from the attitude) match them as written."""
    zero, e, n5 = _magnitudes(x, decimals, excel)
    value = n5 / _POW10.take(42 - e.astype(np.int64))  # exact powers: correctly rounded
    return np.where(zero, 0.0, np.copysign(value, x))


def text_cell(text: str) -> np.ndarray:
    """One cell holding ``text`` (the constant first column, the newline)."""
    raw = text.encode()
    if len(raw) > _CELL.itemsize:
        raise ValueError(f"{text!r} does not fit a cell")
    return np.frombuffer(raw.ljust(_CELL.itemsize, b"\0"), dtype=_CELL)[0]


_NEWLINE = text_cell("\n")


def lines(prefix: list[np.ndarray], x: np.ndarray, decimals: int, excel: bool) -> bytes:
    """CSV lines: the prefix cells (each one cell or (rows,) cells), then the values of
    ``x`` (cols, rows), then a newline."""
    tables = _cell_tables(excel)
    key_a, key_b = _cell_keys(x, decimals, excel)
    cols, rows = x.shape
    grid = np.empty((rows, len(prefix) + cols + 1), dtype=_CELL)
    for i, cells in enumerate(prefix):
        grid[:, i] = cells
    values = grid[:, len(prefix):-1].T
    for word in ("lo", "hi"):
        high, low = tables[f"a_{word}"].take(key_a), tables[f"b_{word}"].take(key_b)
        np.bitwise_or(high, low, out=values[word])
    grid[:, -1] = _NEWLINE
    return grid.tobytes().translate(None, b"\0")


@functools.cache
def _digit_words() -> tuple[np.ndarray, np.ndarray]:
    """The bytes of 0..9999 without leading zeros (4 bytes, NUL-padded on the left) and
    of 0..999 with them (3 bytes), each packed into a uint64, first byte lowest."""
    k = np.arange(10_000, dtype=np.uint64)
    high = np.zeros(10_000, dtype=np.uint64)
    for j in range(4):  # byte j is the digit of 10^(3-j), NUL while still leading
        power = np.uint64(10 ** (3 - j))
        digit = np.where(k >= power, 48 + (k // power) % 10, 0).astype(np.uint64)
        if j == 3:
            digit = 48 + k % 10
        high |= digit << np.uint64(8 * j)
    low = np.zeros(1000, dtype=np.uint64)
    for j in range(3):
        low |= (48 + (k[:1000] // np.uint64(10 ** (2 - j))) % 10) << np.uint64(8 * j)
    return high, low


def counter_cells(frames: np.ndarray, scientific: bool) -> np.ndarray:
    """(rows,) cells ",<counter>" of the Vicon frame counter (1000 <= counter < 10^7).
    With ``scientific``, every counter that %.5g spells exactly (3.6155e+05 for 361550) is
    written that way."""
    if frames.size and (frames.min() < 1000 or frames.max() >= 10 ** 7):
        raise ValueError("Vicon frame counters must lie in [1000, 10^7)")
    high, low = _digit_words()
    cells = np.zeros(frames.size, dtype=_CELL)
    word = high.take(frames // 1000) << np.uint64(8)  # "," then 4 + 3 digit bytes
    word |= low.take(frames % 1000) << np.uint64(40)
    word |= np.uint64(ord(","))
    cells["lo"] = word  # a little-endian field: byte 0 is the comma on any machine
    if scientific:
        exponent = np.where(frames >= 1_000_000, 6, 5)
        head = frames // 10 ** (exponent - 4)  # the first five digits
        rows = np.flatnonzero((frames >= 100_000) & (head * 10 ** (exponent - 4) == frames))
        cells[rows] = _sci_counter_chars(head[rows], exponent[rows]).view(_CELL).ravel()
    return cells


def _sci_counter_chars(head: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """``,d.dddde+0X`` for five-digit ``head`` and exponent X, trailing zeros cut."""
    chars = np.zeros((head.size, _CELL.itemsize), dtype=np.uint8)
    digits = [(48 + (head // 10 ** (4 - i)) % 10).astype(np.uint8) for i in range(5)]
    keep = 5 - sum((head % 10 ** j == 0).astype(np.int64) for j in range(1, 5))
    chars[:, 0] = ord(",")
    chars[:, 1] = digits[0]
    chars[:, 2] = np.where(keep > 1, ord("."), 0)
    for i in range(1, 5):
        chars[:, 2 + i] = np.where(keep > i, digits[i], 0)
    chars[:, 7:10] = np.frombuffer(b"e+0", dtype=np.uint8)
    chars[:, 10] = 48 + exponent
    return chars
