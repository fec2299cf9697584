"""riotlog.ingest.synth: OxIOD's on-disk format, its quirks, and physics the IMU obeys."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from riotlog import geometry
from riotlog.errors import RiotlogError
from riotlog.ingest import synth
from riotlog.ingest import synth_motion as sm
from riotlog.ingest.synth import SynthSequence, synthesize
from riotlog.schemas.names import (ACTIVITIES, ATTACHMENTS, DEFAULT_DEVICE, DEFAULT_USER, G,
                                   GT_VICON, SYN_RATE_HZ, VICON_JUMP_M)

HANDHELD, POCKET, HANDBAG, TROLLEY = ATTACHMENTS
WALKING, SLOW_WALKING, RUNNING = ACTIVITIES
MINUTES = 1.5
N_ROWS = round(MINUTES * 60 * SYN_RATE_HZ)


# --- helpers ------------------------------------------------------------------------------------
def read_cells(path: Path) -> list[list[str]]:
    text = path.read_text()
    assert text.endswith("\n"), f"{path} does not end with a newline"
    return [line.split(",") for line in text[:-1].split("\n")]


def read_numbers(path: Path, columns: int) -> np.ndarray:
    text = path.read_text()
    values = np.array(text.replace("\n", ",").split(",")[:-1], dtype=np.float64)
    return values.reshape(-1, columns)


def coremotion_rotation(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Rx(pitch) Ry(roll), (n, 3, 3), as OXIOD.md says CoreMotion's is."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.stack([
        np.stack([cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr], -1),
        np.stack([sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr], -1),
        np.stack([-cp * sr, sp, cp * cr], -1),
    ], -2)


def wxyz(vicon: np.ndarray) -> np.ndarray:
    """The stored x, y, z, w quaternions of Vicon rows as (n, 4) w, x, y, z, sign-continuous."""
    q = vicon[:, [8, 5, 6, 7]].copy()
    flip = np.r_[1.0, np.where((q[1:] * q[:-1]).sum(axis=1) < 0, -1.0, 1.0)]
    return q * np.cumprod(flip)[:, None]


def quat_rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def outlier_rows(vicon: np.ndarray) -> np.ndarray:
    """Rows more than VICON_JUMP_M from both neighbours: OxIOD's single-frame jumps."""
    step = np.linalg.norm(np.diff(vicon[:, 2:5], axis=0), axis=1) > VICON_JUMP_M
    rows = np.zeros(len(vicon), dtype=bool)
    rows[1:-1] = step[:-1] & step[1:]
    return rows


def by(sequences: list[SynthSequence], attachment: str, activity: str = WALKING) -> SynthSequence:
    return next(s for s in sequences if s.attachment == attachment and s.activity == activity)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[SynthSequence]]:
    """One sequence of every scene, 1.5 minutes each."""
    out = tmp_path_factory.mktemp("synth")
    return out, synthesize(out, seed=7, sequences=8, minutes=MINUTES)


@pytest.fixture(scope="module")
def pairs(dataset) -> list[tuple[SynthSequence, np.ndarray, np.ndarray]]:
    """Each sequence with its IMU (n, 16) and Vicon (n, 9) rows as numbers."""
    return [(s, read_numbers(s.imu_path, synth.IMU_COLUMNS),
             read_numbers(s.vi_path, synth.VICON_COLUMNS)) for s in dataset[1]]


# --- the tree -------------------------------------------------------------------------------------
def test_tree_has_oxiod_layout_and_reports_what_it_wrote(dataset) -> None:
    out, sequences = dataset
    root = out / synth.OXIOD_ROOT
    assert [s.folder for s in sequences] == [
        "handheld/data1", "pocket/data1", "handbag/data1", "trolley/data1", "slow walking/data1",
        "running/data1", "multi users/user2", "multi devices/iPhone 6"]
    assert {s.attachment for s in sequences} == set(ATTACHMENTS)
    assert {s.activity for s in sequences} == set(ACTIVITIES)
    for s in sequences:
        assert s.imu_path == root / s.folder / "syn" / f"imu{s.index}.csv"
        assert s.vi_path == root / s.folder / "syn" / f"vi{s.index}.csv"
        assert s.imu_path.is_file() and s.vi_path.is_file() and s.n_rows == N_ROWS
        assert s.user == ("user2" if s.folder.startswith("multi users") else DEFAULT_USER)
        assert s.device == ("iPhone 6" if s.folder.startswith("multi devices") else DEFAULT_DEVICE)
        assert 20.0 < s.path_length_m < 300.0
    assert (root / "slow walking" / "Train.txt").read_text() == "data1/imu1.csv\n"  # as the real lists: no syn/
    assert (root / "multi users" / "user2" / "syn" / "Readme.txt").read_text() == "1: handheld\n"


