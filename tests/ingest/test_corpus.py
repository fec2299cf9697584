"""The real OxIOD corpus (RIOTLOG_OXIOD_ROOT: the 32 sequences in the published layout):
every sequence ingested, every IMU row a sample, both sources attached, distances right,
the Tango alignments as measured (docs/oxiod.md), the oxiod split.

The whole corpus, 32 sequences: about 15 s with --jobs 2 (measured), so no subset.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from riotlog.ingest import oxiod, pipeline
from riotlog.lake import logs, splits, tables
from riotlog.schemas import names
from tests.conftest import ROOT_ENV, env_folder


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
    nexus = rows["multi_devices-nexus_5-7"]
    assert nexus["imu_fields"] == "gyro,accel,mag" and nexus["n_samples"] == 18600
    assert rows["handheld-data1-2"]["distance_m"] == pytest.approx(177.2, abs=0.1)
    parts = {k: r["official_part"] for k, r in rows.items() if r["official_part"]}
    assert parts == {"handheld-data1-2": "train", "handheld-data1-3": "train",
                     "running-data1-6": "train", "trolley-data2-1": "train",
                     "trolley-data2-2": "train"}
    assert rows["multi_users-user5-7"]["attachment"] == "handbag"
    assert rows["multi_users-user3-4"]["attachment"] == "pocket"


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
