"""OxIOD's on-disk format, defined once: folders, file names, columns, the per-scene lists
and the multi-users ``Readme.txt``. The reader (:mod:`riotlog.ingest.oxiod`) and the
synthetic writer (:mod:`riotlog.ingest.synth`) both take it from here; ``OXIOD.md`` of the
project has the facts behind it.
"""

from __future__ import annotations

import re
from decimal import Decimal, InvalidOperation

from riotlog.schemas import names

OXIOD_ROOT = "Oxford Inertial Odometry Dataset"  #: the published root (never depended on)
SYN_DIR = "syn"  #: IMU and ground truth resampled onto one 100 Hz clock
RAW_DIR = "raw"  #: not synchronised; not ingested
README_FILE = "Readme.txt"  #: multi users: which sequences were carried how
TRAIN_LIST = "Train.txt"  #: per scene: the official train part
TEST_LIST = "Test.txt"  #: per scene: the official test part

#: ``imuK.csv`` / ``viK.csv`` (Vicon) or ``tangoK.csv`` (large scale): a sequence's pair of
#: files in a ``syn/`` folder
PAIR = re.compile(r"^(imu|vi|tango)(\d+)\.csv$")


def imu_name(k: int) -> str:
    return f"imu{k}.csv"


def vicon_name(k: int) -> str:
    return f"vi{k}.csv"


def tango_name(k: int) -> str:
    return f"tango{k}.csv"


#: leaf folders whose sequences have Tango ground truth (``tangoK.csv``), not Vicon
TANGO_SCENE = "large scale"
#: leaf folders whose ``imuK.csv`` is the 10-column Android layout
ANDROID_DEVICE = "nexus 5"


# --- columns (header-less CSV, one row a 10 ms sample) ---------------------------------------
IMU_COLUMNS = 16  #: iPhone ``imuK.csv``
IMU_TIME = 0  #: one constant a file in syn/: the recording's unix time in SYN_TIME_UNIT_NS
IMU_ATTITUDE = slice(1, 4)  #: CoreMotion roll, pitch, yaw, rad
IMU_ROTATION_RATE = slice(4, 7)  #: rad/s
IMU_GRAVITY = slice(7, 10)  #: G, iOS sign: about (0, 0, -1) with the screen up
IMU_USER_ACCEL = slice(10, 13)  #: G, gravity removed
IMU_MAGNETIC = slice(13, 16)  #: uT
#: In ``large scale/`` column 0 is the precise unix time (s, 10 ms resolution), not a
#: constant; a few rows are stored out of order. A row more than this far behind the
#: largest time before it is refused (the real files reach 20 ms).
IMU_TIME_TOLERANCE_NS = 50_000_000

#: the unit of column 0 of ``syn/`` files (iPhone, nexus 5 and Vicon alike): 10 ms. The
#: constant is the recording's unix time in this unit, printed with 3 to 5 significant
#: digits (``1.4955e+11``, ``1.50E+11``), so it dates the recording to within half a unit
#: of its last printed digit: +-14 h for 5 digits, +-58 days for 3 (checked against the
#: precise unix time of the large-scale IMU files, which agree).
SYN_TIME_UNIT_NS = 10_000_000


#: the latest start a time cell may give, unix ns: 2**62 (the year 2116), so that a
#: recording's sample times (start + k * 10 ms) stay inside int64
LATEST_START_NS = 1 << 62


def syn_start_time(cell: str) -> tuple[int, int] | None:
    """(unix time ns, precision ns) of a ``syn/`` file's column-0 text ``cell``: the
    value times SYN_TIME_UNIT_NS, exact (decimal arithmetic), and half a unit of its last
    printed digit. None for a cell that dates nothing (empty, zero, negative, not a number,
    or later than :data:`LATEST_START_NS`, which int64 nanoseconds could not carry through a
    recording: a mistyped digit, ``9.4955e+11`` for ``1.4955e+11``)."""
    try:
        d = Decimal(cell.strip())
    except InvalidOperation:
        return None
    if not d.is_finite() or d <= 0:
        return None
    exponent = d.as_tuple().exponent  # of the last printed digit
    start = int(d * SYN_TIME_UNIT_NS)
    if start > LATEST_START_NS:
        return None
    precision = int(Decimal(10) ** exponent * SYN_TIME_UNIT_NS / 2)
    return start, max(precision, 1)


def first_time_cell(raw: bytes, limit: int = 1000) -> str | None:
    """The first non-zero column-0 cell of a header-less CSV file's text ``raw`` (the nexus
    5 pads its first rows with zeros), looking at its first ``limit`` lines; a UTF-8 byte
    order mark before the first is skipped, as the CSV reader skips it."""
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    for line in raw.split(b"\n", limit)[:limit]:
        cell = line.split(b",", 1)[0].strip()
        try:
            text = cell.decode("ascii")
        except UnicodeDecodeError:
            return None
        if text and syn_start_time(text) is not None:
            return text
    return None


