"""riotlog.train.data: windows of a split -> tensors, against pyarrow's own reading of the
samples tables' rows each window starts at; batching, shuffling, ranks; normalisation from the train windows only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch
from riotlog.ingest.pipeline import ingest
from riotlog.schemas import names
from riotlog.train.data import (
    NormStats,
    WindowLoader,
    feature_names,
    model_inputs,
    n_features,
    part_labels,
    read_windows,
    shift_prior,
)

from riotlog.lake import splits
from riotlog.lake import tables
from riotlog.errors import RiotlogError
from tests.helpers.raw import imu_rows, vicon_rows, write_pair, write_rows

WINDOW, STRIDE = 20, 10
SCALED_SEQ = "handheld-data1-6"  #: its IMU is 10 x the others', and it is the only val sequence
CUSTOM_SQL = (f"SELECT seq_id, CASE WHEN seq_id = '{SCALED_SEQ}' THEN 'val' "
              "WHEN seq_id = 'handheld-data1-5' THEN 'test' ELSE 'train' END AS split FROM sequences")


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six sequences of 400 rows, windows of 20 every 10; sequence 6 has a 10 x larger IMU."""
    tmp = tmp_path_factory.mktemp("data")
    root, lake = tmp / "tree", tmp / "lake"
    for k in range(1, 6):
        write_pair(root, "handheld/data1", k, n=400, seed=k)
    rows = imu_rows(400, seed=6)
    rows[:, 1:] *= 10.0
    write_rows(root / "handheld/data1/syn/imu6.csv", rows)
    write_rows(root / "handheld/data1/syn/vi6.csv", vicon_rows(400, seed=6))
    ingest(root, lake, window=WINDOW, stride=STRIDE)
    splits.make_split(lake, "seq", builtin="by-sequence")
    splits.make_split(lake, "custom", sql=CUSTOM_SQL)
    return lake


def labels_of(lake: Path, name: str) -> pa.Table:
    return splits.load_split(lake, name)[0]


def pyarrow_rows(lake: Path, seq_id: str, win: int, column: str) -> np.ndarray:
    """One window's values as pyarrow's plain reading gives them (Python lists): the window's
    start from its windows table, then that many rows of the samples table from there."""
    w = pq.read_table(tables.windows_path(lake, seq_id))
    row = w.filter(pc.equal(w.column("win"), win))
    assert row.num_rows == 1
    start = row.column("start")[0].as_py()
    cols = tables.WINDOW_VALUES[column]
    rows = pq.read_table(tables.samples_path(lake, seq_id), columns=list(cols)).slice(start, WINDOW)
    assert rows.num_rows == WINDOW
    return np.array([[r[c] for c in cols] for r in rows.to_pylist()], dtype=np.float32)


def test_windows_table_says_where_each_window_starts(lake: Path) -> None:
    w = pq.read_table(tables.windows_path(lake, "handheld-data1-1"))
    assert w.column_names == ["seq_id", "win", "start", "t0_ns", "n_flagged"]
    assert w.schema.metadata[b"window"] == str(WINDOW).encode()
    assert w.column("start").to_pylist() == list(range(0, 400 - WINDOW + 1, STRIDE))  # full ones
    t = pq.read_table(tables.samples_path(lake, "handheld-data1-1"), columns=["t_ns"])
    assert w.column("t0_ns").to_pylist() == [t.column("t_ns")[i].as_py()
                                              for i in w.column("start").to_pylist()]


def test_a_samples_table_shorter_than_its_windows_is_refused(lake: Path, tmp_path: Path) -> None:
    import shutil

    copy = tmp_path / "lake"
    shutil.copytree(lake, copy)
    path = tables.samples_path(copy, "handheld-data1-1")
    t = pq.read_table(path)
    pq.write_table(t.slice(0, 300), path)
    with pytest.raises(RiotlogError, match="fewer than window"):
        read_windows(copy, labels_of(copy, "seq"), names.SPLIT_TRAIN)


