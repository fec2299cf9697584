"""nexus 5 and large scale (Tango), from synth's versions of them; the dataset's lists."""

from __future__ import annotations

import io
import re

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog.errors import InputError
from riotlog.ingest import format as fmt
from riotlog.ingest import oxiod, pipeline, synth, synth_variants, tango
from riotlog.lake import logs, tables
from riotlog.odometry import infer
from riotlog.schemas import channels as ch
from riotlog.schemas import names

NEXUS = "multi_devices-nexus_5-1"
LARGE = "large_scale-floor1-1"
LOOSE = f"large_scale-floor1-{synth_variants.LOOSE_EVERY}"  #: its Tango held loosely


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("variants")
    synth.synthesize(out, seed=5, sequences=1, minutes=1.5, nexus5=1,
                     large_scale=synth_variants.LOOSE_EVERY)
    return out


@pytest.fixture(scope="module")
def lake(tree, tmp_path_factory) -> Path:
    lake = tmp_path_factory.mktemp("lake")
    report = pipeline.ingest(tree, lake)
    assert not report.failed, [r.error for r in report.failed]
    assert not report.skipped
    return lake


def _rows(lake: Path) -> dict[str, dict]:
    return {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}


def _lines(path: Path) -> int:
    return path.read_bytes().count(b"\n")


def test_default_synth_is_unchanged_by_the_new_options(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    synth.synthesize(a, seed=2, sequences=2, minutes=0.1)
    synth.synthesize(b, seed=2, sequences=2, minutes=0.1, nexus5=0, large_scale=0)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)


def test_every_imu_row_is_a_sample_and_sources_are_attached(tree, lake):
    rows = _rows(lake)
    assert set(rows) == {"handheld-data1-1", NEXUS, LARGE, "large_scale-floor1-2", LOOSE}
    root = tree / synth.OXIOD_ROOT
    for seq_id, folder, k, gt in (("handheld-data1-1", "handheld/data1", 1, "vi1.csv"),
                                  (NEXUS, synth.NEXUS5_FOLDER, 1, "vi1.csv"),
                                  (LARGE, synth.LARGE_SCALE_FOLDER, 1, "tango1.csv"),
                                  ("large_scale-floor1-2", synth.LARGE_SCALE_FOLDER, 2,
                                   "tango2.csv")):
        imu = root / folder / "syn" / f"imu{k}.csv"
        assert rows[seq_id]["n_samples"] == _lines(imu)
        assert pq.read_metadata(tables.samples_path(lake, seq_id)).num_rows == _lines(imu)
        contents = logs.read_all(lake / rows[seq_id]["log_path"])
        attached = {a.name: a.data for a in contents.attachments}
        assert attached == {imu.name: imu.read_bytes(), gt: (imu.parent / gt).read_bytes()}


def test_nexus5_fields_it_lacks_are_absent_not_zero(lake):
    r = _rows(lake)[NEXUS]
    assert r["imu_fields"] == "gyro,accel,mag" and r["has_attitude"] is False
    assert r["attitude_source"] == names.ATTITUDE_DERIVED and r["imu_zero_rows"] == 11
    s = pq.read_table(tables.samples_path(lake, NEXUS))
    for col in ("grav_x", "uacc_z", "att_roll", "att_w"):
        assert s.column(col).null_count == s.num_rows
    assert s.column("acc_z").null_count == 0
    flags = s.column("flags").to_numpy()
    assert ((flags[:11] & names.FLAG_IMU_ZERO) != 0).all()
    contents = logs.read_all(lake / r["log_path"])
    imu = contents.topic(names.TOPIC_IMU)
    decode = ch.decoder(imu.schema.name, imu.schema.data)
    m = decode(imu.data[100])
    assert m.HasField("linear_acceleration") and m.HasField("angular_velocity")
    assert not m.HasField("orientation") and not m.HasField("gravity")
    assert not m.HasField("user_acceleration")
    meta = next(m.metadata for m in contents.metadata if m.name == names.METADATA_SEQUENCE)
    assert meta["imu_fields"] == "gyro,accel,mag" and meta["gt_source"] == names.GT_VICON
    # iPhone logs keep their metadata as before
    iphone = logs.read_all(lake / _rows(lake)["handheld-data1-1"]["log_path"])
    meta = next(m.metadata for m in iphone.metadata if m.name == names.METADATA_SEQUENCE)
    assert "imu_fields" not in meta


