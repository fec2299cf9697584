"""An ensemble of runs as one model: :class:`Ensemble`.

``riotlog train --seeds N --name NAME`` trains N member runs ``NAME-s1`` .. ``NAME-sN``
(one config, seeds ``train.seed + i - 1``; see :func:`riotlog.train.trainer.train_run`)
and then writes ``LAKE/runs/NAME/run.json`` with the members listed in its ``ensemble``
field (:class:`riotlog.schemas.runinfo.EnsembleMember`: version, seed, sha256 of the
member's best.pt), no weights of its own. :func:`riotlog.train.runs.load_run` gives, for
such a run, an :class:`Ensemble` of the members' models, built by :func:`from_members`,
which refuses members that would not see the same windows: window, stride, features, input
frame and learned magnetic field must be the ensemble's.

Inference (:mod:`riotlog.train.estimator`) treats it as any model: each window's inputs
and priors go to every member, and the ensemble's ``"pos"`` is the members' mean, so the
recursion chains the members' averaged displacements, window by window, with the
ensemble's own estimates as the priors of every member.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from riotlog.errors import RiotlogError
from riotlog.schemas.runinfo import RunInfo
from riotlog.train.data import NormStats

#: the run.json fields every member must share with the ensemble: they decide which windows
#: a member sees and how its inputs are framed
SHARED_FIELDS = ("window", "stride", "features", "input_frame", "magnetic_field")


class Ensemble(nn.Module):
    """``members`` run on the same inputs and priors; ``forward`` returns

    * ``"pos"`` (B, T, 3): the members' mean;
    * ``"pos_var"`` (B, T, 3), m²: the variance over the members (the mean squared deviation
      from their mean, the mixture's spread) plus the mean of the members' own ``"pos_var"``
      over the members that return one: the variance of the equal mixture of the members;
    * ``"member_pos"`` (M, B, T, 3): each member's ``"pos"``, for the spread of whole
      trajectories (:func:`riotlog.train.estimator.recursive_estimate`'s ``members``).

    ``norms``: each member's input standardisation. The inputs come standardised with the
    first member's (the ensemble's ``norm``, what :func:`~riotlog.train.runs.load_run`
    returns); a member whose statistics differ gets them re-standardised with its own,
    ``x_i = x * std_0 / std_i + (mean_0 - mean_i) / std_i``, so every member sees its inputs
    as in its training.
    """

    def __init__(self, members: Sequence[nn.Module], norms: Sequence[NormStats] | None = None,
                 versions: Sequence[str] = ()) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = nn.ModuleList(members)
        self.versions = tuple(versions)
        self._remap: list[bool] = []
        if norms is not None:
            if len(norms) != len(members):
                raise ValueError(f"{len(members)} members, {len(norms)} norms")
            mean0, std0 = torch.tensor(norms[0].mean), torch.tensor(norms[0].std)
            for i, n in enumerate(norms):
                mean, std = torch.tensor(n.mean), torch.tensor(n.std)
                if mean.shape != mean0.shape:
                    raise ValueError(f"member {i + 1}: {mean.numel()} features, member 1 "
                                     f"{mean0.numel()}")
                self.register_buffer(f"scale{i}", std0 / std, persistent=False)
                self.register_buffer(f"shift{i}", (mean0 - mean) / std, persistent=False)
                self._remap.append(not (torch.equal(mean, mean0) and torch.equal(std, std0)))
        else:
            self._remap = [False] * len(members)

    def __len__(self) -> int:
        return len(self.members)

    def _inputs(self, i: int, imu: Tensor) -> Tensor:
        if not self._remap[i]:
            return imu
        scale, shift = getattr(self, f"scale{i}"), getattr(self, f"shift{i}")
        return imu * scale.to(imu.dtype) + shift.to(imu.dtype)

    def forward(self, imu: Tensor, prior: Tensor) -> dict[str, Tensor]:
        outs = [m(self._inputs(i, imu), prior) for i, m in enumerate(self.members)]
        pos = torch.stack([o["pos"] for o in outs])  # (M, B, T, 3)
        mean = pos.mean(dim=0)  # (B, T, 3)
        var = (pos - mean).square().mean(dim=0)  # (B, T, 3)
        own = [o["pos_var"] for o in outs if "pos_var" in o]
        if own:
            var = var + torch.stack(own).mean(dim=0)
        return {"pos": mean, "pos_var": var, "member_pos": pos}


def from_members(version: str, members: Sequence[tuple[nn.Module, RunInfo, NormStats]],
                 info: RunInfo) -> Ensemble:
    """The :class:`Ensemble` of ``members`` (``load_run``'s triples, in the order of
    ``info.members``), refusing in one line a member that does not share
    :data:`SHARED_FIELDS` with the ensemble's record ``info`` (run ``version``)."""
    names_ = [m.version for m in info.members]
    for name, (_, minfo, norm) in zip(names_, members):
        for key in SHARED_FIELDS:
            mine, theirs = getattr(minfo, key), getattr(info, key)
            if mine != theirs:
                raise RiotlogError(f"ensemble {version}: member {name} has {key} {_short(mine)}, "
                                   f"the ensemble {_short(theirs)}: its members must share "
                                   f"{', '.join(SHARED_FIELDS)}")
        if norm.features != members[0][2].features:
            raise RiotlogError(f"ensemble {version}: member {name} standardises features "
                               f"{norm.features!r}, member {names_[0]} {members[0][2].features!r}")
    return Ensemble([m for m, _, _ in members], [n for _, _, n in members], names_)


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


__all__ = ["SHARED_FIELDS", "Ensemble", "from_members"]