def test_read_windows_equals_pyarrow_reading_for_the_labels(lake: Path) -> None:
    labels = labels_of(lake, "seq")
    ws = read_windows(lake, labels, names.SPLIT_TRAIN, quat=True)
    want = part_labels(labels, names.SPLIT_TRAIN)
    assert len(ws) == want.num_rows > 0
    assert ws.seq_id.tolist() == want.column("seq_id").to_pylist()
    assert ws.win.tolist() == want.column("win").to_pylist()
    for i in range(len(ws)):
        seq, win = str(ws.seq_id[i]), int(ws.win[i])
        np.testing.assert_array_equal(ws.inputs[i], pyarrow_rows(lake, seq, win, "imu"))
        np.testing.assert_array_equal(ws.pos[i], pyarrow_rows(lake, seq, win, "pos"))
        np.testing.assert_array_equal(ws.quat[i], pyarrow_rows(lake, seq, win, "quat"))  # type: ignore[index]
    assert set(ws.seq_id.tolist()).isdisjoint(part_labels(labels, names.SPLIT_VAL).column("seq_id").to_pylist())


def test_batches_equal_the_tables_rows(lake: Path) -> None:
    labels = labels_of(lake, "seq")
    ws = read_windows(lake, labels, names.SPLIT_TRAIN)
    loader = WindowLoader(ws, 16, shuffle=True, seed=3)
    batch = next(iter(loader.batches(0)))
    assert batch.inputs.shape == (16, WINDOW, 9) and batch.pos.shape == (16, WINDOW, 3)
    assert batch.index.tolist() == loader.order(0)[:16].tolist()
    for j, i in enumerate(batch.index.tolist()):
        seq, win = str(ws.seq_id[i]), int(ws.win[i])
        np.testing.assert_array_equal(batch.inputs[j].numpy(), pyarrow_rows(lake, seq, win, "imu"))
        np.testing.assert_array_equal(batch.pos[j].numpy(), pyarrow_rows(lake, seq, win, "pos"))