#: nexus 5 (Android) ``imuK.csv``: no CoreMotion attitude, gravity or user acceleration
ANDROID_IMU_COLUMNS = 10
ANDROID_TIME = 0  #: the useless constant (0 on padding rows)
ANDROID_ACCEL = slice(1, 4)  #: m/s^2, gravity included, specific force (+g up at rest)
ANDROID_GYRO = slice(4, 7)  #: rad/s, not bias-corrected
ANDROID_MAGNETIC = slice(7, 10)  #: uT, uncalibrated

VICON_COLUMNS = 9  #: ``viK.csv``
VICON_TIME = 0  #: the same constant as the IMU file's
VICON_FRAME = 1  #: Vicon frame counter
VICON_POSITION = slice(2, 5)  #: m, z is height
VICON_QUAT_XYZW = slice(5, 9)  #: rotation quaternion x, y, z, w

#: large scale ``tangoK.csv``: one row a grid point of the IMU's 100 Hz clock (row 0 at the
#: first IMU sample unless the file is shifted; see ``docs/oxiod.md``), poses of the Tango
#: device held beside the phone
TANGO_COLUMNS = 9
TANGO_TIME = 0  #: Tango-clock time of the held pose, 5 significant digits (checks only)
TANGO_CONST = 1  #: the useless constant
TANGO_POSITION = slice(2, 5)  #: m, z up
TANGO_QUAT_XYZW = slice(5, 9)  #: Tango body -> world, x, y, z, w (checked against the gyro)
#: a tracking drop-out: position exactly 0 and this quaternion (x, y, z, w)
TANGO_PLACEHOLDER_QUAT_XYZW = (-0.07974, -0.07974, 0.7026, 0.7026)


# --- multi users/userN/syn/Readme.txt ----------------------------------------------------------
_README_RANGE = re.compile(r"(\d+)\s*(?:-\s*(\d+))?\s*:\s*([A-Za-z ]+)")


def parse_readme(text: str) -> dict[int, str]:
    """``1-2: handheld`` / ``3-5: pocket`` (one a line as in the real files, LF or CRLF,
    trailing newline or not, or comma-separated) -> {1: handheld, 2: handheld, 3: pocket,
    ...}; words that name no attachment are ignored."""
    out: dict[int, str] = {}
    for a, b, what in _README_RANGE.findall(text):
        word = what.strip().lower()
        kind = next((k for k in names.ATTACHMENTS if k in word), None)
        if kind is None:
            continue
        for k in range(int(a), int(b or a) + 1):
            out[k] = kind
    return out


def readme_text(entries: list[tuple[int, str]]) -> str:
    """``[(1, handheld), (2, handheld), (3, pocket)]`` -> ``1-2: handheld, 3: pocket``."""
    runs: list[list[int | str]] = []
    for k, what in sorted(entries):
        if runs and runs[-1][2] == what and runs[-1][1] == k - 1:
            runs[-1][1] = k
        else:
            runs.append([k, k, what])
    parts = [f"{a}-{b}: {w}" if a != b else f"{a}: {w}" for a, b, w in runs]
    return ", ".join(parts) + "\n"


# --- per-scene Train.txt / Test.txt ------------------------------------------------------------
def parse_part_list(text: str) -> set[str]:
    """Entries of a ``Train.txt`` / ``Test.txt``: a file ``data2/imu6.csv`` or a folder
    ``data5`` relative to the scene folder, one a line (no ``syn/`` in them; the real files
    lack the trailing newline). Backslashes, ``./`` and trailing ``/`` are tolerated."""
    out = set()
    for line in re.split(r"\r\n|\r|\n", text):
        e = line.strip().replace("\\", "/").strip("/")
        e = e[2:] if e.startswith("./") else e
        if e:
            out.add(e)
    return out


def part_of(sub_dir: str, index: int, lists: dict[str, set[str]]) -> list[str]:
    """The parts (``train``, ``test``) whose list names sequence ``index`` of the leaf folder
    ``sub_dir`` (relative to the scene folder, e.g. ``data2``): by its file
    ``data2/imu6.csv`` or by a folder above it (``data2``)."""
    parts = [p for p in sub_dir.split("/") if p]
    file = "/".join([*parts, imu_name(index)])
    folders = {"/".join(parts[:i]) for i in range(1, len(parts) + 1)}
    return [part for part, entries in lists.items() if file in entries or folders & entries]
