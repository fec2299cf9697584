"""Synthetic OxIOD: a dataset tree in OxIOD's exact on-disk format, from a simulated walk.

``synthesize(out)`` writes ``out/Oxford Inertial Odometry Dataset/<scene>/<folder>/syn/``
pairs ``imuK.csv`` (16 columns) + ``viK.csv`` (9 columns), header-less, one row per 10 ms,
plus the stray files real trees have (per-scene ``Train.txt`` / ``Test.txt``, the
``multi users`` ``Readme.txt`` that says which sequence was carried how). Numbers are
written as OxIOD's publisher wrote them: about five significant digits (``%.5g`` of values
rounded to 1e-6 for the IMU, 1e-8 for Vicon), a time column that is one constant in
scientific notation, and in trolley files the spreadsheet style of the real ones
(``1.50E+11``, ``-4.70E-05``). The quirks of the real files are put in on purpose, in
counts within the ranges seen in real files (see :func:`quirk_ranges`): duplicated IMU
rows, repeated Vicon positions, single-frame Vicon outliers and quaternion sign flips.

The numbers are spelled by :mod:`riotlog.ingest.csvnum`, the physics is in
:mod:`riotlog.ingest.synth_motion`; this module turns them into files. The same ``seed``
always gives byte-identical files. Everything is vectorised (no Python per row or per
number): some 350k rows a second on one core, writing included.
"""

from __future__ import annotations

import math
import os
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riotlog.atomic import temp_path, write_bytes
from riotlog.errors import RiotlogError
from riotlog.ingest import csvnum
from riotlog.ingest import format as fmt
from riotlog.ingest import synth_motion as sm
from riotlog.schemas.names import (DEFAULT_DEVICE, DEFAULT_USER, G, SCENES, SYN_RATE_HZ,
                                   VICON_JUMP_M)

HANDHELD, POCKET, HANDBAG, TROLLEY = sm.HANDHELD, sm.POCKET, sm.HANDBAG, sm.TROLLEY
WALKING, SLOW_WALKING, RUNNING = sm.WALKING, sm.SLOW_WALKING, sm.RUNNING
*_, MULTI_DEVICES, MULTI_USERS, _LARGE_SCALE = SCENES  # synthesize writes no Tango scene

OXIOD_ROOT, SYN_DIR, README_FILE = fmt.OXIOD_ROOT, fmt.SYN_DIR, fmt.README_FILE
TRAIN_LIST, TEST_LIST = fmt.TRAIN_LIST, fmt.TEST_LIST
IMU_COLUMNS, VICON_COLUMNS = fmt.IMU_COLUMNS, fmt.VICON_COLUMNS
imu_name, vicon_name = fmt.imu_name, fmt.vicon_name
MIN_ROWS = 5 * SYN_RATE_HZ  #: shortest sequence synthesize writes: 5 s
#: shortest sequence with large-scale files: 10 s (their dropped and shuffled IMU rows are
#: drawn at least 3 s from either end, synth_variants.write_large_scale)
MIN_ROWS_LARGE_SCALE = 10 * SYN_RATE_HZ
#: Longest: 10 h. A sequence's tables are held in memory (about 300 bytes a row) and its
#: Vicon frame counter must stay below 10^7.
MAX_ROWS = 10 * 3600 * SYN_RATE_HZ


@dataclass(frozen=True)
class SynthSequence:
    """One sequence ``synthesize`` wrote."""

    folder: str  #: leaf folder relative to the dataset root, e.g. "multi users/user2"
    index: int  #: K of imuK.csv / viK.csv
    attachment: str
    activity: str
    user: str
    device: str
    n_rows: int  #: rows in each of the two files (100 Hz)
    imu_path: Path
    vi_path: Path
    path_length_m: float  #: distance the phone travelled in the ground truth, m
    #: the mount family of a pocket or bag phone (synth_motion.Mount.name), else None
    mount: str | None = None


# --- what goes where -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Scene:
    folder: str  #: leaf folder relative to the dataset root
    activity: str
    attachment: str | None  #: None: per sequence, as the folder's Readme.txt says
    user: str = DEFAULT_USER
    device: str = DEFAULT_DEVICE


