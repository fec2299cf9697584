"""Shared fixtures: the real OxIOD sample (when RIOTLOG_OXIOD_SAMPLE names it) and small
OxIOD-format trees written by the tests themselves. The helpers that make them are in
``tests/helpers``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.helpers.raw import SAMPLE_ENV, env_folder, write_pair


def pytest_configure(config):  # type: ignore[no-untyped-def]
    """Under pytest-xdist (``-n auto``: one worker a core) each worker's torch, and the
    commands its tests start, run on one thread: with every worker's thread pool as wide as
    the machine, the cores are oversubscribed (a tiny model's 150 training steps took 77 s
    instead of 4 on two loaded cores)."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        os.environ.setdefault("MKL_NUM_THREADS", "1")
        import torch

        torch.set_num_threads(1)


@pytest.fixture(scope="session")
def oxiod_sample() -> Path:
    return env_folder(SAMPLE_ENV, "real OxIOD sample")


@pytest.fixture
def tiny_tree(tmp_path: Path) -> Path:
    """An OxIOD-format tree with three short sequences, folder names with spaces."""
    root = tmp_path / "Oxford Inertial Odometry Dataset"
    write_pair(root, "handheld/data1", 1, seed=1)
    write_pair(root, "handheld/data1", 2, seed=2)
    write_pair(root, "slow walking/data1", 1, seed=3)
    return root


@pytest.fixture
def one_torch_thread():  # type: ignore[no-untyped-def]
    """Tiny models run faster on one thread, and a loaded machine does not oversubscribe."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def s3_server(tmp_path_factory):  # type: ignore[no-untyped-def]
    """moto's S3 server on 127.0.0.1, one a test process (tests/helpers/s3.py)."""
    from tests.helpers.s3 import S3Server

    server = S3Server(tmp_path_factory.mktemp("s3") / "moto.log")
    yield server
    server.stop()


@pytest.fixture
def s3_lake(s3_server, tmp_path: Path, monkeypatch) -> str:  # type: ignore[no-untyped-def]
    """``s3://BUCKET/lake`` in a fresh bucket, this process's environment (and the commands
    it starts) pointed at the server, the stages' cache in the test's folder."""
    for k, v in s3_server.env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv("RIOTLOG_CACHE", str(tmp_path / "stage-cache"))
    return f"s3://{s3_server.bucket()}/lake"


@pytest.fixture(scope="module")
def ray_cluster(s3_server):  # type: ignore[no-untyped-def]
    """A local Ray cluster of 2 CPUs for a test module (tests/helpers/cluster.py), its workers
    given the S3 server's settings: ``--ray`` in the module's commands joins it."""
    from tests.helpers.cluster import local_cluster

    with local_cluster(s3_server.env):
        yield
