"""Synthetic nexus 5 and large-scale sequences, with the quirks of the real files.

``multi devices/nexus 5/syn/``: the 10-column Android ``imuK.csv`` (time constant,
accelerometer as specific force with gravity, gyro, magnetometer) beside the usual
``viK.csv``; the gyro and magnetometer read 0 in the first 11 rows, and pairs of padding
rows with time 0 copy the row after them.

``large scale/floor1/syn/``: an iPhone ``imuK.csv`` whose column 0 is the precise unix
time (two decimals) with dropped samples (20 ms steps) and a few rows swapped (out of
order by 10 ms), and a ``tangoK.csv`` with one row a grid point of the IMU clock (so it
has more rows than the IMU file, minus the last grid point), a coarse time column (whole
seconds: 5 significant digits of a time of day), stale rows (repeats of the row before),
one run of placeholder rows (position 0, the fixed quaternion) and the Tango held upright,
:data:`TANGO_TURN_DEG` off the phone's heading, so that only its yaw rate is shared with the
phone. Every :data:`LOOSE_EVERY`-th one (``tango3.csv``, ``tango6.csv``, ...) is held
loosely: its heading also swings slowly against the phone's (:data:`LOOSE_SWING_DEG`), so
that the turn-band fit is weak but coherent (``docs/oxiod.md``), as a published file's may be.

The motion is :mod:`riotlog.ingest.synth`'s. Files are formatted row by row (these are
small test and demo corpora, not benchmarks).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from riotlog import geometry
from riotlog.ingest import format as fmt
from riotlog.ingest import synth_motion as sm
from riotlog.schemas import names
from riotlog.schemas.names import G

NEXUS_ZERO_ROWS = 11  #: leading rows whose gyro and magnetometer read 0
NEXUS_TIME = "1.5145e+11"
LARGE_SCALE_UNIX0 = 1504279978.91  #: the first IMU time, unix s
TANGO_CLOCK0 = 59601.0  #: Tango-clock time of row 0 (s): printed to whole seconds
TANGO_OFFSET_M = np.array([0.3, -0.2, 0.5])  #: the Tango beside the phone
#: the Tango's heading minus the phone's, degrees (the real files: 9-19° on 9 of 10,
#: ``carried_turn_deg``): it is not held as the Vicon marker is mounted (172°)
TANGO_TURN_DEG = 15.0
LOOSE_EVERY = 3  #: large-scale sequence k is held loosely where k is a multiple of this
#: rms swing of a loosely held Tango's heading against the phone's, degrees, in periods of
#: about LOOSE_SWING_S or longer: a turn-band correlation of 0.44-0.87 on 1.5-minute
#: sequences of seeds 0-7 (measured), while 83-100% of their 20 s windows still find the lag
LOOSE_SWING_DEG = 100.0
LOOSE_SWING_S = 15.0


def _fmt(x: float) -> str:
    return f"{x:.5g}"


def _csv(path: Path, rows: list[list[str]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("".join(",".join(r) + "\n" for r in rows))
    tmp.replace(path)


def _vicon_rows(time_text: str, frames: np.ndarray, vicon: np.ndarray) -> list[list[str]]:
    return [[time_text, str(int(frames[i])), *(_fmt(v) for v in vicon[:, i])]
            for i in range(vicon.shape[1])]


def write_nexus5(tables, rng: np.random.Generator, imu_path: Path, vi_path: Path) -> None:
    """``tables`` is :class:`riotlog.ingest.synth._Tables` of one simulated sequence."""
    imu = tables.imu
    n = imu.shape[1]
    accel = -(imu[6:9] + imu[9:12]) * G  # specific force, +g up at rest
    values = np.concatenate([accel, imu[3:6], imu[12:15]], axis=0)  # (9, n)
    values[3:9, :min(NEXUS_ZERO_ROWS, n)] = 0.0
    time = [NEXUS_TIME] * n
    for p in rng.choice(np.arange(NEXUS_ZERO_ROWS + 3, n - 1), size=min(8, n // 200),
                        replace=False):
        for q in (p - 2, p - 1):  # padding: time 0, a copy of the row after
            values[:, q] = values[:, p]
            time[q] = "0"
    rows = [[time[i], *(_fmt(v) for v in values[:, i])] for i in range(n)]
    _csv(imu_path, rows)
    _csv(vi_path, _vicon_rows(NEXUS_TIME, tables.frames, tables.vicon))


def _swing(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n,) a loosely held Tango's heading against the phone's, rad: smooth noise of
    LOOSE_SWING_DEG rms, nothing faster than about 1 / LOOSE_SWING_S."""
    x = geometry.lowpass(rng.normal(size=n), 1.0 / LOOSE_SWING_S, names.SYN_RATE_HZ)
    return np.radians(LOOSE_SWING_DEG) * (x - x.mean()) / max(float(x.std()), 1e-12)


def write_large_scale(tables, rng: np.random.Generator, imu_path: Path,
                      tango_path: Path, loose: bool = False) -> int:
    """Write the pair; returns the number of IMU rows. ``loose``: the Tango held loosely
    (:func:`_swing`)."""
    imu, vicon = tables.imu, tables.vicon
    n_grid = imu.shape[1]
    drops = np.sort(rng.choice(np.arange(200, n_grid - 200), size=max(2, n_grid // 1000),
                               replace=False))
    keep = np.setdiff1d(np.arange(n_grid), drops)  # IMU rows: grid points not dropped
    order = keep.copy()
    for s in rng.choice(np.arange(300, order.size - 300), size=3, replace=False):
        order[s], order[s + 1] = order[s + 1], order[s]  # stored out of order by 10 ms
    t_cs = round(LARGE_SCALE_UNIX0 * 100) + order  # centiseconds
    _csv(imu_path, [[f"{t // 100}.{t % 100:02d}", *(_fmt(v) for v in imu[:, k])]
                    for t, k in zip(t_cs, order)])
    # the Tango: one row a grid point but the last, held upright beside the phone
    n_tango = n_grid - 1
    q_marker = np.vstack([vicon[6], vicon[3:6]])[:, :n_tango]  # (4, n) w, x, y, z
    q_phone = sm.qmul(q_marker, sm.qaxis(2, -np.radians(names.PHONE_TO_MARKER_YAW_DEG)))
    turn = np.radians(TANGO_TURN_DEG) + (_swing(rng, n_tango) if loose else 0.0)
    q = sm.qmul(sm.qmul(sm.qaxis(2, turn), q_phone), sm.qaxis(0, np.radians(80.0)))
    pos = vicon[0:3, :n_tango] + TANGO_OFFSET_M[:, None]
    t = TANGO_CLOCK0 + np.arange(n_tango) * 0.01
    stale = rng.random(n_tango) < 0.06
    stale[0] = False
    holes = np.zeros(n_tango, dtype=bool)
    a = int(rng.integers(n_tango // 3, n_tango // 2))
    holes[a:a + 50] = True  # a tracking drop-out of 0.5 s
    rows = []
    for j in range(n_tango):
        if holes[j]:
            rows.append([_fmt(t[a - 1]), "1.5043e+11", "0", "0", "0",
                         *(_fmt(v) for v in fmt.TANGO_PLACEHOLDER_QUAT_XYZW)])
        elif stale[j] and not holes[j - 1]:
            rows.append(list(rows[-1]))
        else:
            rows.append([_fmt(t[j]), "1.5043e+11", *(_fmt(v) for v in pos[:, j]),
                         *(_fmt(v) for v in q[1:, j]), _fmt(q[0, j])])
    _csv(tango_path, rows)
    return keep.size
