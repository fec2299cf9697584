"""Raw OxIOD files: small CSV trees the tests write themselves, and the real dataset
folders the environment names."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

SAMPLE_ENV = "RIOTLOG_OXIOD_SAMPLE"


ROOT_ENV = "RIOTLOG_OXIOD_ROOT"


def env_folder(env: str, what: str) -> Path:
    """The folder the environment variable ``env`` names; the test skips, saying why,
    where it is not set or not a folder."""
    value = os.environ.get(env)
    if not value:
        pytest.skip(f"{env} is not set: no {what} to test against")
    path = Path(value)
    if not path.is_dir():
        pytest.skip(f"{env}={value} is not a folder")
    return path


def imu_rows(n: int, seed: int = 0) -> np.ndarray:
    """Plausible OxIOD IMU rows (n, 16): phone flat, screen up, a little noise."""
    rng = np.random.default_rng(seed)
    rows = np.zeros((n, 16))
    rows[:, 0] = 1.4955e11
    rows[:, 1:4] = rng.normal(0, 0.01, (n, 3))
    rows[:, 4:7] = rng.normal(0, 0.05, (n, 3))
    rows[:, 7:10] = [0.0, 0.0, -1.0]
    rows[:, 10:13] = rng.normal(0, 0.02, (n, 3))
    rows[:, 13:16] = [20.0, -5.0, -40.0] + rng.normal(0, 0.3, (n, 3))
    return rows


def vicon_rows(n: int, seed: int = 0) -> np.ndarray:
    """Plausible Vicon rows (n, 9): a slow walk along x at 1 m height."""
    rng = np.random.default_rng(seed + 1)
    rows = np.zeros((n, 9))
    rows[:, 0] = 1.4955e11
    rows[:, 1] = 55308 + np.arange(n)
    rows[:, 2] = np.linspace(0, n / 100.0, n)
    rows[:, 3] = 1.5 + rng.normal(0, 0.001, n)
    rows[:, 4] = 1.0
    rows[:, 5:9] = [0.0, 0.0, 0.0, 1.0]
    return rows


def write_rows(path: Path, rows: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",".join(f"{v:.5g}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_pair(root: Path, rel: str, k: int, n: int = 300, seed: int = 0) -> tuple[Path, Path]:
    syn = root / rel / "syn"
    return (write_rows(syn / f"imu{k}.csv", imu_rows(n, seed)),
            write_rows(syn / f"vi{k}.csv", vicon_rows(n, seed)))