def test_readme_and_lists_follow_the_sequences(tmp_path: Path) -> None:
    sequences = synthesize(tmp_path, seed=1, sequences=8 * 5, minutes=0.1)
    users = [s for s in sequences if s.folder == "multi users/user2"]
    assert [s.attachment for s in users] == [HANDHELD, HANDHELD, POCKET, POCKET, HANDBAG]
    root = tmp_path / synth.OXIOD_ROOT
    readme = (root / "multi users" / "user2" / "syn" / "Readme.txt").read_text()
    assert readme == "1-2: handheld, 3-4: pocket, 5: handbag\n"
    assert (root / "handheld" / "Test.txt").read_text() == "data1/imu3.csv\n"  # no syn/
    assert (root / "handheld" / "Train.txt").read_text().splitlines() == [
        f"data1/imu{k}.csv" for k in (1, 2, 4, 5)]


def test_the_oxiod_reader_finds_what_synthesize_wrote(dataset) -> None:
    from riotlog.ingest import oxiod
    out, sequences = dataset
    found = {(s.rel_dir, s.index): s for s in oxiod.discover(out / synth.OXIOD_ROOT).sequences}
    assert len(found) == len(sequences)
    for s in sequences:
        f = found[(s.folder, s.index)]
        # slow walking, running and multi devices folders do not say how the phone was
        # carried; OxIOD's were handheld, as synthesize's are, and the reader says so
        assert (f.activity, f.user, f.device, f.attachment) == (
            s.activity, s.user, s.device, s.attachment)


# --- the files ------------------------------------------------------------------------------------
def test_files_have_oxiod_columns_and_no_header(dataset) -> None:
    for s in dataset[1]:
        imu, vi = read_cells(s.imu_path), read_cells(s.vi_path)
        assert len(imu) == len(vi) == s.n_rows
        assert {len(row) for row in imu} == {synth.IMU_COLUMNS}
        assert {len(row) for row in vi} == {synth.VICON_COLUMNS}
        [float(cell) for cell in imu[0] + vi[0]]  # the first line is data, not a header
        stamps = {row[0] for row in imu} | {row[0] for row in vi}
        assert len(stamps) == 1  # one constant time per file, the same in both
        pattern = r"\d\.\d\dE\+11" if s.attachment == TROLLEY else r"\d\.\d{1,4}e\+11"
        assert re.fullmatch(pattern, stamps.pop())


def test_vicon_frame_counter_counts_and_sometimes_is_scientific(dataset) -> None:
    scientific = 0
    for s in dataset[1]:
        cells = [row[1] for row in read_cells(s.vi_path)]
        frames = np.array([float(c) for c in cells])
        assert np.all(np.diff(frames) == 1)
        for cell, frame in zip(cells, frames):
            assert cell == (f"{int(frame):.5g}" if "e" in cell else str(int(frame)))
        scientific += sum("e" in c for c in cells)
    assert scientific > 0  # e.g. 3.6155e+05


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path) -> None:
    def files(seed: int, folder: str) -> list[bytes]:
        sequences = synthesize(tmp_path / folder, seed=seed, sequences=3, minutes=0.2)
        return [p.read_bytes() for s in sequences for p in (s.imu_path, s.vi_path)]

    first = files(3, "a")
    assert files(3, "b") == first
    other = files(4, "c")
    assert all(a != b for a, b in zip(first, other))


