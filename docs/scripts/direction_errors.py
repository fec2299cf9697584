"""Split a version's 1 s direction error into the heading's and the network's part.

    python docs/scripts/direction_errors.py LAKE VERSION SEQ_ID [SEQ_ID ...]

For each sequence: the ratio of estimated to true distance over 1 s steps, the median
signed angle between the estimated and the true 1 s displacement, the median signed heading
error of the estimate's attitude (its twist about z against the ground truth's), and the
rest (direction less heading at the step's start): what the network's walking direction
relative to the phone adds. Steps of less than 0.5 m are left out. Reads the estimates
table and the log's ground truth (docs/odometry.md, "Where the models' room ATE comes from").
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from riotlog import geometry
from riotlog.lake import logs
from riotlog.schemas import names

STEP = 100  # samples: 1 s at 100 Hz


def _sorted(table, cols):
    o = np.argsort(table.column("t_ns").to_numpy(), kind="stable")
    return np.column_stack([table.column(c).to_numpy() for c in cols])[o]


def main(lake: Path, version: str, seq_ids: list[str]) -> None:
    print(f"{'sequence':28s} {'dist ratio':>10s} {'direction':>9s} {'heading':>8s} "
          f"{'network (p10, p90)':>22s}")
    for sid in seq_ids:
        e = pq.read_table(lake / "tables" / "estimates" / version / f"{sid}.parquet")
        est = _sorted(e, ["pos_x", "pos_y"])
        q = _sorted(e, ["quat_w", "quat_x", "quat_y", "quat_z"])
        t, gp, gq = logs.decode_poses(logs.read_all(lake / "logs" / f"{sid}.mcap")
                                      .topic(names.TOPIC_GT_POSE))
        o = np.argsort(t, kind="stable")
        gp, gq = gp[o], gq[o]
        he = np.degrees(geometry.wrap_angle(geometry.heading(q) - geometry.heading(gq)))
        de, dg = est[STEP:] - est[:-STEP], gp[STEP:, :2] - gp[:-STEP, :2]
        ng = np.linalg.norm(dg, axis=1)
        m = ng > 0.5
        ang = np.degrees(np.angle((de[:, 0] + 1j * de[:, 1])[m] / (dg[:, 0] + 1j * dg[:, 1])[m]))
        net = (ang - he[:-STEP][m] + 180.0) % 360.0 - 180.0
        ratio = np.linalg.norm(de, axis=1)[m].sum() / ng[m].sum()
        print(f"{sid:28s} {ratio:10.2f} {np.median(ang):9.1f} {np.median(he):8.1f} "
              f"{np.median(net):8.1f} ({np.percentile(net, 10):5.1f}, {np.percentile(net, 90):5.1f})")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__.strip().splitlines()[2].strip())
    main(Path(sys.argv[1]), sys.argv[2], sys.argv[3:])
