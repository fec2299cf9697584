"""riotlog.eval.export: TUM text reads back to the poses of the log, exactly."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from riotlog.eval import export
from riotlog.lake import logs
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.schemas import names
from tests.helpers.raw import write_pair

N = 1200
LINE = re.compile(r"^\d+\.\d{9}( \S+){7}$")


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("export")
    write_pair(base / "root", "handheld/data1", 1, n=N)
    pipeline.ingest(base / "root", base / "lake")
    path = base / "lake" / "logs" / "handheld-data1-1.mcap"
    t, gt, _ = logs.decode_poses(logs.read_all(path).topic(names.TOPIC_GT_POSE))
    rng = np.random.default_rng(0)
    pos = gt + rng.normal(0, 0.3, gt.shape)
    q = rng.normal(size=(N, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    logs.write_estimates(logs.read_all(path), "model-1", t, pos, q, {"run": "test"})
    return path


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lines = path.read_text().splitlines()
    assert all(LINE.match(line) for line in lines), lines[0]
    t = np.array([int(line.split(" ", 1)[0].replace(".", "")) for line in lines], dtype=np.int64)
    v = np.loadtxt(path, dtype=np.float64)
    return t, v[:, 1:4], v[:, [7, 4, 5, 6]]  # qx qy qz qw -> w x y z


@pytest.mark.parametrize("version, topic", [(names.EXPORT_GT, names.TOPIC_GT_POSE),
                                            ("model-1", names.topic_est_pose("model-1"))],
                         ids=["gt", "version"])
def test_tum_round_trip(log, tmp_path, version, topic):
    out = tmp_path / f"{version}.tum"
    assert export.export_tum(log, version, out) == N
    t, pos, quat = read_tum(out)
    want_t, want_pos, want_quat = logs.decode_poses(logs.read_all(log).topic(topic))
    np.testing.assert_array_equal(t, want_t)
    np.testing.assert_array_equal(pos, want_pos)
    np.testing.assert_array_equal(quat, want_quat)
    # seconds of the log's clock (the recording's unix time), 10 ms apart
    second = out.read_text().splitlines()[1].split(" ", 1)[0]
    assert second == f"{want_t[1] // names.NS_PER_S}.{want_t[1] % names.NS_PER_S:09d}"
    assert want_t[1] - want_t[0] == names.SYN_PERIOD_NS and want_t[0] > 0
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


def test_a_missing_version_lists_the_versions_the_log_has(log, tmp_path):
    with pytest.raises(RiotlogError) as e:
        export.export_tum(log, "riot", tmp_path / "x.tum")
    msg = str(e.value)
    assert "\n" not in msg and log.name in msg
    assert "has versions: model-1 (and 'gt', the ground truth)" in msg
    assert not (tmp_path / "x.tum").exists()