# --- what the columns mean -------------------------------------------------------------------
def test_gravity_column_is_the_attitude_columns_gravity(pairs) -> None:
    for s, imu, _ in pairs:
        rotation = coremotion_rotation(imu[:, 1], imu[:, 2], imu[:, 3])
        gravity = -rotation[:, 2, :]  # R^T (0, 0, -1)
        assert np.abs(gravity - imu[:, 7:10]).max() < 2e-5, s.folder
        assert np.abs(np.linalg.norm(imu[:, 7:10], axis=1) - 1.0).max() < 2e-5


def test_specific_force_points_up_at_rest(pairs) -> None:
    for s, imu, vi in pairs:
        rest = slice(0, SYN_RATE_HZ)  # every sequence starts with 1-2 s at rest
        force = -(imu[rest, 7:10] + imu[rest, 10:13]) * G
        world = np.einsum("nij,nj->ni", coremotion_rotation(*imu[rest, 1:4].T), force)
        assert np.allclose(world.mean(axis=0), [0.0, 0.0, G], atol=0.05), s.folder
        assert np.abs(imu[rest, 4:7]).max() < 0.02  # only bias and noise
        still = ~outlier_rows(vi)[rest]
        assert np.ptp(vi[rest, 2:5][still], axis=0).max() < 0.005


#: OXIOD.md's counts of each quirk in a real file ("Quirks seen in the real files"), not
#: synth's own: duplicated IMU rows, repeated Vicon positions, Vicon jumps over VICON_JUMP_M
#: and quaternion sign flips.
REAL_QUIRKS_PER_FILE = {"imu_duplicates": (11, 30), "vicon_repeats": (25, 194),
                        "vicon_jumps": (0, 11), "quat_flips": (9, 297)}
#: The real files' lengths, rows (the sample's 4 files, OXIOD.md: 15,616-23,446): a count
#: that grows with the file (repeats) is compared as a rate over these lengths.
REAL_ROWS = (15_616, 23_446)


def quirk_counts(imu: np.ndarray, vi: np.ndarray) -> dict[str, int]:
    """Each quirk of REAL_QUIRKS_PER_FILE counted in a file's rows, as OXIOD.md counts it."""
    return {
        "imu_duplicates": int((np.diff(imu[:, 1:], axis=0) == 0).all(axis=1).sum()),
        "vicon_repeats": int((np.diff(vi[:, 2:5], axis=0) == 0).all(axis=1).sum()),
        "vicon_jumps": int((np.linalg.norm(np.diff(vi[:, 2:5], axis=0), axis=1)
                            > VICON_JUMP_M).sum()),
        "quat_flips": int(((vi[1:, 5:9] * vi[:-1, 5:9]).sum(axis=1) < 0).sum()),
    }


def test_quirk_counts_are_within_those_oxiod_md_gives_for_real_files(pairs) -> None:
    """Each synthetic file holds as many of each quirk as OXIOD.md says a real file does;
    repeated positions, which come with the file's length, at a real file's rate."""
    for s, imu, vi in pairs:
        for name, count in quirk_counts(imu, vi).items():
            lo, hi = REAL_QUIRKS_PER_FILE[name]
            if name == "vicon_repeats":
                lo, hi = lo * len(vi) / REAL_ROWS[1], hi * len(vi) / REAL_ROWS[0]
            assert lo <= count <= hi, f"{s.folder}: {count} {name}, expected {lo:g}-{hi:g}"
        assert 2 * outlier_rows(vi).sum() == quirk_counts(imu, vi)["vicon_jumps"]  # one frame each
        assert np.abs(np.linalg.norm(vi[:, 5:9], axis=1) - 1.0).max() < 1e-4


def test_the_quirks_are_counted_as_in_the_real_sample(oxiod_sample: Path) -> None:
    """The counting above gives OXIOD.md's figures on the real files, so that the synthetic
    files are held to what real ones hold, counted the same way."""
    files = sorted(oxiod_sample.rglob("imu*.csv"))
    assert files
    for imu_path in files:
        vi_path = imu_path.with_name(imu_path.name.replace("imu", "vi"))
        imu = read_numbers(imu_path, synth.IMU_COLUMNS)
        vi = read_numbers(vi_path, synth.VICON_COLUMNS)
        assert REAL_ROWS[0] <= len(vi) <= REAL_ROWS[1], imu_path
        for name, count in quirk_counts(imu, vi).items():
            lo, hi = REAL_QUIRKS_PER_FILE[name]
            assert lo <= count <= hi, f"{imu_path}: {count} {name}, expected {lo}-{hi}"