#: Sequence i goes to scene i mod 8, so the first four cover every attachment. (The
#: first six scene folders are named as the attachment or activity they hold.)
#: ``synthesize(scenes=...)`` cycles through others of these, named by folder.
_SCENES = (
    *(_Scene(f"{a}/data1", WALKING, a) for a in (HANDHELD, POCKET, HANDBAG, TROLLEY)),
    _Scene(f"{SLOW_WALKING}/data1", SLOW_WALKING, HANDHELD),
    _Scene(f"{RUNNING}/data1", RUNNING, HANDHELD),
    _Scene(f"{MULTI_USERS}/user2", WALKING, None, user="user2"),
    _Scene(f"{MULTI_DEVICES}/iPhone 6", WALKING, HANDHELD, device="iPhone 6"),
)
#: The multi users subject carries sequences 1-2 in the hand, 3-4 in a pocket, 5-6 in a
#: bag, then again from the hand.
_USER_ATTACHMENTS = (HANDHELD, HANDHELD, POCKET, POCKET, HANDBAG, HANDBAG)


@dataclass(frozen=True)
class _Job:
    number: int  #: position in the dataset, 0-based; picks the random stream
    scene: _Scene
    index: int  #: K
    attachment: str
    mount: sm.Mount | None = None  #: pocket and bag: the mount family

    @property
    def syn(self) -> Path:
        return Path(OXIOD_ROOT, self.scene.folder, SYN_DIR)


SCENE_FOLDERS = tuple(scene.folder for scene in _SCENES)  #: in synthesize's default order


def _mount_orders(seed: int) -> dict[str, np.ndarray]:
    """Per upright placement, the order (a permutation of synth_motion.MOUNTS' indices) in
    which its sequences take the mount families: drawn from the seed, so that two seeds
    carry the same sequence differently, and cycled, so that every family comes round."""
    return {a: np.random.default_rng([seed, 0x3017, zlib.crc32(a.encode())])
            .permutation(len(sm.MOUNTS)) for a in sm.UPRIGHT}


def _jobs(sequences: int, seed: int, scenes: tuple[_Scene, ...] = _SCENES) -> list[_Job]:
    jobs: list[_Job] = []
    count: dict[str, int] = {}
    carried: dict[str, int] = {}
    orders = _mount_orders(seed)
    for number in range(sequences):
        scene = scenes[number % len(scenes)]
        k = count[scene.folder] = count.get(scene.folder, 0) + 1
        attachment = scene.attachment or _USER_ATTACHMENTS[(k - 1) % len(_USER_ATTACHMENTS)]
        mount = None
        if attachment in orders:  # the placement's j-th sequence takes its order's j-th family
            j = carried[attachment] = carried.get(attachment, -1) + 1
            mount = sm.MOUNTS[int(orders[attachment][j % len(sm.MOUNTS)])]
        jobs.append(_Job(number, scene, k, attachment, mount))
    return jobs


def _scenes(folders: Sequence[str] | None) -> tuple[_Scene, ...]:
    if folders is None:
        return _SCENES
    known = {scene.folder: scene for scene in _SCENES}
    if isinstance(folders, str) or not folders or any(f not in known for f in folders):
        raise RiotlogError(f"scenes={folders!r}: expected a list of scene folders out of "
                           f"{', '.join(SCENE_FOLDERS)}")
    return tuple(known[f] for f in folders)


def _stray_files(jobs: list[_Job]) -> dict[Path, str]:
    """Train.txt / Test.txt per scene (every third sequence is a test one) and the multi
    users Readme.txt, as paths relative to ``out`` and their text."""
    files: dict[Path, list[str]] = {}
    readmes: dict[Path, list[tuple[int, str]]] = {}
    for job in jobs:
        scene, sub = job.scene.folder.split("/", 1)
        listing = TEST_LIST if job.index % 3 == 0 else TRAIN_LIST
        files.setdefault(Path(OXIOD_ROOT, scene, TRAIN_LIST), [])
        files.setdefault(Path(OXIOD_ROOT, scene, TEST_LIST), [])
        # as in the real lists: the file from the scene folder on, no syn/ (format.parse_part_list)
        files[Path(OXIOD_ROOT, scene, listing)].append(f"{sub}/{imu_name(job.index)}")
        if job.scene.attachment is None:
            readmes.setdefault(job.syn / README_FILE, []).append((job.index, job.attachment))
    text = {path: "".join(f"{line}\n" for line in lines) for path, lines in files.items()}
    text.update({path: fmt.readme_text(entries) for path, entries in readmes.items()})
    return text