def test_nexus5_estimators_get_a_derived_attitude_that_finds_up(lake):
    seq, gt = infer.read_sequence(lake / _rows(lake)[NEXUS]["log_path"])
    assert seq.attitude_source == names.ATTITUDE_DERIVED
    assert np.allclose(np.linalg.norm(seq.attitude, axis=1), 1.0, atol=1e-5)
    from riotlog import geometry
    # the derived attitude takes the low-passed specific force to world up
    a = geometry.lowpass(seq.accel.astype(np.float64), 0.5, 100.0)
    up = geometry.rotate(seq.attitude, a / np.linalg.norm(a, axis=1, keepdims=True))
    assert np.median(up[:, 2]) > 0.999
    # the windows' attitude (training's) is the one the estimators get
    att = tables.read_window_values(lake, NEXUS, ("att",))["att"]
    np.testing.assert_array_equal(att, seq.attitude.astype(np.float32))


def test_tango_is_aligned_interpolated_and_flagged(lake):
    r = _rows(lake)[LARGE]
    assert r["gt_source"] == names.GT_TANGO and r["official_part"] is None
    assert r["tango_lag"] == 0 and abs(r["tango_residual"]) < 5 and r["tango_r"] > 0.95
    assert r["imu_reordered"] == 6  # three swapped pairs
    s = pq.read_table(tables.samples_path(lake, LARGE))
    flags = s.column("flags").to_numpy()
    pos = np.column_stack([s.column(f"pos_{c}").to_numpy() for c in "xyz"])
    none = (flags & names.FLAGS_NO_GT) != 0
    assert np.isnan(pos[none]).all() and np.isfinite(pos[~none]).all()
    assert ((flags & names.FLAG_GT_PLACEHOLDER) != 0).sum() >= 50  # the 0.5 s drop-out
    assert flags[-1] & names.FLAG_GT_OUTSIDE  # the last IMU sample is past the Tango rows
    assert r["gt_samples"] == int((~none).sum()) and r["gt_stale"] > 0
    t = s.column("t_ns").to_numpy()
    sample = s.column("sample").to_numpy()
    assert sorted(sample) == list(range(s.num_rows))  # every row, sorted by time
    contents = logs.read_all(lake / r["log_path"])
    # time: the IMU's own unix time (its column 0, to 10 ms), in the tables and the log alike
    imu_csv = next(a.data for a in contents.attachments if a.name.startswith("imu"))
    unix = np.loadtxt(io.BytesIO(imu_csv), delimiter=",", usecols=0)
    assert (np.diff(t) >= 0).all() and t[0] == round(unix.min() * 100) * 10**7
    assert np.array_equal(np.sort(contents.topic(names.TOPIC_IMU).log_time), t)
    assert len(contents.topic(names.TOPIC_GT_POSE).data) == r["gt_samples"]
    meta = next(m.metadata for m in contents.metadata if m.name == names.METADATA_SEQUENCE)
    assert meta["gt_source"] == names.GT_TANGO and meta["tango_lag"] == "0"
    assert (meta[names.TIME_SOURCE_KEY], meta[names.START_NS_KEY]) == (names.TIME_SOURCE_IMU,
                                                                      str(t[0]))
    # an exact clock is not rounded: the file's first time is the log's, to the 10 ms
    assert meta[names.START_NS_FILE_KEY] == str(t[0])
    assert meta[names.START_DATE_KEY] == meta[names.START_TIME_KEY]
    assert "±5 ms" in meta[names.TIME_NOTE_KEY] and "round" not in meta[names.TIME_NOTE_KEY]
    seq, gt = infer.read_sequence(lake / r["log_path"])
    assert seq.n == s.num_rows and np.isnan(gt).any() and np.isfinite(seq.pos0).all()


