"""OxIOD's on-disk format, defined once: folders, file names, columns, the per-scene lists
and the multi-users ``Readme.txt``. The reader (:mod:`riotlog.ingest.oxiod`) and the
synthetic writer (:mod:`riotlog.ingest.synth`) both take it from here; ``OXIOD.md`` of the
project has the facts behind it.
"""

from __future__ import annotations

import re

from riotlog.schemas import names

OXIOD_ROOT = "Oxford Inertial Odometry Dataset"  #: the published root (never depended on)
SYN_DIR = "syn"  #: IMU and ground truth resampled onto one 100 Hz clock
RAW_DIR = "raw"  #: not synchronised; not ingested
README_FILE = "Readme.txt"  #: multi users: which sequences were carried how
TRAIN_LIST = "Train.txt"  #: per scene: the official train part
TEST_LIST = "Test.txt"  #: per scene: the official test part

#: ``imuK.csv`` / ``viK.csv``: a sequence's pair of files in a ``syn/`` folder
PAIR = re.compile(r"^(imu|vi)(\d+)\.csv$")


def imu_name(k: int) -> str:
    return f"imu{k}.csv"


def vicon_name(k: int) -> str:
    return f"vi{k}.csv"


# --- columns (header-less CSV, one row a 10 ms sample) ---------------------------------------
IMU_COLUMNS = 16  #: iPhone ``imuK.csv``
IMU_TIME = 0  #: one constant a file in syn/
IMU_ATTITUDE = slice(1, 4)  #: CoreMotion roll, pitch, yaw, rad
IMU_ROTATION_RATE = slice(4, 7)  #: rad/s
IMU_GRAVITY = slice(7, 10)  #: G, iOS sign: about (0, 0, -1) with the screen up
IMU_USER_ACCEL = slice(10, 13)  #: G, gravity removed
IMU_MAGNETIC = slice(13, 16)  #: uT

VICON_COLUMNS = 9  #: ``viK.csv``
VICON_TIME = 0  #: the same constant as the IMU file's
VICON_FRAME = 1  #: Vicon frame counter
VICON_POSITION = slice(2, 5)  #: m, z is height
VICON_QUAT_XYZW = slice(5, 9)  #: rotation quaternion x, y, z, w


# --- multi users/userN/syn/Readme.txt ----------------------------------------------------------
_README_RANGE = re.compile(r"(\d+)\s*(?:-\s*(\d+))?\s*:\s*([A-Za-z ]+)")


def parse_readme(text: str) -> dict[int, str]:
    """``1-2: handheld`` / ``3-5: pocket`` (one a line, or comma-separated) -> {1: handheld,
    2: handheld, 3: pocket, ...}; words that name no attachment are ignored."""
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