def test_walks_stay_in_the_room(pairs) -> None:
    half_x, half_y = sm.ARENA_HALF_M
    for s, _, vi in pairs:
        position = vi[~outlier_rows(vi), 2:5]
        assert np.abs(position[:, 0]).max() <= half_x, s.folder
        assert np.abs(position[:, 1]).max() <= half_y, s.folder
        assert 0.5 <= position[:, 2].min() and position[:, 2].max() <= 1.3, s.folder
        assert np.ptp(position[:, 1]) > 3.0  # loops across the room, not on the spot


@pytest.mark.parametrize(("attachment", "activity", "low", "high"), [
    (HANDHELD, WALKING, 0.9, 1.35), (HANDHELD, SLOW_WALKING, 0.35, 0.65),
    (HANDHELD, RUNNING, 1.8, 2.8), (TROLLEY, WALKING, 0.6, 1.1)])
def test_speed_fits_the_activity(pairs, attachment: str, activity: str, low: float,
                                 high: float) -> None:
    _, _, vi = next(p for p in pairs if p[0].attachment == attachment and p[0].activity == activity)
    position = vi[~outlier_rows(vi), 2:5]
    speed = np.linalg.norm(position[20:] - position[:-20], axis=1) / (20 / SYN_RATE_HZ)
    moving = speed[speed > 0.2]
    assert low <= np.median(moving) <= high


def test_magnetometer_sees_earth_and_the_trolley(pairs) -> None:
    for s, imu, _ in pairs:
        strength = np.median(np.linalg.norm(imu[:, 13:16], axis=1))
        low, high = (10.0, 20.0) if s.attachment == TROLLEY else (35.0, 50.0)
        assert low <= strength <= high, s.folder
        # sampled at 50 Hz: odd rows hold the even row's value, unless a duplicated row
        # (a copy of the row before it) took the even row's place
        even, odd = imu[0::2][:len(imu[1::2])], imu[1::2]
        copied = np.r_[False, (imu[2::2] == imu[1:-1:2][:len(imu[2::2])]).all(axis=1)][:len(odd)]
        assert np.all((odd[:, 13:16] == even[:, 13:16]).all(axis=1) | copied)


def test_pocket_is_upright_and_trolley_is_flat(pairs) -> None:
    for s, imu, _ in pairs:
        pitch = np.median(np.abs(imu[:, 2]))
        if s.attachment == POCKET:
            assert pitch > np.radians(60)
        if s.attachment == TROLLEY:
            assert np.abs(imu[:, 1:3]).max() < np.radians(6)
            assert np.std(imu[:, 10:13], axis=0).max() < 0.06  # no step bounce, in G


