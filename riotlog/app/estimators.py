"""Which estimator a name means: a baseline of :mod:`riotlog.odometry.baselines`, or a run
of the lake trained by :mod:`riotlog.train`. The one place that wires the two together."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from riotlog.errors import RiotlogError
from riotlog.odometry import baselines
from riotlog.odometry import infer as odometry_infer
from riotlog.odometry.estimator import Estimator
from riotlog.odometry.heading import ALIGN_FIELD, ALIGN_SELF
from riotlog.schemas import names


def _is_ekf(name: str, lake: Path) -> bool:
    """``RUN-ekf`` names the filter over run RUN where no run has that name itself."""
    return (name.endswith(names.EKF_SUFFIX) and len(name) > len(names.EKF_SUFFIX)
            and not (Path(lake) / names.LAKE_RUNS / name).is_dir())


def estimator_for(name: str, lake: Path, *, passes: int | None = None,
                  device: str = "cpu", alignment: str = ALIGN_FIELD) -> Estimator:
    """The baseline ``name`` (stationary, strapdown, pdr), else the run ``LAKE/runs/<name>/``;
    ``RUN-ekf`` (``names.EKF_SUFFIX``, where no run has that name) the extended Kalman filter
    over run RUN's window steps (:mod:`riotlog.train.ekf_estimator`).

    ``alignment`` (runs): ``field`` uses the magnetic field the run learned, where a sequence
    agrees with it; ``self`` self-aligns every sequence, written as ``NAME-self-aligned``."""
    if name in baselines.BASELINES:
        if alignment != ALIGN_FIELD:
            raise RiotlogError(f"{name}: --alignment is for trained runs; the baselines learn "
                               "nothing and always self-align")
        return baselines.BaselineEstimator(name)
    from riotlog.train.estimator import DEFAULT_PASSES, RunEstimator

    run = name
    ekf = _is_ekf(name, lake)
    if ekf:  # RUN-ekf: the filter over run RUN's window steps
        run = name[: -len(names.EKF_SUFFIX)]
    est = RunEstimator(Path(lake), run, passes=passes or DEFAULT_PASSES, device=device,
                       alignment=alignment)
    if alignment == ALIGN_SELF:
        est.version = run + names.SELF_ALIGNED_SUFFIX
    if ekf:
        from riotlog.train.ekf_estimator import EkfEstimator

        return EkfEstimator(est)
    return est


@dataclass(frozen=True)
class NamedEstimator:
    """:func:`estimator_for`'s arguments, but the lake: an
    :class:`~riotlog.odometry.infer.EstimatorSpec` that each worker of ``infer --ray`` builds
    its estimator from, on its own copy of the lake (a run's files, not its model, travel)."""

    name: str
    passes: int | None = None
    device: str = "cpu"
    alignment: str = ALIGN_FIELD

    def build(self, lake: Path) -> Estimator:
        return estimator_for(self.name, lake, passes=self.passes, device=self.device,
                             alignment=self.alignment)

    def lake_prefixes(self, lake: Path) -> list[str]:
        """``runs/<version>/`` of the run the name means and of its ensemble's members;
        none for a baseline."""
        if self.name in baselines.BASELINES:
            return []
        from riotlog.train import runs

        run = self.name[: -len(names.EKF_SUFFIX)] if _is_ekf(self.name, lake) else self.name
        members = [m.version for m in runs.read_info(Path(lake), run).members]
        return [f"{names.LAKE_RUNS}/{v}/" for v in (run, *members)]


def infer(name: str, lake: Path, *, split: str | None = None, part: str = names.SPLIT_TEST,
          log_paths: list[Path] | None = None, passes: int | None = None, device: str = "cpu",
          priors: str = names.PRIORS_ESTIMATED, alignment: str = ALIGN_FIELD,
          wait: bool = True, ray: str | None = None, jobs: int = 1,
          lake_url: str | None = None, log=print) -> odometry_infer.InferReport:
    """``riotlog infer NAME``: estimate with the estimator ``name`` means, into the logs.

    ``priors`` ``truth`` (not honest): a run fed the ground-truth priors, written as
    ``NAME-truth-priors``. ``ray``, ``jobs``, ``lake_url``: see
    :func:`riotlog.odometry.infer.infer`."""
    if priors not in (names.PRIORS_ESTIMATED, names.PRIORS_TRUTH):
        raise RiotlogError(f"--priors: expected {names.PRIORS_ESTIMATED} or {names.PRIORS_TRUTH}, "
                           f"got {priors!r}")
    return odometry_infer.infer(NamedEstimator(name, passes, device, alignment),
                                Path(lake), split=split, part=part, log_paths=log_paths,
                                truth_priors=priors == names.PRIORS_TRUTH, wait=wait, log=log,
                                ray=ray, jobs=jobs, lake_url=lake_url)
