"""The attitude a run and a baseline write is in the ground truth's terms: on a real trolley
sequence its heading follows the Vicon's, so a viewer's arrow points where the ground
truth's does (not 180° away, the phone-to-marker rotation). Needs the real OxIOD sample."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from riotlog.ingest import pipeline
from riotlog.schemas import names
from riotlog.train import trainer

from riotlog.app import estimators
from riotlog.eval import metrics
from riotlog.lake import logs, splits

SEQ = "trolley-data2-1"
#: a tiny run of the default (level-frame) kind: its heading comes from the heading
#: source, which the network does not change, so one epoch is enough
TINY_LEVEL = {"model": {"kind": "gru", "gru_hidden": 16, "gru_layers": 1, "n_features": 6},
              "train": {"epochs_cycle1": 1, "epochs_cycle2": 0, "batch_size": 64,
                        "input_frame": "level", "features": "imu6"}}
SPLIT = (f"select seq_id, win, case when seq_id = '{SEQ}' then 'test' when win % 5 = 0 "
         "then 'val' else 'train' end as split from windows")


@pytest.fixture(scope="module")
def log(oxiod_sample: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("heading")
    syn = base / "root" / "trolley" / "data2" / "syn"
    syn.mkdir(parents=True)
    for name in ("imu1.csv", "vi1.csv", "imu2.csv", "vi2.csv"):
        (syn / name).symlink_to(oxiod_sample / "trolley" / "data2" / "syn" / name)
    lake = base / "lake"
    pipeline.ingest(base / "root", lake)
    splits.make_split(lake, "trolley", sql=SPLIT)
    cfg = base / "tiny.json"
    cfg.write_text(json.dumps(TINY_LEVEL))
    trainer.train_run(lake, "trolley", "gru", config=cfg, name="tiny-level", log=None)
    path = lake / names.LAKE_LOGS / f"{SEQ}.mcap"
    for version in ("tiny-level", "pdr"):
        estimators.infer(version, lake, log_paths=[path], log=None)
    return path


@pytest.mark.parametrize("version", ["tiny-level", "pdr"])
def test_the_written_heading_follows_the_vicon_heading(log: Path, version: str) -> None:
    c = logs.read_all(log)
    t_gt, _, q_gt = logs.decode_poses(c.topic(names.TOPIC_GT_POSE))
    t, _, q = logs.decode_poses(c.topic(names.topic_est_pose(version)))
    np.testing.assert_array_equal(t, t_gt)  # on the log's clock, every sample
    err = metrics.heading_errors(q, q_gt)
    # measured: 2-4° median on the trolley; 180° would be the phone's own frame, unturned
    assert np.nanmedian(err) < 15 and np.nanpercentile(err, 90) < 30
    # and the transform the 3D panel draws the label with is the same attitude
    tf = c.topic(names.topic_est_tf(version))
    from riotlog.schemas import channels as ch

    decode = ch.decoder(tf.schema.name, tf.schema.data)
    first = decode(tf.data[0])
    r = first.rotation
    np.testing.assert_allclose([r.w, r.x, r.y, r.z], q[0], atol=1e-12)
