"""A stand-in estimator that knows how sure it is: the ground truth plus Gaussian noise of a
known sigma, and that sigma as its covariance (scaled by ``shrink``). NOT honest: it reads
the ground truth from the log itself. It is for the tests of the covariance's way from an
``Estimate`` into the logs, the tables and ``eval`` only, never an estimator of the project."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from riotlog.lake import logs
from riotlog.odometry.estimator import Estimate, SequenceInput
from riotlog.schemas import names


class NoisyTruth:
    """Each position the truth plus N(0, sigma²) on x, y and z (seeded per sequence id), its
    covariance ``shrink * sigma² I``; the first sample exact, with a zero covariance (as a
    recursion from the first pose has). Attitudes: the truth's."""

    def __init__(self, version: str = "noisy", sigma: float = 0.3, shrink: float = 1.0,
                 seed: int = 0, with_cov: bool = True) -> None:
        self.version, self.sigma, self.shrink, self.seed = version, sigma, shrink, seed
        self.with_cov = with_cov

    def check(self, seqs: list[SequenceInput]) -> None:
        pass

    def truth(self, s: SequenceInput) -> tuple[np.ndarray, np.ndarray]:
        """The log's ground truth at every sample: interpolated (positions) or the nearest
        (attitudes) where it has none (Tango drop-outs: no metric reads those samples)."""
        t, pos, quat = logs.read_poses(logs.open_bulk(s.log), names.TOPIC_GT_POSE)
        if np.array_equal(t, s.t_ns):
            return pos, quat
        at = np.clip(np.searchsorted(t, s.t_ns), 0, t.shape[0] - 1)
        return np.column_stack([np.interp(s.t_ns, t, pos[:, i]) for i in range(3)]), quat[at]

    def estimate(self, seqs: list[SequenceInput]) -> list[Estimate]:
        out = []
        for s in seqs:
            pos, quat = self.truth(s)
            rng = np.random.default_rng([self.seed, *s.seq_id.encode()])
            noisy = pos + rng.normal(0.0, self.sigma, pos.shape)
            noisy[0] = s.pos0
            cov = np.tile(np.eye(3) * (self.shrink * self.sigma ** 2), (s.n, 1, 1))
            cov[0] = 0.0
            out.append(Estimate(noisy, quat, {"made_by": "tests"},
                                cov if self.with_cov else None))
        return out

    def info(self) -> dict[str, str]:
        return {"method": self.version, "sigma_m": f"{self.sigma:g}", "shrink": f"{self.shrink:g}"}

    def windows(self, seqs: list[SequenceInput]) -> int:
        return 0


def main(argv: list[str]) -> None:
    """``python -m tests.helpers.uncertain LAKE VERSION [SHRINK]``: infer the stand-in into
    every log of LAKE, as ``riotlog infer`` does (for the kill tests' processes)."""
    from riotlog.odometry import infer

    lake = Path(argv[0])
    shrink = float(argv[2]) if len(argv) > 2 else 1.0
    infer.infer(NoisyTruth(argv[1], shrink=shrink), lake,
                log_paths=sorted((lake / names.LAKE_LOGS).glob(f"*{names.LOG_SUFFIX}")))


if __name__ == "__main__":
    main(sys.argv[1:])