# --- quirks ------------------------------------------------------------------------------------
#: Real syn/ files are about 3 minutes long; quirk counts given "per real file" that scale
#: with length are scaled from this many rows.
REF_ROWS = 18_000
_IMU_DUPLICATES = (11, 30)  #: per file
_VICON_REPEATS = (25, 194)  #: per REF_ROWS rows
_VICON_OUTLIERS = (0, 5)  #: single-frame outliers per file; each makes 2 jumps > VICON_JUMP_M
_QUAT_FLIPS = (9, 297)  #: per file


def quirk_ranges(n_rows: int) -> dict[str, tuple[int, int]]:
    """The inclusive range each quirk's count is drawn from for a file of ``n_rows``:
    ``imu_duplicates`` (rows equal to the previous one in columns 1-15),
    ``vicon_repeats`` (positions equal to the previous row's), ``vicon_jumps`` (steps
    between consecutive rows longer than VICON_JUMP_M) and ``quat_flips`` (consecutive
    quaternions with a negative dot product). Short files get proportionally fewer."""

    def capped(lo: int, hi: int, cap: int) -> tuple[int, int]:
        return min(lo, cap), min(hi, cap)

    repeats = [round(count * n_rows / REF_ROWS) for count in _VICON_REPEATS]
    return {
        "imu_duplicates": capped(*_IMU_DUPLICATES, n_rows // 50),
        "vicon_repeats": capped(max(1, repeats[0]), max(1, repeats[1]), n_rows // 20),
        "vicon_jumps": capped(2 * _VICON_OUTLIERS[0], 2 * _VICON_OUTLIERS[1], 2 * (n_rows // 500)),
        "quat_flips": capped(*_QUAT_FLIPS, n_rows // 20),
    }


def _pick(rng: np.random.Generator, candidates: np.ndarray, count: int) -> np.ndarray:
    """``count`` of the sorted ``candidates`` at random, no two neighbours in the list."""
    count = min(count, (candidates.size + 1) // 2)
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    slots = rng.choice(candidates.size - (count - 1), size=count, replace=False)
    return candidates[np.sort(slots) + np.arange(count)]


def _add_vicon_quirks(rng: np.random.Generator, vi: np.ndarray) -> None:
    """In place on the (7, n) Vicon table x y z qx qy qz qw: sign flips, then outliers,
    then repeats, placed so that none undoes another and each count is exact."""
    n = vi.shape[1]
    ranges = quirk_ranges(n)
    lo, hi = ranges["quat_flips"]
    flips = _pick(rng, np.arange(1, n), int(rng.integers(lo, hi + 1)))
    sign = np.ones(n)
    sign[flips] = -1.0
    vi[3:] *= np.cumprod(sign) * (1.0 if rng.random() < 0.5 else -1.0)

    jumps = ranges["vicon_jumps"]
    outliers = _pick(rng, np.arange(2, n - 2), int(rng.integers(jumps[0] // 2, jumps[1] // 2 + 1)))
    for k in outliers:
        if rng.random() < 0.5:  # the marker is lost and the height drops for one frame
            vi[2, k] = rng.uniform(0.12, 0.3)
        else:
            angle, dist = rng.uniform(0.0, 2 * np.pi), rng.uniform(1.5, 5.0) * VICON_JUMP_M
            vi[0, k] += dist * np.cos(angle)
            vi[1, k] += dist * np.sin(angle)

    allowed = np.ones(n, dtype=bool)
    allowed[0] = False
    allowed[outliers] = False
    allowed[np.minimum(outliers + 1, n - 1)] = False  # a repeat there would copy the outlier
    lo, hi = ranges["vicon_repeats"]
    repeats = _pick(rng, np.flatnonzero(allowed), int(rng.integers(lo, hi + 1)))
    vi[:, repeats] = vi[:, repeats - 1]


def _add_imu_duplicates(rng: np.random.Generator, imu: np.ndarray) -> None:
    """In place on the (15, n) IMU table: rows equal to the previous one."""
    lo, hi = quirk_ranges(imu.shape[1])["imu_duplicates"]
    rows = _pick(rng, np.arange(1, imu.shape[1]), int(rng.integers(lo, hi + 1)))
    imu[:, rows] = imu[:, rows - 1]


# --- one sequence --------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Tables:
    """A sequence's two files as numbers, before formatting."""

    imu: np.ndarray  #: (15, n) columns 1-15 of imuK.csv, one row a column
    vicon: np.ndarray  #: (7, n) columns 2-8 of viK.csv
    frames: np.ndarray  #: (n,) int64, column 1 of viK.csv
    time_text: str  #: column 0 of both files
    excel: bool  #: the spreadsheet number style
    path_length_m: float


def _device_errors(seed: int, device: str) -> sm.SensorErrors:
    """A device's sensor biases: the same for every sequence of that device and seed."""
    return sm.SensorErrors.draw(np.random.default_rng([seed, 0x5EED, zlib.crc32(device.encode())]))


def _phone_to_marker(rng: np.random.Generator) -> np.ndarray:
    """The body -> Vicon marker rotation (4,): about 172° about z plus about 3° of tilt."""
    tilt_axis = rng.uniform(0.0, 2 * np.pi)
    tilt = np.radians(rng.uniform(2.0, 4.0))
    q_tilt = np.array([np.cos(tilt / 2), np.sin(tilt / 2) * np.cos(tilt_axis),
                       np.sin(tilt / 2) * np.sin(tilt_axis), 0.0])
    return sm.qmul(sm.qaxis(2, np.radians(rng.uniform(166.0, 178.0))), q_tilt)


def _sequence_tables(seed: int, job_number: int, attachment: str, activity: str, device: str,
                     n_rows: int, excel: bool, mount: sm.Mount | None = None) -> _Tables:
    """Everything one sequence's two files hold, with every quirk in place, simulated
    SIM_CHUNK rows at a time."""
    rng = np.random.default_rng([seed, job_number])
    model = sm.MotionModel.draw(rng, attachment, activity, n_rows, mount)
    sensors = sm.ImuModel.draw(rng, _device_errors(seed, device), attachment, model.heading0)
    q_phone_to_marker = _phone_to_marker(rng)
    imu_table = np.empty((IMU_COLUMNS - 1, n_rows))
    vi_table = np.empty((VICON_COLUMNS - 2, n_rows))
    path_length, last = 0.0, None
    for a in range(0, n_rows, sm.SIM_CHUNK):
        b = min(n_rows, a + sm.SIM_CHUNK)
        motion = model.chunk(a, b)
        _imu_columns(imu_table[:, a:b], sensors.readings(rng, motion, a), excel)
        _vicon_columns(vi_table[:, a:b], rng, motion, q_phone_to_marker)
        track = motion.position if last is None else np.concatenate([last, motion.position], axis=1)
        steps = np.diff(track, axis=1)
        path_length += float(np.sqrt((steps * steps).sum(axis=0)).sum())
        last = motion.position[:, -1:]
    _add_imu_duplicates(rng, imu_table)
    _add_vicon_quirks(rng, vi_table)
    high = job_number % 2 == 1  # odd sequences count frames above 100000
    first = int(rng.integers(100_000, 400_000) if high else rng.integers(10_000, 90_000))
    stamp = rng.uniform(1.492e11, 1.508e11)
    return _Tables(imu_table, vi_table, first + np.arange(n_rows, dtype=np.int64),
                   f"{stamp:.2E}" if excel else f"{stamp:.5g}", excel, path_length)


def _imu_columns(out: np.ndarray, imu: sm.Imu, excel: bool) -> None:
    """Columns 1-15 of imuK.csv into ``out`` (15, n): CoreMotion's attitude as written, the
    gravity it implies (G), the rest of the specific force as user acceleration (G), the
    gyro (rad/s) and the magnetometer (µT)."""
    euler = csvnum.rounded(imu.euler, csvnum.IMU_DECIMALS, excel)  # gravity: as the text says
    gravity = sm.gravity_from_euler(euler[0], euler[1])
    out[0:3] = euler
    out[3:6] = imu.rate
    out[6:9] = gravity
    np.divide(imu.force, -G, out=out[9:12])
    out[9:12] -= gravity
    out[12:15] = imu.mag


def _vicon_columns(out: np.ndarray, rng: np.random.Generator, motion: sm.Motion,
                   q_phone_to_marker: np.ndarray) -> None:
    """Columns 2-8 of viK.csv into ``out`` (7, n): the marker's position (m) and
    quaternion x, y, z, w, with Vicon's jitter (0.2 mm, about 0.03° an axis)."""
    q = sm.qmul(motion.attitude, q_phone_to_marker)
    q += sm.normal(rng, q.shape) * 0.00025
    q /= np.sqrt((q * q).sum(axis=0))
    out[0:3] = motion.position
    out[0:3] += sm.normal(rng, (3, motion.n)) * 0.0002
    out[3:6] = q[1:]
    out[6] = q[0]


_CHUNK = 4096  #: rows formatted at a time (small enough to stay in cache)


def _write_atomic(path: Path, blocks: Iterator[bytes]) -> None:
    """Write ``blocks`` to a temporary file beside ``path`` and rename it into place. No
    fsync (unlike riotlog.atomic): a synthetic tree is regenerated, not recovered, and
    syncing hundreds of MB would cost more than making them."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        with open(tmp, "wb") as f:
            for block in blocks:
                f.write(block)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _write_tables(tables: _Tables, imu_path: Path, vi_path: Path) -> None:
    stamp = csvnum.text_cell(tables.time_text)
    rows = range(0, tables.frames.size, _CHUNK)
    excel = tables.excel
    _write_atomic(imu_path, (csvnum.lines([stamp], tables.imu[:, a:a + _CHUNK],
                                          csvnum.IMU_DECIMALS, excel) for a in rows))
    counters = (csvnum.counter_cells(tables.frames[a:a + _CHUNK], not excel) for a in rows)
    _write_atomic(vi_path, (csvnum.lines([stamp, frames], tables.vicon[:, a:a + _CHUNK],
                                         csvnum.VICON_DECIMALS, excel)
                            for a, frames in zip(rows, counters)))


# --- the dataset -------------------------------------------------------------------------------
def _check_arguments(out: Path, seed: int, sequences: int, minutes: float) -> int:
    """The row count per sequence, or a RiotlogError naming the bad argument."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise RiotlogError(f"seed={seed!r}: expected an integer >= 0")
    if not isinstance(sequences, int) or isinstance(sequences, bool) or sequences < 1:
        raise RiotlogError(f"sequences={sequences!r}: expected an integer >= 1")
    if (not isinstance(minutes, (int, float)) or isinstance(minutes, bool)
            or not math.isfinite(minutes) or minutes <= 0):
        raise RiotlogError(f"minutes={minutes!r}: expected a number of minutes > 0")
    n_rows = round(minutes * 60 * SYN_RATE_HZ)
    if n_rows < MIN_ROWS:
        shortest = MIN_ROWS / SYN_RATE_HZ
        raise RiotlogError(f"minutes={minutes!r}: expected at least {shortest / 60:.3g} minutes "
                           f"({shortest:.0f} s) per sequence")
    if n_rows > MAX_ROWS:
        raise RiotlogError(f"minutes={minutes!r}: expected at most {MAX_ROWS // SYN_RATE_HZ // 60} "
                           "minutes per sequence (use more sequences instead)")
    if out.exists() and not out.is_dir():
        raise RiotlogError(f"{out} exists and is not a folder: expected a folder to write into")
    return n_rows


NEXUS5_FOLDER = f"{MULTI_DEVICES}/nexus 5"
LARGE_SCALE_FOLDER = f"{_LARGE_SCALE}/floor1"


def synthesize(out: Path, *, seed: int = 0, sequences: int = 4, minutes: float = 1.0,
               nexus5: int = 0, large_scale: int = 0, scenes: Sequence[str] | None = None,
               progress: Callable[[int, int], None] | None = None) -> list[SynthSequence]:
    """Write ``sequences`` synthetic sequences of ``minutes`` each (100 Hz rows) under
    ``out`` in OxIOD's on-disk format; call ``progress(done, total)`` after each.

    Sequence i goes to the i-th scene of handheld, pocket, handbag, trolley, slow walking,
    running, multi users/user2 and multi devices/iPhone 6, cyclically (``scenes``: through
    these folders instead, :data:`SCENE_FOLDERS`' names, repeats allowed). A placement's
    pocket or bag sequences take the mount families (``synth_motion.MOUNTS``) in turn, in an
    order drawn from ``seed``; ``SynthSequence.mount`` says which. ``out`` may exist and
    hold other things, but no file synthesize would write may exist already: it refuses
    before writing anything. Every file is written atomically.

    Then ``nexus5`` sequences in ``multi devices/nexus 5`` and ``large_scale`` in ``large
    scale/floor1``, with the quirks of those files (:mod:`riotlog.ingest.synth_variants`).
    """
    out = Path(out)
    n_rows = _check_arguments(out, seed, sequences, minutes)
    for name, count in (("nexus5", nexus5), ("large_scale", large_scale)):
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise RiotlogError(f"{name}={count!r}: expected an integer >= 0")
    if large_scale and n_rows < MIN_ROWS_LARGE_SCALE:
        raise RiotlogError(f"minutes={minutes!r}: expected at least "
                           f"{MIN_ROWS_LARGE_SCALE / SYN_RATE_HZ / 60:.3g} minutes "
                           f"({MIN_ROWS_LARGE_SCALE / SYN_RATE_HZ:.0f} s) per sequence with "
                           f"large_scale={large_scale}")
    jobs = _jobs(sequences, seed, _scenes(scenes))
    strays = _stray_files(jobs)
    extra = [(NEXUS5_FOLDER, k, fmt.vicon_name(k)) for k in range(1, nexus5 + 1)]
    extra += [(LARGE_SCALE_FOLDER, k, fmt.tango_name(k)) for k in range(1, large_scale + 1)]
    targets = [out / j.syn / name for j in jobs
               for name in (imu_name(j.index), vicon_name(j.index))]
    targets += [out / OXIOD_ROOT / folder / SYN_DIR / name for folder, k, gt in extra
                for name in (imu_name(k), gt)]
    for path in [*targets, *(out / p for p in strays)]:
        if path.exists():
            raise RiotlogError(f"{path} exists already, not overwriting")
    written: list[SynthSequence] = []
    for job in jobs:
        tables = _sequence_tables(seed, job.number, job.attachment, job.scene.activity,
                                 job.scene.device, n_rows, job.attachment == TROLLEY, job.mount)
        imu_path = out / job.syn / imu_name(job.index)
        vi_path = out / job.syn / vicon_name(job.index)
        _write_tables(tables, imu_path, vi_path)
        scene = job.scene
        written.append(SynthSequence(scene.folder, job.index, job.attachment, scene.activity,
                                     scene.user, scene.device, n_rows, imu_path, vi_path,
                                     tables.path_length_m,
                                     job.mount.name if job.mount is not None else None))
        if progress is not None:
            progress(len(written), len(jobs) + len(extra))
    for number, (folder, k, gt) in enumerate(extra, start=sequences):
        from riotlog.ingest import synth_variants as sv

        device = "nexus 5" if folder == NEXUS5_FOLDER else DEFAULT_DEVICE
        tables = _sequence_tables(seed, number, HANDHELD, WALKING, device, n_rows, False)
        syn = out / OXIOD_ROOT / folder / SYN_DIR
        rng = np.random.default_rng([seed, number, 0x9])
        if folder == NEXUS5_FOLDER:
            sv.write_nexus5(tables, rng, syn / imu_name(k), syn / gt)
            rows = n_rows
        else:
            rows = sv.write_large_scale(tables, rng, syn / imu_name(k), syn / gt,
                                        loose=k % sv.LOOSE_EVERY == 0)
        written.append(SynthSequence(folder, k, HANDHELD, WALKING, DEFAULT_USER, device, rows,
                                     syn / imu_name(k), syn / gt, tables.path_length_m))
        if progress is not None:
            progress(len(written), len(jobs) + len(extra))
    for path, text in strays.items():
        write_bytes(out / path, text.encode())
    return written