def vicon_body_rates(vi: np.ndarray, lag: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Body rates (rad/s) of the marker from quaternions ``lag`` rows apart, and the rows
    they are centred on (they span rows k .. k + lag)."""
    q = wxyz(vi)
    a, b = q[:-lag], q[lag:]
    w = (a * b).sum(axis=1)  # (a* b)_w
    v = (a[:, [0]] * b[:, 1:] - b[:, [0]] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:]))
    return 2.0 * v * np.sign(w)[:, None] / (lag / SYN_RATE_HZ), np.arange(len(a))


def test_gyro_agrees_with_vicon_through_the_phone_to_marker_rotation(pairs) -> None:
    lag = 5
    for s, imu, vi in pairs:
        marker, rows = vicon_body_rates(vi, lag)
        kernel = np.r_[0.5, np.ones(lag - 1), 0.5] / lag  # the mean rate over the same span
        gyro = np.stack([np.convolve(imu[:, 4 + i], kernel, mode="valid")[:len(rows)]
                         for i in range(3)], axis=1)
        good = ~(outlier_rows(vi)[:-lag] | outlier_rows(vi)[lag:])
        u, _, vt = np.linalg.svd(marker[good].T @ gyro[good])  # Kabsch: gyro ≈ R marker
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        residual = gyro[good] - marker[good] @ rotation.T
        assert np.sqrt((residual ** 2).mean()) < 0.25 * np.sqrt((gyro[good] ** 2).mean()), s.folder
        about_z = math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))
        tilt = math.degrees(math.acos(np.clip(rotation[2, 2], -1, 1)))
        if s.attachment != TROLLEY:  # a flat trolley turns about z only: its tilt is unseen
            assert 160 <= abs(about_z) <= 185 and 0.5 <= tilt <= 6.0, (s.folder, about_z, tilt)


def test_coremotion_yaw_under_reports_turning(pairs) -> None:
    for s, imu, vi in pairs:
        if s.attachment != HANDHELD:
            continue  # Euler yaw is only a heading when the phone is roughly flat
        marker_x = quat_rotation(wxyz(vi))[:, :, 0]
        vicon_yaw = np.unwrap(np.arctan2(marker_x[:, 1], marker_x[:, 0]))
        coremotion_yaw = np.unwrap(imu[:, 3])
        slope = np.polyfit(vicon_yaw - vicon_yaw[0], coremotion_yaw - coremotion_yaw[0], 1)[0]
        assert 0.7 <= slope <= 0.97, (s.folder, slope)


#: IMU columns where the synthetic trolley is steadier than the real ones (by 4-15x in
#: spread): roll, pitch and the gravity they give, vertical user acceleration, magnetometer
#: z. The generator's trolley has a faint vibration and no slow sway or lean.
TROLLEY_STEADIER = (1, 2, 7, 8, 9, 12, 15)


def test_against_the_real_sample_column_by_column(oxiod_sample: Path, pairs) -> None:
    """The synthetic handheld and trolley files look like the real ones column by column:
    column 0 one constant; each other column's spread (standard deviation) within a factor
    of 2 of the real files' (the trolley's steadier columns, TROLLEY_STEADIER, no more than
    the real ones'); the tilt (roll, pitch, gravity) within 0.1 of the real median, and the
    magnetic field's strength within 25%."""
    for attachment in (HANDHELD, TROLLEY):
        reals = [read_numbers(p, synth.IMU_COLUMNS)
                 for p in sorted((oxiod_sample / attachment).rglob("imu*.csv"))]
        assert reals, attachment
        _, fake, _ = next(p for p in pairs
                          if p[0].attachment == attachment and p[0].activity == WALKING)
        assert np.ptp(fake[:, 0]) == 0 and all(np.ptp(r[:, 0]) == 0 for r in reals)
        real_std = np.array([np.std(r, axis=0) for r in reals])
        fake_std = np.std(fake, axis=0)
        for col in range(1, synth.IMU_COLUMNS):
            lo, hi = real_std[:, col].min(), real_std[:, col].max()
            if attachment == TROLLEY and col in TROLLEY_STEADIER:
                assert fake_std[col] <= hi, (attachment, col, fake_std[col], lo, hi)
            else:
                assert lo / 2 <= fake_std[col] <= 2 * hi, (attachment, col, fake_std[col], lo, hi)
        for col in (1, 2, 7, 8, 9):
            real_median = np.median([np.median(r[:, col]) for r in reals])
            assert abs(np.median(fake[:, col]) - real_median) < 0.1, (attachment, col)
        real_mag = np.median([np.median(np.linalg.norm(r[:, 13:16], axis=1)) for r in reals])
        fake_mag = np.median(np.linalg.norm(fake[:, 13:16], axis=1))
        assert abs(fake_mag - real_mag) < 0.25 * real_mag, attachment


# --- physics of the simulation, noise free ----------------------------------------------------
CARRIED = [(HANDHELD, WALKING), (POCKET, WALKING), (HANDBAG, WALKING), (TROLLEY, WALKING),
           (HANDHELD, SLOW_WALKING), (HANDHELD, RUNNING)]


@pytest.fixture(scope="module", params=CARRIED,
                ids=[f"{a}-{b}".replace(" ", "_") for a, b in CARRIED])
def motion(request: pytest.FixtureRequest) -> sm.Motion:
    attachment, activity = request.param
    return sm.simulate_motion(np.random.default_rng(11), attachment, activity, 60 * SYN_RATE_HZ)


def test_integrated_gyro_reproduces_the_attitude_over_10_s(motion: sm.Motion) -> None:
    start, stop = 20 * SYN_RATE_HZ, 30 * SYN_RATE_HZ
    q = motion.attitude[:, start]
    for k in range(start, stop):  # midpoint rule, one exact rotation a sample
        step = 0.5 * (motion.rate[:, k] + motion.rate[:, k + 1]) * sm.DT
        angle = float(np.linalg.norm(step))
        if angle > 0:
            q = sm.qmul(q, np.r_[math.cos(angle / 2), math.sin(angle / 2) * step / angle])
    truth = motion.attitude[:, stop]
    error = 2 * math.acos(min(1.0, abs(float(q @ truth))))
    assert error < math.radians(0.2)
    # the yaw change of the body axis that is most nearly horizontal
    axis = int(np.argmin(np.abs(quat_rotation(motion.attitude[:, start][None])[0][2])))
    rotations = quat_rotation(np.stack([motion.attitude[:, start], truth, q]))
    yaw = [math.atan2(r[1, axis], r[0, axis]) for r in rotations]
    turned = (yaw[1] - yaw[0] + math.pi) % (2 * math.pi) - math.pi
    integrated = (yaw[2] - yaw[0] + math.pi) % (2 * math.pi) - math.pi
    assert abs(integrated - turned) <= 0.03 * abs(turned) + math.radians(0.2)


def test_double_integrated_force_reproduces_the_path_over_1_s(motion: sm.Motion) -> None:
    gravity = np.array([0.0, 0.0, -G])[:, None]
    for start in range(3 * SYN_RATE_HZ, motion.n - 2 * SYN_RATE_HZ, 4 * SYN_RATE_HZ):
        span = slice(start, start + SYN_RATE_HZ + 1)
        accel = sm.rotate(motion.attitude[:, span], motion.force[:, span]) + gravity
        velocity = (motion.position[:, start + 1] - motion.position[:, start - 1]) / (2 * sm.DT)
        gained = np.cumsum(0.5 * (accel[:, 1:] + accel[:, :-1]) * sm.DT, axis=1)
        v = velocity[:, None] + np.concatenate([np.zeros((3, 1)), gained], axis=1)
        displacement = (0.5 * (v[:, 1:] + v[:, :-1]) * sm.DT).sum(axis=1)
        truth = motion.position[:, start + SYN_RATE_HZ] - motion.position[:, start]
        assert np.linalg.norm(displacement - truth) < 0.01  # m


def test_every_walk_starts_at_rest(motion: sm.Motion) -> None:
    assert 1.0 <= motion.rest_s <= 2.0
    rest = slice(0, SYN_RATE_HZ)
    assert np.ptp(motion.position[:, rest], axis=1).max() < 1e-9
    assert np.abs(motion.rate[:, rest]).max() < 1e-9
    up = sm.rotate(motion.attitude[:, rest], motion.force[:, rest])
    assert np.allclose(up, np.array([0.0, 0.0, G])[:, None], atol=1e-6)


def test_a_trolley_phone_points_its_top_ahead_as_the_real_ones_do() -> None:
    """The real trolleys share one forward axis (ODOMETRY.md): the phone's top, turned into
    the world, points along the trolley's heading, within the drawn spread."""
    offsets = []
    for seed in range(8):
        m = sm.simulate_motion(np.random.default_rng(seed), TROLLEY, WALKING, 30 * SYN_RATE_HZ)
        top = sm.rotate(m.attitude, np.array([0.0, 1.0, 0.0])[:, None])
        off = np.arctan2(top[1], top[0]) - m.heading
        off = (off + np.pi) % (2 * np.pi) - np.pi
        assert np.ptp(off) < np.radians(1.0)  # fixed on the trolley: only the faint tilts
        offsets.append(float(np.median(off)))
    assert max(abs(o) for o in offsets) <= sm.TROLLEY_YAW_SPREAD + np.radians(0.5)
    assert np.ptp(offsets) > np.radians(1.0)  # drawn per sequence, not one constant


def walk_direction_deg(position: np.ndarray, q_phone: np.ndarray) -> float:
    """The walking direction in the phone's level frame (its tilt removed, heading 0), as
    docs/odometry.md measures it on the real files: 1 s steps of the path (n, 2) longer than
    0.5 m against the phone's heading (q_phone (n, 4) body -> world) at the step's start,
    circular mean, degrees."""
    step = SYN_RATE_HZ
    d = position[step:] - position[:-step]
    moving = np.linalg.norm(d, axis=1) > 0.5
    h = geometry.heading(q_phone[:-step])
    walk = ((d[:, 0] + 1j * d[:, 1]) * np.exp(-1j * h))[moving]
    return math.degrees(float(np.angle(np.mean(walk / np.abs(walk)))))


def family_direction_deg(attachment: str, mount: sm.Mount) -> float:
    """Where a phone of this family walks in its level frame: minus its heading against
    the walker's."""
    flips = (not mount.screen_out) + (not mount.top_up)
    return -math.degrees(sm.MOUNT_YAW[attachment] + math.pi * flips)


def off_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


#: degrees: how far a sequence's measured walking direction may lie from its family's: the
#: drawn MOUNT_YAW_SPREAD plus what the gait's swing and the loop's turns add to a minute and
#: a half's mean (the generator's walks here: 4-19° off in all; the real pockets and bags lie
#: within 10° and 11° of their means), well short of the 180° between the families
FAMILY_TOLERANCE_DEG = math.degrees(sm.MOUNT_YAW_SPREAD) + 20.0


@pytest.mark.parametrize("attachment", sm.UPRIGHT)
def test_an_upright_phone_walks_along_its_mount_family(attachment: str) -> None:
    """A pocket or bag sequence's walking direction relative to the phone lies near its
    mount family's, and so nearer it than any other family's of a different direction."""
    for mount in sm.MOUNTS:
        for seed in range(3):
            m = sm.simulate_motion(np.random.default_rng(seed), attachment, WALKING,
                                   N_ROWS, mount)
            walk = walk_direction_deg(m.position[:2].T, m.attitude.T)
            want = family_direction_deg(attachment, mount)
            assert off_deg(walk, want) < FAMILY_TOLERANCE_DEG, (mount.name, seed, walk, want)
            up = sm.rotate_inv(m.attitude, np.array([0.0, 0.0, 1.0])[:, None])
            assert np.sign(np.median(up[1])) == (1 if mount.top_up else -1)  # top up or down


def test_the_mount_families_are_those_of_the_real_pockets_and_bags() -> None:
    """Each real pocket and bag recording of the OxIOD root walks, relative to the phone,
    near one of its placement's families' directions (MOUNT_YAW was measured on them), and
    upright, leaning as little as the generator's upright phones do."""
    from riotlog.ingest import convert, oxiod
    from riotlog.odometry import heading
    from tests.helpers.raw import ROOT_ENV, env_folder

    root = env_folder(ROOT_ENV, "OxIOD root")
    found = [s for s in oxiod.discover(root).sequences if s.attachment in sm.UPRIGHT
             and s.gt_source == GT_VICON]
    if not found:
        pytest.skip(f"{root} holds no pocket or bag recording")
    for src in found:
        rec = convert.to_recording(src, oxiod.read_csv(src.imu_path, oxiod.IMU_COLUMNS),
                                   oxiod.read_csv(src.vicon_path, oxiod.VICON_COLUMNS))
        good = np.isfinite(rec.pos[:, 0])
        q_phone = heading.phone_from_marker(rec.quat[good])
        walk = walk_direction_deg(rec.pos[good, :2], q_phone)
        nearest = min(off_deg(walk, family_direction_deg(src.attachment, m)) for m in sm.MOUNTS)
        assert nearest < FAMILY_TOLERANCE_DEG, (src.seq_id, walk)
        up = geometry.rotate(geometry.quat_conj(q_phone), np.array([0.0, 0.0, 1.0]))
        lean = np.degrees(np.arccos(np.clip(np.abs(up[:, 1]), 0.0, 1.0)))
        assert np.median(lean) < 20.0, (src.seq_id, np.median(lean))  # upright


def test_a_placement_takes_every_mount_family_in_turn_and_seeds_differ(tmp_path: Path) -> None:
    """The pocket and bag sequences of a dataset take the four families in turn (the fifth
    as the first), in an order the seed draws: two seeds carry the same sequences
    differently. SynthSequence.mount says which; the hand and the trolley have none."""
    scenes = ("pocket/data1", "handbag/data1", "handheld/data1")
    drawn = {}
    for seed in (0, 1):
        made = synthesize(tmp_path / str(seed), seed=seed, sequences=15, minutes=0.1,
                          scenes=scenes)
        for attachment in sm.UPRIGHT:
            mounts = [s.mount for s in made if s.attachment == attachment]
            assert sorted(mounts[:4]) == sorted(m.name for m in sm.MOUNTS), (seed, mounts)
            assert mounts[4] == mounts[0]
        assert {s.mount for s in made if s.attachment == HANDHELD} == {None}
        drawn[seed] = [s.mount for s in made]
    assert drawn[0] != drawn[1]
    with pytest.raises(RiotlogError, match="scene folders"):
        synthesize(tmp_path / "bad", sequences=1, minutes=0.1, scenes=("pocket/data9",))


def test_chunks_join_without_seams() -> None:
    model = sm.MotionModel.draw(np.random.default_rng(2), HANDBAG, WALKING, 2 * sm.SIM_CHUNK + 100)
    whole = model.chunk(0, model.n)
    cuts = [0, sm.SIM_CHUNK, 2 * sm.SIM_CHUNK, model.n]
    parts = [model.chunk(a, b) for a, b in zip(cuts, cuts[1:])]
    for name in ("position", "attitude", "rate", "force"):
        joined = np.concatenate([getattr(p, name) for p in parts], axis=-1)
        assert np.abs(joined - getattr(whole, name)).max() < 1e-9, name


def test_sincos_is_as_exact_as_numpy() -> None:
    x = np.random.default_rng(0).uniform(-1e4, 1e4, 100_000)
    sin, cos = sm.sincos(x)
    assert np.abs(sin - np.sin(x)).max() < 1e-11 and np.abs(cos - np.cos(x)).max() < 1e-11


# --- arguments -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [
    {"sequences": 0}, {"sequences": 1.5}, {"minutes": 0}, {"minutes": -1.0}, {"minutes": math.nan},
    {"minutes": 0.01}, {"minutes": 1e6}, {"minutes": 0.1, "large_scale": 1}, {"seed": -1},
    {"seed": 1.0}],
    ids=lambda kw: "-".join(f"{k}={v}" for k, v in kw.items()))
def test_bad_arguments_are_refused_in_one_line(tmp_path: Path, kwargs: dict) -> None:
    with pytest.raises(RiotlogError) as info:
        synthesize(tmp_path, **kwargs)
    name = next(iter(kwargs))
    assert str(info.value).startswith(f"{name}=") and "\n" not in str(info.value)
    assert not any(tmp_path.iterdir())


def test_refuses_to_overwrite_and_writes_nothing(tmp_path: Path) -> None:
    (tmp_path / "keep.txt").write_text("other things may live here")
    first = synthesize(tmp_path, sequences=2, minutes=0.1)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    message = f"{first[0].imu_path} exists already, not overwriting"
    with pytest.raises(RiotlogError, match=re.escape(message)):
        synthesize(tmp_path, seed=5, sequences=2, minutes=0.1)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_refuses_a_file_as_the_output_folder(tmp_path: Path) -> None:
    out = tmp_path / "file"
    out.write_text("")
    with pytest.raises(RiotlogError, match="not a folder"):
        synthesize(out)


def test_progress_is_called_after_each_sequence(tmp_path: Path) -> None:
    calls: list[tuple[int, int]] = []
    synthesize(tmp_path, sequences=3, minutes=0.1,
               progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 3), (2, 3), (3, 3)]