def test_a_loosely_held_tango_is_aligned_used_and_flagged(tree, lake):
    """The loose Tango's turn-band fit is weak (below TANGO_STRONG_CORRELATION) but finds
    the true lag (0) in most windows: ingested, its figures in the sequences table, its
    samples with ground truth flagged; the firmly held ones are not."""
    rows = _rows(lake)
    r = rows[LOOSE]
    assert r["tango_weak"] is True and 0.5 < r["tango_r"] < names.TANGO_STRONG_CORRELATION, r
    assert r["tango_lag"] == 0 and abs(r["tango_lag_turn"]) < tango.SNAP_SAMPLES, r
    assert r["tango_agree"] >= names.TANGO_MIN_AGREEMENT and r["tango_cover"] > 0.99, r
    assert np.isfinite(r["tango_window_std"]) and r["gt_samples"] > 0.9 * r["n_samples"]
    flags = pq.read_table(tables.samples_path(lake, LOOSE)).column("flags").to_numpy()
    weak = (flags & names.FLAG_GT_WEAK_ALIGNMENT) != 0
    assert np.array_equal(weak, (flags & names.FLAGS_NO_GT) == 0)
    for firm in (LARGE, "large_scale-floor1-2"):
        assert rows[firm]["tango_weak"] is False and rows[firm]["tango_r"] > 0.95
        assert rows[firm]["tango_agree"] == 1.0
        flags = pq.read_table(tables.samples_path(lake, firm)).column("flags").to_numpy()
        assert not (flags & names.FLAG_GT_WEAK_ALIGNMENT).any()
    contents = logs.read_all(lake / r["log_path"])
    meta = next(m.metadata for m in contents.metadata if m.name == names.METADATA_SEQUENCE)
    assert meta["tango_weak"] == "True"
    # where the loose Tango's rows land: row j at the IMU's first time + j * 10 ms (lag 0)
    s = pq.read_table(tables.samples_path(lake, LOOSE))
    t, row = s.column("t_ns").to_numpy(), s.column("vicon_frame").to_numpy()
    inside = row >= 0
    assert np.array_equal(row[inside], (t[inside] - t[0]) // names.SYN_PERIOD_NS)


def _syn(tree: Path, name: str) -> Path:
    return tree / synth.OXIOD_ROOT / synth.LARGE_SCALE_FOLDER / "syn" / name


def test_coherence_is_what_tells_a_weak_fit_from_another_walks_tango(tree):
    """The figures behind each decision (docs/oxiod.md): the loose Tango is weak but coherent;
    another walk's Tango is incoherent by its windows (it covers the IMU); the loose Tango
    cut short finds the lag in every window, but over too little of the IMU."""
    loose_imu = _syn(tree, f"imu{synth_variants.LOOSE_EVERY}.csv")
    loose_tango = _syn(tree, f"tango{synth_variants.LOOSE_EVERY}.csv")
    own = tango.fit_files(_syn(tree, "imu1.csv"), _syn(tree, "tango1.csv"))
    assert own.strong and own.coherent and own.agree == 1.0
    loose = tango.fit_files(loose_imu, loose_tango)
    assert not loose.strong and loose.coherent
    other = tango.fit_files(loose_imu, _syn(tree, "tango1.csv"))
    assert other.cover >= names.TANGO_MIN_COVER
    assert other.window_lags.size >= names.TANGO_MIN_WINDOWS
    assert other.agree < names.TANGO_MIN_AGREEMENT and not other.coherent
    rows = oxiod.read_csv(loose_tango, fmt.TANGO_COLUMNS)
    short = rows[:int(0.7 * rows.shape[0])]
    phone = tango.read_phone(loose_imu)
    cut = tango.fit(*phone, short, loose_tango)
    assert cut.agree >= names.TANGO_MIN_AGREEMENT
    assert cut.window_lags.size >= names.TANGO_MIN_WINDOWS
    assert cut.cover < names.TANGO_MIN_COVER and not cut.coherent
    assert tango.align(*phone, rows, loose_tango).weak
    for fit, tango_rows in ((other, oxiod.read_csv(_syn(tree, "tango1.csv"), fmt.TANGO_COLUMNS)),
                            (cut, short)):
        assert not fit.strong
        with pytest.raises(InputError, match=rf"^{re.escape(str(loose_tango))}: cannot be "
                                             r"aligned to the IMU: the turn-band correlation"):
            tango.align(*phone, tango_rows, loose_tango)


def test_a_tango_row_from_before_weak_fits_is_aligned_again(tree, lake, tmp_path):
    """A lake ingested before the weak/strong columns existed: its Tango rows are aligned
    again (their figures would stay null), the other sequences are left as they are."""
    work = tmp_path / "lake"
    shutil.copytree(lake, work)
    rows = tables.read_sequences(work).to_pylist()
    for r in rows:
        if r["gt_source"] == names.GT_TANGO:
            r.update(tango_agree=None, tango_cover=None, tango_weak=None)
    tables.write_sequences(work, rows)
    report = pipeline.ingest(tree, work)
    assert {r.seq_id: r.status for r in report.results} == {
        r["seq_id"]: (pipeline.STATUS_INGESTED if r["gt_source"] == names.GT_TANGO
                      else pipeline.STATUS_UNCHANGED) for r in rows}
    again = _rows(work)
    assert again[LOOSE]["tango_weak"] is True and again[LARGE]["tango_weak"] is False


def test_official_parts_and_the_oxiod_split(lake):
    from riotlog.lake import splits

    rows = _rows(lake)
    assert rows["handheld-data1-1"]["official_part"] == names.OFFICIAL_TRAIN
    made = splits.make_split(lake, "oxiod", builtin="oxiod")
    assert made is not None
    labels = pq.read_table(splits.split_path(lake, "oxiod"))
    per_seq = {}
    for seq, label in zip(labels.column("seq_id").to_pylist(), labels.column("split").to_pylist()):
        per_seq.setdefault(seq, set()).add(label)
    assert all(len(v) == 1 for v in per_seq.values())  # whole sequences
    assert per_seq["handheld-data1-1"] == {"train"}  # the only listed train sequence stays train


@pytest.mark.parametrize("text, expected", [
    ("1-2: handheld\n3-5: pocket\n6-7: handbag", {1: "handheld", 2: "handheld", 3: "pocket",
                                                  4: "pocket", 5: "pocket", 6: "handbag",
                                                  7: "handbag"}),
    ("1-3: handheld\r\n4-6: pocket\r\n7-11: handbag\r\n", {**{k: "handheld" for k in (1, 2, 3)},
                                                           **{k: "pocket" for k in (4, 5, 6)},
                                                           **{k: "handbag" for k in range(7, 12)}}),
])
def test_readme_as_the_real_files_write_it(text, expected):
    assert fmt.parse_readme(text) == expected


def test_part_lists_name_files_or_folders():
    lists = {"train": fmt.parse_part_list("data1\ndata2\ndata3\ndata4"),
             "test": fmt.parse_part_list("data5")}
    assert fmt.part_of("data5", 3, lists) == ["test"]
    assert fmt.part_of("data1", 1, lists) == ["train"]
    lists = {"train": fmt.parse_part_list("data2/imu1.csv\ndata2/imu2.csv"),
             "test": fmt.parse_part_list("data2/imu6.csv")}
    assert fmt.part_of("data2", 6, lists) == ["test"]
    assert fmt.part_of("data2", 3, lists) == []


# --- bad input in the new formats ---------------------------------------------------------------
def _riotlog(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "riotlog.app.cli", *args], capture_output=True,
                          text=True, timeout=300)


