"""The self-attention weights of a run's encoders, on the windows of an honest inference.

A window's weights are taken on the very inputs recursive inference gives the model
(:class:`riotlog.train.estimator.RunEstimator`: the IMU in the run's input frame,
standardised, and the position priors the model estimated itself), on the last refinement
pass of that window, the one whose output is kept. Inference runs over the whole sequence
from its first pose, as ``riotlog infer`` does; the chosen windows' inputs are recorded on
the way.

Networks: RIOT has one encoder (``position``); ARIOT has two, its attitude network's
(``attitude``, over the IMU alone) and its position network's (``position``, over the IMU,
the attitude network's quaternions and the priors): both are returned. The GRU has no
attention: asking for it is an error that says so.

A map ``(L, H, T, T)`` a network: layer, head, query step, key step; each row sums to 1;
a causal encoder's weights above the diagonal are 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from riotlog.schemas import names
from riotlog.schemas.runinfo import RunInfo
from riotlog.train.estimator import RunEstimator, _starts

from riotlog.errors import RiotlogError
from riotlog.odometry.infer import read_sequence

NETWORK_POSITION = "position"
NETWORK_ATTITUDE = "attitude"


@dataclass(frozen=True)
class WindowAttention:
    """The encoders' self-attention of one window of a sequence."""

    seq_id: str
    window: int  #: the window's index in the inference's sliding windows
    start: int  #: its first sample
    t_ns: int  #: the time of its first sample, ns (the log's clock)
    maps: dict[str, np.ndarray]  #: network -> (L, H, T, T) float32
    t_s: float = 0.0  #: the time of its first sample from the sequence's first, s


def encoder_attention(net, enc_in) -> np.ndarray:
    """(B, L, H, T, T): the self-attention weights of every encoder layer of an
    :class:`riotlog.train.models.EncoderDecoder` on ``enc_in`` (B, T, n_enc_in), in eval mode
    (no dropout), as its forward pass computes them."""
    import torch

    with torch.no_grad():
        x = net.enc_embed(enc_in)  # (B, T, C)
        out = []
        for layer in net.encoder:
            out.append(layer.self_attn.weights(x, x, net.causal_encoder))  # (B, H, T, T)
            x = layer(x, net.causal_encoder)  # (B, T, C)
    return torch.stack(out, dim=1).float().cpu().numpy()


def model_attention(model, imu, prior) -> dict[str, np.ndarray]:
    """Network name -> (B, L, H, T, T) for a RIOT or an ARIOT on one batch of inputs."""
    import torch
    from riotlog.train.models import ARIOT, RIOT

    if isinstance(model, RIOT):
        return {NETWORK_POSITION: encoder_attention(model.net, torch.cat([imu, prior], dim=-1))}
    if isinstance(model, ARIOT):
        with torch.no_grad():
            quat = model.attitude(imu)  # (B, T, 4)
        return {NETWORK_ATTITUDE: encoder_attention(model.attitude.net, imu),
                NETWORK_POSITION: encoder_attention(model.position,
                                                    torch.cat([imu, quat, prior], dim=-1))}
    raise RiotlogError(f"{type(model).__name__}: no self-attention to show")


class _Recorder:
    """Stands in for the model during one sequence's recursive inference: passes every call
    through and, on the last pass of each wanted window, keeps its attention maps.

    :func:`riotlog.train.estimator.recursive_estimate` with one sequence calls the model
    ``passes`` times a window, windows in order."""

    def __init__(self, model, wanted: set[int], passes: int) -> None:
        self.model = model
        self.wanted = wanted
        self.passes = passes
        self.calls = 0
        self.maps: dict[int, dict[str, np.ndarray]] = {}

    def __call__(self, imu, prior):
        w, p = divmod(self.calls, self.passes)
        self.calls += 1
        if w in self.wanted and p == self.passes - 1:
            self.maps[w] = {k: v[0] for k, v in model_attention(self.model, imu, prior).items()}
        return self.model(imu, prior)


def window_indices(t_ns: np.ndarray, starts: list[int], at_s: list[float], log: Path) -> list[int]:
    """The inference window holding each time (the last one starting at or before it)."""
    first = np.asarray([t_ns[s] for s in starts], dtype=np.int64)
    end_s = (t_ns[-1] - t_ns[0]) / names.NS_PER_S
    out = []
    for a in at_s:
        if not 0 <= a <= end_s:
            raise RiotlogError(f"{log}: --at {a:g} s is outside the sequence (0 to {end_s:.1f} s)")
        t = t_ns[0] + round(a * names.NS_PER_S)
        out.append(int(np.searchsorted(first, t, side="right") - 1))
    return sorted(set(out))


def attention(lake: Path, version: str, log: Path, at_s: list[float] | None = None, *,
              middle_only: bool = False, device: str = "cpu") -> tuple[list[WindowAttention], RunInfo]:
    """The attention of run ``version`` on the windows of ``log`` at the times ``at_s``
    (seconds from the first sample; None: every window, or with ``middle_only`` the middle
    one), and the run's record (its run.json)."""
    est = RunEstimator(Path(lake), version, device=device)
    if est.run_info.members:
        raise RiotlogError(f"run {version} is an ensemble: show the attention of one of its "
                           f"members ({', '.join(m.version for m in est.run_info.members)})")
    kind = est.run_info.model
    if kind == "gru":
        raise RiotlogError(f"run {version} is a GRU: a recurrent network has no attention "
                           "weights to show (RIOT and ARIOT runs have)")
    seq, _ = read_sequence(Path(log))
    est.check([seq])
    starts = _starts(seq.n, est.window, est.stride)
    if at_s is not None:
        wanted = set(window_indices(seq.t_ns, starts, at_s, Path(log)))
    else:
        wanted = {len(starts) // 2} if middle_only else set(range(len(starts)))
    rec = _Recorder(est.model, wanted, est.passes)
    model = est.model
    est.model = rec
    try:
        est.estimate([seq])
    finally:
        est.model = model
    out = [WindowAttention(seq.seq_id, w, starts[w], int(seq.t_ns[starts[w]]), rec.maps[w],
                           float(seq.t_ns[starts[w]] - seq.t_ns[0]) / names.NS_PER_S)
           for w in sorted(rec.maps)]
    return out, est.run_info