def test_every_window_once_an_epoch_and_a_seeded_shuffle(lake: Path) -> None:
    ws = read_windows(lake, labels_of(lake, "seq"), names.SPLIT_TRAIN)
    loader = WindowLoader(ws, 10, shuffle=True, seed=7)

    def seen(epoch: int, ld: WindowLoader = loader) -> list[int]:
        return torch.cat([b.index for b in ld.batches(epoch)]).tolist()

    e0, e1 = seen(0), seen(1)
    assert sorted(e0) == sorted(e1) == list(range(len(ws)))
    assert e0 != e1
    assert e0 == seen(0, WindowLoader(ws, 10, shuffle=True, seed=7))
    assert e0 != seen(0, WindowLoader(ws, 10, shuffle=True, seed=8))
    assert seen(0, WindowLoader(ws, 10, shuffle=False)) == list(range(len(ws)))
    sizes = [len(b) for b in loader.batches(0)]
    assert len(sizes) == len(loader) == -(-len(ws) // 10)


def test_drop_last(lake: Path) -> None:
    ws = read_windows(lake, labels_of(lake, "seq"), names.SPLIT_TRAIN)
    assert len(ws) % 16 != 0
    sizes = [len(b) for b in WindowLoader(ws, 16, shuffle=True, drop_last=True).batches(0)]
    assert sizes == [16] * (len(ws) // 16)


def test_ranks_take_alternate_batches_the_same_number_each(lake: Path) -> None:
    ws = read_windows(lake, labels_of(lake, "seq"), names.SPLIT_TRAIN)
    b = 16
    n_batches = -(-len(ws) // b)
    ranks = [WindowLoader(ws, b, shuffle=True, seed=1, rank=r, world=3) for r in range(3)]
    got = [[bt.index.tolist() for bt in ld.batches(2)] for ld in ranks]
    assert len({len(g) for g in got}) == 1 and len(got[0]) == n_batches // 3
    order = ranks[0].order(2)
    for r in range(3):
        for k, idx in enumerate(got[r]):
            i = 3 * k + r  # batch i of the epoch goes to rank i % world
            assert idx == order[i * b:(i + 1) * b].tolist()
    uneven = [WindowLoader(ws, b, shuffle=False, rank=r, world=3, even=False) for r in range(3)]
    assert sum(len(ld) for ld in uneven) == n_batches  # evaluation sees every window


def test_norm_stats_come_from_the_train_windows_only(lake: Path) -> None:
    labels = labels_of(lake, "custom")
    train = read_windows(lake, labels, names.SPLIT_TRAIN)
    val = read_windows(lake, labels, names.SPLIT_VAL)
    assert set(val.seq_id.tolist()) == {SCALED_SEQ} and SCALED_SEQ not in train.seq_id.tolist()
    norm = NormStats.from_windows(train)
    flat = train.inputs.reshape(-1, 9).astype(np.float64)
    np.testing.assert_allclose(norm.mean, flat.mean(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(norm.std, flat.std(axis=0), rtol=1e-9)
    both = np.concatenate([flat, val.inputs.reshape(-1, 9)])
    assert np.all(np.asarray(norm.std) < 0.5 * both.std(axis=0))  # val's scale did not leak in
    x = norm.apply(torch.from_numpy(train.inputs))
    assert abs(float(x.mean())) < 1e-4 and float(x.std()) == pytest.approx(1.0, abs=1e-3)
    assert NormStats.from_dict(norm.to_dict()) == norm
    assert norm.to_dict()["names"] == feature_names("imu9")


def test_model_inputs_are_window_relative_with_shifted_priors(lake: Path) -> None:
    ws = read_windows(lake, labels_of(lake, "seq"), names.SPLIT_TRAIN)
    norm = NormStats.from_windows(ws)
    batch = next(iter(WindowLoader(ws, 8, shuffle=True, seed=0).batches(0)))
    inp = model_inputs(batch, norm)
    torch.testing.assert_close(inp.target, batch.pos - batch.pos[:, :1])
    assert torch.all(inp.target[:, 0] == 0) and torch.all(inp.prior[:, 0] == 0)
    torch.testing.assert_close(inp.prior[:, 1:], inp.target[:, :-1])
    mean, std = torch.tensor(norm.mean), torch.tensor(norm.std)
    torch.testing.assert_close(inp.imu, ((batch.inputs - mean) / std).float())
    assert torch.equal(shift_prior(torch.ones(2, 3, 3))[:, 0], torch.zeros(2, 3))


def test_imu9_plus_attitude_features(lake: Path) -> None:
    labels = labels_of(lake, "seq")
    ws = read_windows(lake, labels, names.SPLIT_TRAIN, features=names.FEATURES_IMU9_ATT)
    assert n_features(names.FEATURES_IMU9_ATT) == 13 == ws.inputs.shape[2]
    i = 5
    np.testing.assert_array_equal(ws.inputs[i, :, :9], pyarrow_rows(lake, str(ws.seq_id[i]), int(ws.win[i]), "imu"))
    np.testing.assert_array_equal(ws.inputs[i, :, 9:], pyarrow_rows(lake, str(ws.seq_id[i]), int(ws.win[i]), "att"))
    with pytest.raises(RiotlogError, match="unknown input feature set"):
        read_windows(lake, labels, names.SPLIT_TRAIN, features="imu12")  # imu6 is a feature set now


def test_a_window_missing_from_the_table_is_a_one_line_error(lake: Path) -> None:
    labels = labels_of(lake, "seq")
    extra = pa.table({"seq_id": ["handheld-data1-1"], "win": pa.array([999], labels.schema.field("win").type),
                      "start": pa.array([9990], labels.schema.field("start").type),
                      "split": [names.SPLIT_TRAIN]})
    bad = pa.concat_tables([labels.select(["seq_id", "win", "start", "split"]),
                            extra.cast(labels.select(["seq_id", "win", "start", "split"]).schema)])
    with pytest.raises(RiotlogError, match="no window 999") as e:
        read_windows(lake, bad, names.SPLIT_TRAIN)
    assert "\n" not in str(e.value)


def test_a_window_that_starts_elsewhere_than_the_split_says_is_a_one_line_error(
        lake: Path) -> None:
    labels = part_labels(labels_of(lake, "seq"), names.SPLIT_TRAIN)
    start = labels.column("start").to_numpy().copy()
    start[3] += 1
    moved = labels.set_column(2, "start", pa.array(start, labels.schema.field("start").type))
    moved = moved.append_column("split", pa.array([names.SPLIT_TRAIN] * moved.num_rows))
    with pytest.raises(RiotlogError, match=r"starts at sample \d+, but the split says \d+; "
                                           "the lake changed") as e:
        read_windows(lake, moved, names.SPLIT_TRAIN)
    assert "\n" not in str(e.value)


def test_an_empty_part_reads_as_no_windows(lake: Path) -> None:
    ws = read_windows(lake, labels_of(lake, "seq"), "nothing-labelled-so")
    assert len(ws) == 0
    with pytest.raises(RiotlogError, match="no nothing-labelled-so windows"):
        NormStats.from_windows(ws)
