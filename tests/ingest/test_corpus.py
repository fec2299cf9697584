"""The real OxIOD corpus (RIOTLOG_OXIOD_ROOT: the 32 sequences in the published layout):
every sequence ingested, every IMU row a sample, both sources attached, distances right,
the Tango alignments as measured (docs/oxiod.md), no walk's Tango fitting another walk's IMU,
the oxiod split.

The whole corpus, 32 sequences: about 15 s with --jobs 2 (measured), so no subset; the 100
pairs of large-scale IMU and Tango files another 8 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from riotlog import geometry
from riotlog.ingest import carried, oxiod, pipeline, tango
from riotlog.lake import logs, splits, tables
from riotlog.schemas import names
from tests.helpers.raw import ROOT_ENV, env_folder


#: seq_id -> (applied lag, 2D distance m), docs/oxiod.md
TANGO = {
    "large_scale-floor1-1": (0, 142.2), "large_scale-floor1-2": (1462, 130.5),
    "large_scale-floor1-3": (0, 141.6), "large_scale-floor1-4": (0, 143.6),
    "large_scale-floor4-1": (0, 151.3), "large_scale-floor4-2": (0, 152.8),
    "large_scale-floor4-3": (0, 156.6), "large_scale-floor4-4": (0, 105.9),
    "large_scale-floor4-5": (0, 153.9), "large_scale-floor4-6": (1307, 141.6),
}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[Path, Path, pipeline.IngestReport]:
    root = env_folder(ROOT_ENV, "real OxIOD corpus")
    lake = tmp_path_factory.mktemp("corpus-lake")
    return root, lake, pipeline.ingest(root, lake, jobs=2)


def test_every_sequence_ingested_none_skipped(corpus):
    root, lake, report = corpus
    assert not report.failed, [r.error for r in report.failed]
    assert report.count(pipeline.STATUS_INGESTED) == 32
    assert all(s.path.name == "raw" for s in report.skipped)


def test_every_imu_row_a_sample_and_both_files_attached(corpus):
    root, lake, _ = corpus
    sources = {s.seq_id: s for s in oxiod.discover(root).sequences}
    rows = tables.read_sequences(lake).to_pylist()
    for r in rows:
        src = sources[r["seq_id"]]
        imu, gt = src.imu_path.read_bytes(), src.vicon_path.read_bytes()
        assert r["n_samples"] == imu.count(b"\n") + (not imu.endswith(b"\n")), r["seq_id"]
        contents = logs.read_all(lake / r["log_path"])
        assert {a.name: a.data for a in contents.attachments} == {
            src.imu_path.name: imu, src.vicon_path.name: gt}
        assert r["gt_source"] == (names.GT_TANGO if r["seq_id"] in TANGO else names.GT_VICON)


def test_tango_alignment_and_distances(corpus):
    _, lake, _ = corpus
    rows = {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}
    for seq_id, (lag, dist) in TANGO.items():
        r = rows[seq_id]
        assert r["tango_lag"] == lag and r["tango_r"] > 0.95, r
        assert abs(r["tango_residual"]) < 15
        assert r["distance_m"] == pytest.approx(dist, abs=0.2)
        # measured: 92-100% of the windows find the lag, the Tango covers 91-100% of the IMU
        assert r["tango_agree"] > 0.9 and r["tango_cover"] > 0.9 and r["tango_weak"] is False
    nexus = rows["multi_devices-nexus_5-7"]
    assert nexus["imu_fields"] == "gyro,accel,mag" and nexus["n_samples"] == 18600
    assert rows["handheld-data1-2"]["distance_m"] == pytest.approx(177.2, abs=0.1)
    parts = {k: r["official_part"] for k, r in rows.items() if r["official_part"]}
    assert parts == {"handheld-data1-2": "train", "handheld-data1-3": "train",
                     "running-data1-6": "train", "trolley-data2-1": "train",
                     "trolley-data2-2": "train"}
    assert rows["multi_users-user5-7"]["attachment"] == "handbag"
    assert rows["multi_users-user3-4"]["attachment"] == "pocket"


def test_another_walks_tango_is_refused_every_walks_own_is_not():
    """Every large-scale IMU file against every Tango file (docs/oxiod.md, "Strong, weak and
    incoherent fits"): the 10 own pairs are coherent, the 90 others are not, and the figures
    between them are those the thresholds were set between."""
    root = env_folder(ROOT_ENV, "real OxIOD corpus")
    found = [s for s in oxiod.discover(root).sequences if s.gt_source == names.GT_TANGO]
    assert sorted(s.seq_id for s in found) == sorted(TANGO)
    phones = {s.seq_id: tango.read_phone(s.imu_path) for s in found}
    rows = {s.seq_id: (oxiod.read_csv(s.vicon_path, 9), s.vicon_path) for s in found}
    own, other = [], []
    for a in found:
        for b in found:
            fit = tango.fit(*phones[a.seq_id], *rows[b.seq_id])
            (own if a is b else other).append(fit)
    assert all(f.coherent and f.strong for f in own)
    assert not any(f.coherent for f in other)
    assert min(f.r_turn for f in own) > 0.95  # measured 0.961
    assert max(f.r_turn for f in other) < names.TANGO_STRONG_CORRELATION  # measured 0.831
    assert min(f.agree for f in own) > 0.9 and min(f.cover for f in own) > 0.9  # 0.92, 0.91
    covering = [f.agree for f in other if f.cover >= names.TANGO_MIN_COVER
                and f.window_lags.size >= names.TANGO_MIN_WINDOWS]
    assert len(covering) > 30 and max(covering) < 0.5  # measured 42 pairs, at most 0.46


def test_the_oxiod_split(corpus):
    _, lake, _ = corpus
    splits.make_split(lake, "oxiod", builtin="oxiod")
    import pyarrow.parquet as pq

    labels = pq.read_table(splits.split_path(lake, "oxiod")).to_pylist()
    per_seq: dict[str, set[str]] = {}
    for row in labels:
        per_seq.setdefault(row["seq_id"], set()).add(row["split"])
    assert len(per_seq) == 32 and all(len(v) == 1 for v in per_seq.values())
    assert sum(v == {"val"} for k, v in per_seq.items() if k.startswith(("handheld", "running",
                                                                          "trolley"))) == 1


def test_the_documented_holdout_splits(corpus):
    """docs/splits: one held-out sequence of each placement group (docs/odometry.md), and the
    same with the large-scale sequences out of training."""
    _, lake, _ = corpus
    docs = Path(__file__).resolve().parents[2] / "docs" / "splits"
    held = {"handheld-data1-3", "trolley-data2-2", "multi_users-user3-4", "multi_users-user5-9",
            "multi_devices-iphone_6-5", "large_scale-floor4-5"}
    for name, unused in (("holdout", set()),
                         ("holdout-vicon", set(TANGO) - {"large_scale-floor4-5"})):
        splits.make_split(lake, name, sql_file=docs / f"{name}.sql")
        table, _ = splits.load_split(lake, name)
        by_seq: dict[str, set[str]] = {}
        for s, part in zip(table.column("seq_id").to_pylist(), table.column("split").to_pylist()):
            by_seq.setdefault(s, set()).add(part)
        assert {s for s, p in by_seq.items() if p == {names.SPLIT_TEST}} == held, name
        assert {s for s, p in by_seq.items() if p == {"unused"}} == unused, name
        rest = set(by_seq) - held - unused
        assert rest and all(by_seq[s] == {names.SPLIT_TRAIN, names.SPLIT_VAL} for s in rest), name


def _columns(table, prefix: str, axes: str) -> np.ndarray:
    return np.column_stack([table.column(f"{prefix}_{a}").to_numpy() for a in axes])


def test_the_phones_attitude_on_large_scale_and_the_fit_checked_on_vicon(corpus):
    """Large scale stores the phone's attitude turned onto the Tango's world
    (ingest.carried): the Tango is held 9-19° off the phone's heading on 9 files and -131°
    on floor1-4 (measured). The same fit on the Vicon files, where the marker gives the
    phone's heading: the marker's mounting (172°) found again, the heading within a few
    degrees."""
    _, lake, _ = corpus
    rows = {r["seq_id"]: r for r in tables.read_sequences(lake).to_pylist()}
    for seq_id in TANGO:
        r = rows[seq_id]
        assert r["carried_r"] > 0.35, r  # measured 0.43-0.72
        turn = r["carried_turn_deg"]
        assert (-140 < turn < -120) if seq_id == "large_scale-floor1-4" else (5 < turn < 25), r
    errors = []
    mount = geometry.axis_angle_quat("z", np.radians(names.PHONE_TO_MARKER_YAW_DEG))
    for seq_id, r in rows.items():
        if r["gt_source"] != names.GT_VICON or not r["has_attitude"]:
            continue
        s = pq.read_table(tables.samples_path(lake, seq_id))
        pos, quat = _columns(s, "pos", "xyz"), _columns(s, "quat", "wxyz")
        fit = carried.phone_attitude(_columns(s, "att", "wxyz"), _columns(s, "uacc", "xyz"),
                                     pos, quat)
        off = (fit.turn_deg - names.PHONE_TO_MARKER_YAW_DEG + 180) % 360 - 180
        assert abs(off) < 30, (seq_id, fit.turn_deg)  # measured -9..+8°, the iPhone 5's -28°
        ok = np.isfinite(quat).all(axis=1)
        phone = geometry.quat_mul(geometry.unit(quat[ok]), geometry.quat_conj(mount))
        errors.append(np.degrees(np.abs(geometry.wrap_angle(
            geometry.heading(fit.quat[ok]) - geometry.heading(phone)))))
    assert len(errors) == 21
    e = np.concatenate(errors)
    assert np.median(e) < 10.0 and np.percentile(e, 90) < 25.0  # measured 7.1° and 19.6°