def _cut_tango_columns(p: Path) -> None:
    lines = p.read_text().splitlines()
    lines[9] = ",".join(lines[9].split(",")[:8])
    p.write_text("\n".join(lines) + "\n")


def _scramble_tango(p: Path) -> None:
    """Another walk's poses: nothing to correlate with."""
    rows = np.loadtxt(p, delimiter=",")
    rng = np.random.default_rng(0)
    yaw = np.cumsum(rng.normal(0, 0.05, rows.shape[0]))
    rows[:, 5:9] = np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2),
                                    np.cos(yaw / 2)])
    p.write_text("".join(",".join(f"{v:.6g}" for v in r) + "\n" for r in rows))


def _time_backwards(p: Path) -> None:
    lines = p.read_text().splitlines()
    cells = lines[499].split(",")
    cells[0] = f"{float(cells[0]) - 0.08:.2f}"  # 80 ms behind the row before it
    lines[499] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")


def _another_walks_tango(p: Path) -> None:
    """Another walk's Tango file in this (the loose) walk's place: real poses, other turns."""
    shutil.copyfile(p.with_name("tango1.csv"), p)


BAD = {
    "tango_columns": ("tango1.csv", _cut_tango_columns, r"tango1.csv:10: 8 columns, expected 9"),
    "tango_unaligned": ("tango1.csv", _scramble_tango, "tango1.csv: cannot be aligned to the IMU"),
    "tango_of_another_walk": (f"tango{synth_variants.LOOSE_EVERY}.csv", _another_walks_tango,
                              f"tango{synth_variants.LOOSE_EVERY}.csv: cannot be aligned to "
                              "the IMU"),
    "imu_backwards": ("imu1.csv", _time_backwards,
                      "imu1.csv:500: time 1504279983.82 is 70 ms behind line 499's"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_large_scale_input_fails_that_sequence_only(case, tree, tmp_path):
    name, spoil, expected = BAD[case]
    root = tmp_path / "tree"
    shutil.copytree(tree, root)
    spoil(root / synth.OXIOD_ROOT / synth.LARGE_SCALE_FOLDER / "syn" / name)
    r = _riotlog("ingest", str(root), "--lake", str(tmp_path / "lake"))
    assert r.returncode == 1, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("riotlog: error:")]
    assert len(errors) == 1 and expected in errors[0], r.stderr
    assert "Traceback" not in r.stderr
    assert "4 ingested, 0 unchanged, 1 failed" in r.stdout


def test_eval_groups_by_ground_truth_source_and_says_why(lake, tmp_path):
    from riotlog.eval import evaluate, report
    from riotlog.odometry.baselines import BaselineEstimator

    work = tmp_path / "lake"
    shutil.copytree(lake, work)
    paths = sorted((work / names.LAKE_LOGS).glob("*.mcap"))
    for name in ("stationary", "pdr"):  # pdr reads the nexus 5's derived attitude
        infer.infer(BaselineEstimator(name), work, log_paths=paths, log=None)
    result = evaluate.evaluate(work, out=tmp_path / "eval")
    text = report.evaluation_markdown(result)
    assert report.MIXED_GT_NOTE in text
    assert text.index("**ground truth: tango**") < text.index("**ground truth: vicon**")
    ate = {(m.seq_id, m.version): m.ate_m for m in result.metrics}
    assert np.isfinite(ate[(LARGE, "pdr")]) and np.isfinite(ate[(NEXUS, "pdr")])
