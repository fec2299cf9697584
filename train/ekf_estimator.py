"""``RUN-ekf``: a trained run's window steps fused with the heading filter's sensors in the
extended Kalman filter of :mod:`riotlog.odometry.ekf` (:class:`EkfEstimator`).

Honest as its parts are: the run's recursion (:meth:`RunEstimator.estimate_steps`) and the
filter see each sequence's IMU stream and first pose only. Where the run has no covariance
head (its steps' ``cov`` is None), the filter takes its fixed step covariance
(:attr:`riotlog.odometry.ekf.Noise.fixed_step_xy_m`), and says so.
"""

from __future__ import annotations

from pathlib import Path

from riotlog.odometry import ekf
from riotlog.odometry.estimator import Estimate, SequenceInput
from riotlog.schemas import names
from riotlog.train.estimator import RunEstimator


class EkfEstimator:
    """The filter over ``run``'s window steps; its version is the run's plus
    :data:`names.EKF_SUFFIX`."""

    def __init__(self, run: RunEstimator, *, noise: ekf.Noise = ekf.DEFAULT_NOISE) -> None:
        self.run = run
        self.noise = noise
        self.version = run.version + names.EKF_SUFFIX
        self._step_cov = "network or fixed"

    @classmethod
    def of_lake(cls, lake: Path, run_version: str, **run_options) -> EkfEstimator:
        return cls(RunEstimator(Path(lake), run_version, **run_options))

    def check(self, seqs: list[SequenceInput]) -> None:
        self.run.check(seqs)

    def estimate(self, seqs: list[SequenceInput]) -> list[Estimate]:
        out, kinds = [], set()
        for s, (e, steps) in zip(seqs, self.run.estimate_steps(seqs)):
            f = ekf.filter_sequence(s.t_ns, s.gyro, s.accel, s.mag, s.attitude, s.quat0, s.pos0,
                                    e.pos, steps, field=self.run.field, noise=self.noise)
            kinds.add(f.info["ekf_step_cov"])
            out.append(Estimate(f.pos, f.quat, {**e.info, **f.info}, cov=f.cov))
        self._step_cov = " and ".join(sorted(kinds)) or self._step_cov
        return out

    def info(self) -> dict[str, str]:
        n = self.noise
        cov = (f"{self._step_cov}" + (f" (fixed: {n.fixed_step_xy_m:g} m an axis, "
                                      f"{n.fixed_step_z_m:g} m vertical, a step of "
                                      f"{n.fixed_step_samples} samples)"
                                      if "fixed" in self._step_cov else ""))
        return {**self.run.info(), "method": self.version, names.ESTIMATE_KIND_KEY: names.ESTIMATE_KIND_FILTER, "filter": "ekf",
                "run": self.run.version, "heading": "ekf",
                "heading_updates": (f"magnetometer every {n.mag_every_s:g} s where the field is "
                                    "steady (auto), the gyro alone elsewhere"),
                "step_covariance": cov, **n.info()}

    def windows(self, seqs: list[SequenceInput]) -> int:
        return self.run.windows(seqs)
