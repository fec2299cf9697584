"""Split a version's error into the heading's part and the network's part.

    python docs/scripts/direction_errors.py LAKE VERSION SEQ_ID [SEQ_ID ...]

For each sequence, over 1 s steps: the ratio of estimated to true distance, the median
signed angle between the estimated and the true displacement, the median signed heading
error of the estimate's attitude (its twist about z against the ground truth's), and the
rest (direction less heading at the step's start): what the network's walking direction
relative to the phone adds. Steps of less than 0.5 m are left out.

Then three ATEs (m), each sample's displacement turned about z by a heading difference and
integrated from the first pose:

- ``est``: the version as it is;
- ``truth+est heading``: the TRUE path turned by this version's heading error, what its
  heading source alone costs with a perfect network (not a floor: a network's own errors can
  cancel part of it);
- ``est+true heading``: the version's path turned by the opposite, its heading error taken
  away: what the network alone costs.

Reads the estimates table and the log's ground truth (docs/odometry.md, "Where the models'
room ATE comes from"). Not honest by design: it is an analysis of errors, not an estimate.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from riotlog import geometry
from riotlog.eval import metrics
from riotlog.lake import logs
from riotlog.schemas import names

STEP = 100  # samples: 1 s at 100 Hz


def _sorted(table, cols):
    o = np.argsort(table.column("t_ns").to_numpy(), kind="stable")
    return np.column_stack([table.column(c).to_numpy() for c in cols])[o]


def _turned(path: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(n, 2) ``path``'s sample displacements turned by ``angle`` (n,) rad, from its first point."""
    d = np.diff(path, axis=0)
    z = (d[:, 0] + 1j * d[:, 1]) * np.exp(1j * angle[:-1])
    p = np.concatenate([[0], np.cumsum(z)]) + (path[0, 0] + 1j * path[0, 1])
    return np.column_stack([p.real, p.imag])


def main(lake: Path, version: str, seq_ids: list[str]) -> None:
    print(f"{'sequence':28s} {'dist ratio':>10s} {'direction':>9s} {'heading':>8s} "
          f"{'network (p10, p90)':>22s} | ATE {'est':>5s} {'truth+est heading':>17s} "
          f"{'est+true heading':>16s} {'stationary':>10s}")
    for sid in seq_ids:
        e = pq.read_table(lake / "tables" / "estimates" / version / f"{sid}.parquet")
        te = np.sort(e.column("t_ns").to_numpy(), kind="stable")
        est = _sorted(e, ["pos_x", "pos_y"])
        q = _sorted(e, ["quat_w", "quat_x", "quat_y", "quat_z"])
        t, gp, gq = logs.decode_poses(logs.read_all(lake / "logs" / f"{sid}.mcap")
                                      .topic(names.TOPIC_GT_POSE))
        o = np.argsort(t, kind="stable")
        t, gp, gq = t[o], gp[o], gq[o]
        if not np.array_equal(t, te):  # the estimate's samples, the ground truth's nearest
            i = np.clip(np.searchsorted(t, te), 0, len(t) - 1)
            gp, gq = gp[i], gq[i]
        err = geometry.wrap_angle(geometry.heading(q) - geometry.heading(gq))
        he = np.degrees(err)
        de, dg = est[STEP:] - est[:-STEP], gp[STEP:, :2] - gp[:-STEP, :2]
        ng = np.linalg.norm(dg, axis=1)
        m = ng > 0.5
        ang = np.degrees(np.angle((de[:, 0] + 1j * de[:, 1])[m] / (dg[:, 0] + 1j * dg[:, 1])[m]))
        net = (ang - he[:-STEP][m] + 180.0) % 360.0 - 180.0
        ratio = np.linalg.norm(de, axis=1)[m].sum() / ng[m].sum()
        g2 = gp[:, :2]
        ates = (metrics.ate(est, g2), metrics.ate(_turned(g2, err), g2),
                metrics.ate(_turned(est, -err), g2), metrics.ate(np.repeat(g2[:1], len(g2), 0), g2))
        print(f"{sid:28s} {ratio:10.2f} {np.median(ang):9.1f} {np.median(he):8.1f} "
              f"{np.median(net):8.1f} ({np.percentile(net, 10):5.1f}, {np.percentile(net, 90):5.1f})"
              f" | {ates[0]:9.2f} {ates[1]:17.2f} {ates[2]:16.2f} {ates[3]:10.2f}")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__.strip().splitlines()[2].strip())
    main(Path(sys.argv[1]), sys.argv[2], sys.argv[3:])
