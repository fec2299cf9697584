"""Tiny training runs: a few-second config, and a lake of windows of 20 samples to train
it on."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from riotlog.ingest.pipeline import ingest
from riotlog.lake import splits
from riotlog.train.config import RunConfig, builtin_config
from tests.helpers.raw import write_pair

#: samples a window of the lake make_lake writes, and between two windows' starts
WINDOW, STRIDE = 20, 10


def tiny(kind: str = "riot", **train: float) -> RunConfig:
    """A few-second config: small widths, windows of 20, 1 + 1 epochs unless told; the body
    frame (``<kind>-small-body``), the frame these tests were written for."""
    cfg = builtin_config(f"{kind}-small-body")
    model = dataclasses.replace(cfg.model, window=WINDOW, d_model=16, d_ff=32, gru_hidden=16,
                                attitude=dataclasses.replace(cfg.model.attitude, d_model=8, d_ff=16))
    opts = {"batch_size": 32, "epochs_cycle1": 1, "epochs_cycle2": 1, "epochs_attitude": 0, "device": "cpu"}
    opts.update(train)
    return RunConfig(model, dataclasses.replace(cfg.train, **opts))


def make_lake(folder: Path, n_seq: int = 6) -> Path:
    """``folder/lake``: ``n_seq`` short handheld sequences in windows of ``WINDOW``, split
    ``seq`` (by sequence)."""
    root, lake = folder / "tree", folder / "lake"
    for k in range(1, n_seq + 1):
        write_pair(root, "handheld/data1", k, n=400, seed=k)
    ingest(root, lake, window=WINDOW, stride=STRIDE)
    splits.make_split(lake, "seq", builtin="by-sequence")
    return lake

