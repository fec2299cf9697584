"""The RIOT family: RIOT, ARIOT and the LeakyReLU GRU baseline of the RIOT paper.

All three share one interface::

    model = build_model(cfg)                     # cfg: ModelConfig
    out = model(imu, prior)                      # imu (B, T, n_features), prior (B, T, n_prior)
    out["pos"]                                   # (B, T, 3) window-relative positions, m
    out["quat"]                                  # ARIOT only: (B, T, 4) unit (w, x, y, z)
    out["pos_var"]                               # with cfg.covariance only: (B, T, 3), m²

``prior[:, t]`` is the position at step t - 1 ("the 9D IMU input at sampling instant t,
concatenated with the 3D position vector at time t - 1"), re-referenced by the caller to the
window's first prior; ``out["pos"][:, t]`` estimates the position at step t in the same
frame. Nothing here standardises inputs or re-references positions.

The covariance head (``cfg.covariance``, off by default): a linear layer beside the position
head, on the same last hidden state, gives ``out["pos_var"][:, t]``, the diagonal variance
of ``out["pos"][:, t]`` (x, y, z, in the frame of ``"pos"``), m²: ``VAR_FLOOR +
softplus(W h + b)`` (:class:`VarianceHead`). A model without the head returns no
``"pos_var"`` and has the parameters (and state-dict keys) it always had.

Causality. With ``cfg.causal_encoder`` (the default) every model here is causal in both of
its inputs: ``out[...][:, t]`` depends on ``imu[:, :t + 1]`` and ``prior[:, :t + 1]`` only,
so a recursive inference can fill the priors of a window step by step and teacher forcing
cannot leak the target (prior[t + 1] *is* target[t]). With ``causal_encoder=False`` the
Transformers are the paper-literal variant: a bidirectional encoder over IMU + priors and a
causal decoder; then only the decoder stack, for a fixed encoder output, is causal.

A checkpoint stores ``model.config.to_dict()``; :func:`model_from_args` (or the
``from_model_args`` class method of each model) rebuilds the model from that dict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from riotlog.train.config import ModelConfig

#: m², the smallest variance the covariance head gives (a standard deviation of 1 cm an
#: axis): it bounds the Gaussian NLL below, so a variance cannot shrink without end on steps
#: the mean fits exactly (step 0 of a window, whose target is 0 by construction)
VAR_FLOOR = 1e-4

# -- building blocks ----------------------------------------------------------------------


class VarianceHead(nn.Module):
    """The covariance head: hidden (..., C) -> variance (..., 3), m², ``VAR_FLOOR + softplus(W h + b)``.

    Softplus is exp for a small output and linear for a large one, so the variance is
    smooth and positive everywhere, and its log is bounded below by ``log(VAR_FLOOR)``.
    """

    def __init__(self, n_in: int) -> None:
        super().__init__()
        self.proj = nn.Linear(n_in, 3)

    def forward(self, h: Tensor) -> Tensor:
        return VAR_FLOOR + F.softplus(self.proj(h))  # (..., 3)


def sinusoidal_encoding(length: int, d_model: int) -> Tensor:
    """The paper's position encoding, (length, d_model).

    ``PE[pos, 2i] = sin(pos / 10000^(2i / d_model))``, ``PE[pos, 2i + 1] = cos(...)`` with
    the same argument; pos counts steps inside the window from 0.
    """
    pos = torch.arange(length, dtype=torch.float64).unsqueeze(1)  # (L, 1)
    two_i = torch.arange(0, d_model, 2, dtype=torch.float64)  # (C/2,)
    angle = pos / torch.pow(10000.0, two_i / d_model)  # (L, C/2)
    pe = torch.zeros(length, d_model, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(angle)
    pe[:, 1::2] = torch.cos(angle)
    return pe.float()


class InputEmbedding(nn.Module):
    """Linear embedding of per-step features, plus the sinusoidal encoding, then dropout.

    The embedding is not scaled by sqrt(d_model) (that scaling belongs to the token lookup
    tables of "Attention is all you need"; the paper only says the input and encoding
    vectors are added element-wise).
    """

    def __init__(self, n_in: int, d_model: int, max_len: int, dropout: float) -> None:
        super().__init__()
        self.proj = nn.Linear(n_in, d_model)
        self.drop = nn.Dropout(dropout)
        self.max_len = max_len
        self.register_buffer("pe", sinusoidal_encoding(max_len, d_model), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        T = x.shape[1]
        if T > self.max_len:
            raise ValueError(f"sequence of {T} steps is longer than the model's window of {self.max_len}")
        return self.drop(self.proj(x) + self.pe[:T])  # (B, T, C)


class MultiHeadAttention(nn.Module):
    """Scaled dot-product multi-head attention, D_k = D_v = d_model / n_heads.

    Queries come from ``x``, keys and values from ``memory`` (``x`` itself for
    self-attention). ``causal`` masks key j > query i. Dropout acts on the attention weights,
    as in PyTorch's ``nn.MultiheadAttention``.
    """

    def __init__(self, d_model: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        assert d_model % n_heads == 0
        self.n_heads = n_heads
        self.dropout = dropout
        self.q_proj = nn.Linear(d_model, d_model)
        self.kv_proj = nn.Linear(d_model, 2 * d_model)
        self.out_proj = nn.Linear(d_model, d_model)

    def forward(self, x: Tensor, memory: Tensor, causal: bool) -> Tensor:
        B, T, C = x.shape
        S = memory.shape[1]
        H = self.n_heads
        q = self.q_proj(x).view(B, T, H, C // H).transpose(1, 2)  # (B, H, T, hs)
        k, v = self.kv_proj(memory).split(C, dim=2)  # (B, S, C) each
        k = k.view(B, S, H, C // H).transpose(1, 2)  # (B, H, S, hs)
        v = v.view(B, S, H, C // H).transpose(1, 2)  # (B, H, S, hs)
        y = F.scaled_dot_product_attention(
            q, k, v, dropout_p=self.dropout if self.training else 0.0, is_causal=causal
        )  # (B, H, T, hs)
        y = y.transpose(1, 2).contiguous().view(B, T, C)  # (B, T, C)
        return self.out_proj(y)  # (B, T, C)

    def weights(self, x: Tensor, memory: Tensor, causal: bool) -> Tensor:
        """The attention weights ``forward`` uses, without dropout: (B, H, T, S), each row a
        distribution over the keys (``causal``: 0 for key j > query i)."""
        B, T, C = x.shape
        S = memory.shape[1]
        H = self.n_heads
        q = self.q_proj(x).view(B, T, H, C // H).transpose(1, 2)  # (B, H, T, hs)
        k = self.kv_proj(memory).split(C, dim=2)[0].view(B, S, H, C // H).transpose(1, 2)  # (B, H, S, hs)
        scores = q @ k.transpose(-2, -1) / math.sqrt(C // H)  # (B, H, T, S)
        if causal:
            mask = torch.ones(T, S, dtype=torch.bool, device=x.device).tril()
            scores = scores.masked_fill(~mask, float("-inf"))
        return scores.softmax(dim=-1)  # (B, H, T, S)


class FeedForward(nn.Module):
    """``FFN(H) = LeakyReLU(H W1 + b1) W2 + b2``, with dropout after the activation."""

    def __init__(self, d_model: int, d_ff: int, dropout: float, leaky_slope: float) -> None:
        super().__init__()
        self.fc1 = nn.Linear(d_model, d_ff)
        self.act = nn.LeakyReLU(leaky_slope)
        self.drop = nn.Dropout(dropout)
        self.fc2 = nn.Linear(d_ff, d_model)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.drop(self.act(self.fc1(x))))  # (B, T, C)


class EncoderLayer(nn.Module):
    """Post-norm encoder layer: ``x = LN(x + SelfAttn(x)); x = LN(x + FFN(x))``.

    Same computation as ``nn.TransformerEncoderLayer(norm_first=False)`` with a LeakyReLU
    activation (tests/train/test_models.py checks it with copied weights).
    """

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float, leaky_slope: float) -> None:
        super().__init__()
        self.self_attn = MultiHeadAttention(d_model, n_heads, dropout)
        self.ln1 = nn.LayerNorm(d_model)
        self.ff = FeedForward(d_model, d_ff, dropout, leaky_slope)
        self.ln2 = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, causal: bool) -> Tensor:
        x = self.ln1(x + self.drop(self.self_attn(x, x, causal)))  # (B, T, C)
        x = self.ln2(x + self.drop(self.ff(x)))  # (B, T, C)
        return x


class DecoderLayer(nn.Module):
    """Post-norm decoder layer: causal self-attention, attention over the encoder output, FFN.

    Same computation as ``nn.TransformerDecoderLayer(norm_first=False)`` with a causal
    ``tgt_mask`` (and, when ``causal_memory``, the same mask as ``memory_mask``).
    """

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float, leaky_slope: float) -> None:
        super().__init__()
        self.self_attn = MultiHeadAttention(d_model, n_heads, dropout)
        self.ln1 = nn.LayerNorm(d_model)
        self.cross_attn = MultiHeadAttention(d_model, n_heads, dropout)
        self.ln2 = nn.LayerNorm(d_model)
        self.ff = FeedForward(d_model, d_ff, dropout, leaky_slope)
        self.ln3 = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, memory: Tensor, causal_memory: bool) -> Tensor:
        x = self.ln1(x + self.drop(self.self_attn(x, x, True)))  # (B, T, C)
        x = self.ln2(x + self.drop(self.cross_attn(x, memory, causal_memory)))  # (B, T, C)
        x = self.ln3(x + self.drop(self.ff(x)))  # (B, T, C)
        return x


class EncoderDecoder(nn.Module):
    """The Transformer both RIOT networks are built from: embeddings, encoder, decoder, head.

    ``forward(enc_in (B, T, n_enc_in), dec_in (B, T, n_dec_in) | None) -> (B, T, n_out)``.
    With ``n_dec_in=None`` there is no decoder embedding and the decoder reads the encoder's
    embedded input (ARIOT's attitude network, which has no attitude priors). The head is a
    plain linear layer; callers add any output function.
    """

    def __init__(
        self,
        *,
        n_enc_in: int,
        n_dec_in: int | None,
        n_out: int,
        d_model: int,
        n_heads: int,
        n_encoder_layers: int,
        n_decoder_layers: int,
        d_ff: int,
        dropout: float,
        leaky_slope: float,
        max_len: int,
        causal_encoder: bool,
    ) -> None:
        super().__init__()
        self.causal_encoder = causal_encoder
        self.enc_embed = InputEmbedding(n_enc_in, d_model, max_len, dropout)
        self.dec_embed = None if n_dec_in is None else InputEmbedding(n_dec_in, d_model, max_len, dropout)
        block = {"d_model": d_model, "n_heads": n_heads, "d_ff": d_ff, "dropout": dropout, "leaky_slope": leaky_slope}
        self.encoder = nn.ModuleList(EncoderLayer(**block) for _ in range(n_encoder_layers))
        self.decoder = nn.ModuleList(DecoderLayer(**block) for _ in range(n_decoder_layers))
        self.head = nn.Linear(d_model, n_out)

    def encode(self, enc_in: Tensor) -> tuple[Tensor, Tensor]:
        """(embedded input, encoder output), both (B, T, C)."""
        x = self.enc_embed(enc_in)  # (B, T, C)
        memory = x
        for layer in self.encoder:
            memory = layer(memory, self.causal_encoder)  # (B, T, C)
        return x, memory

    def decode(self, dec_x: Tensor, memory: Tensor) -> Tensor:
        """Decoder stack and head on an embedded decoder input: (B, T, C) -> (B, T, n_out)."""
        return self.head(self._decoder_stack(dec_x, memory))  # (B, T, n_out)

    def _decoder_stack(self, dec_x: Tensor, memory: Tensor) -> Tensor:
        y = dec_x
        for layer in self.decoder:
            y = layer(y, memory, self.causal_encoder)  # (B, T, C)
        return y

    def hidden(self, enc_in: Tensor, dec_in: Tensor | None) -> Tensor:
        """The decoder's last hidden state, (B, T, C): what the head (and a covariance head
        beside it) reads."""
        x, memory = self.encode(enc_in)
        if self.dec_embed is None:
            dec_x = x
        else:
            assert dec_in is not None, "this network embeds a decoder input"
            dec_x = self.dec_embed(dec_in)  # (B, T, C)
        return self._decoder_stack(dec_x, memory)  # (B, T, C)

    def forward(self, enc_in: Tensor, dec_in: Tensor | None) -> Tensor:
        return self.head(self.hidden(enc_in, dec_in))  # (B, T, n_out)


class LeakyGRULayer(nn.Module):
    """One GRU layer with the paper's LeakyReLU candidate (equations gru1-gru4)::

        r  = sigmoid(W_ir x + b_ir + W_hr h + b_hr)
        z  = sigmoid(W_iz x + b_iz + W_hz h + b_hz)
        h~ = LeakyReLU(W_ix x + b_ix + r * (W_hx h + b_hx))
        h' = (1 - z) * h + z * h~

    Note the paper's z weighs the *new* candidate (``nn.GRU``'s z weighs the old state).
    Weights are stacked like ``nn.GRU``'s, gate order (r, z, x) along the first axis, and
    initialised like it (uniform in +-1/sqrt(hidden)). The input projections of all T
    steps are one matmul; only the recurrent part loops over T, in eager mode (measured on
    2 CPU cores, B 64, T 100, H 200: 0.14 s forward + backward a layer, against 0.11 s for
    the fused tanh ``nn.GRU``; ``torch.jit.script`` of the loop was slower, 0.38 s).
    """

    def __init__(self, n_in: int, hidden: int, leaky_slope: float) -> None:
        super().__init__()
        self.hidden = hidden
        self.leaky_slope = leaky_slope
        self.weight_ih = nn.Parameter(torch.empty(3 * hidden, n_in))
        self.weight_hh = nn.Parameter(torch.empty(3 * hidden, hidden))
        self.bias_ih = nn.Parameter(torch.empty(3 * hidden))
        self.bias_hh = nn.Parameter(torch.empty(3 * hidden))
        bound = 1.0 / math.sqrt(hidden)
        for p in self.parameters():
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: Tensor, h0: Tensor | None = None) -> Tensor:
        B = x.shape[0]
        H = self.hidden
        gx = F.linear(x, self.weight_ih, self.bias_ih)  # (B, T, 3H)
        h = x.new_zeros(B, H) if h0 is None else h0  # (B, H)
        w_hh_t = self.weight_hh.t()  # (H, 3H)
        outputs = []
        # unbind, not gx[:, t]: the backward of T selects writes T full-size zero tensors.
        for gx_t in gx.unbind(1):  # (B, 3H) each
            gh = torch.addmm(self.bias_hh, h, w_hh_t)  # (B, 3H)
            rz = torch.sigmoid(gx_t[:, : 2 * H] + gh[:, : 2 * H])  # (B, 2H)
            r, z = rz[:, :H], rz[:, H:]  # (B, H) each
            cand = F.leaky_relu(gx_t[:, 2 * H :] + r * gh[:, 2 * H :], self.leaky_slope)  # (B, H)
            h = h + z * (cand - h)  # (B, H) = (1 - z) h + z h~
            outputs.append(h)
        return torch.stack(outputs, dim=1)  # (B, T, H)


# -- the three models ---------------------------------------------------------------------


class OdometryModel(nn.Module):
    """Base of the three models: ``config``, ``model_args()``, ``from_model_args()``, ``num_params()``.

    ``forward(imu (B, T, n_features), prior (B, T, n_prior)) -> {"pos": (B, T, 3), ...}``.
    """

    config: ModelConfig

    @classmethod
    def from_model_args(cls, args: Mapping[str, Any]) -> OdometryModel:
        """Rebuild from a checkpoint's ``model.config.to_dict()`` (weights not loaded)."""
        cfg = ModelConfig.from_dict(args, source="<checkpoint model args>")
        model = build_model(cfg)
        if not isinstance(model, cls):
            raise ValueError(f"checkpoint model args are for kind {cfg.kind!r}, not {cls.__name__}")
        return model

    def model_args(self) -> dict[str, Any]:
        """The dict a checkpoint stores to rebuild this model."""
        return self.config.to_dict()

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def _outputs(self, pos_head: nn.Module, h: Tensor) -> dict[str, Tensor]:
        """``{"pos": pos_head(h)}``, and ``"pos_var"`` from the covariance head where the
        model has one (``self.var_head``), both on the last hidden state ``h`` (B, T, C)."""
        out = {"pos": pos_head(h)}  # (B, T, 3)
        if self.var_head is not None:
            out["pos_var"] = self.var_head(h)  # (B, T, 3) m²
        return out

    def _check_inputs(self, imu: Tensor, prior: Tensor) -> None:
        cfg = self.config
        if imu.dim() != 3 or imu.shape[-1] != cfg.n_features:
            raise ValueError(f"imu: expected shape (B, T, {cfg.n_features}), got {tuple(imu.shape)}")
        if prior.shape != (*imu.shape[:2], cfg.n_prior):
            raise ValueError(
                f"prior: expected shape {(*imu.shape[:2], cfg.n_prior)} to match imu, got {tuple(prior.shape)}"
            )


def _transformer(cfg: ModelConfig, *, n_enc_in: int, n_dec_in: int | None, n_out: int, net: Any) -> EncoderDecoder:
    return EncoderDecoder(
        n_enc_in=n_enc_in,
        n_dec_in=n_dec_in,
        n_out=n_out,
        d_model=net.d_model,
        n_heads=net.n_heads,
        n_encoder_layers=net.n_encoder_layers,
        n_decoder_layers=net.n_decoder_layers,
        d_ff=net.d_ff,
        dropout=net.dropout,
        leaky_slope=cfg.leaky_slope,
        max_len=cfg.window,
        causal_encoder=cfg.causal_encoder,
    )


class RIOT(OdometryModel):
    """Recursive Inertial Odometry Transformer: IMU + priors -> positions.

    Encoder input: ``concat(imu, prior)`` per step, embedded by one linear layer plus the
    sinusoidal encoding (the paper: "the input to the network is a concatenation of the
    inertial measurements and position priors ... passed through an embedding layer").
    Decoder input: the priors alone, embedded by their own linear layer plus the encoding.
    The paper does not say what the decoder reads; it says its masked self-attention makes
    "predictions at k depend only on the known outputs at or before k - 1", and the known
    outputs before k are exactly the priors (prior[k] = position at k - 1), so the decoder
    is the classic shifted-output decoder of a sequence-to-sequence Transformer.
    Head: linear d_model -> 3, no output function; with ``cfg.covariance`` a
    :class:`VarianceHead` beside it (``var_head``). See the module docstring on causality.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.config = cfg
        self.net = _transformer(cfg, n_enc_in=cfg.n_features + cfg.n_prior, n_dec_in=cfg.n_prior, n_out=3, net=cfg)
        self.var_head = VarianceHead(cfg.d_model) if cfg.covariance else None

    def forward(self, imu: Tensor, prior: Tensor) -> dict[str, Tensor]:
        self._check_inputs(imu, prior)
        enc_in = torch.cat([imu, prior], dim=-1)  # (B, T, F + P)
        return self._outputs(self.net.head, self.net.hidden(enc_in, prior))  # (B, T, 3) each


class AttitudeNet(nn.Module):
    """ARIOT's attitude network: IMU -> unit quaternion (w, x, y, z) per step.

    An encoder-decoder like RIOT's with the ``cfg.attitude`` sizes. It reads the IMU only;
    with no attitude priors in the interface, its decoder reads the same embedded IMU
    sequence as its encoder. Output: a linear head to 4, tanh (the paper's "hyperbolic
    tangent"), then normalisation to unit length. The sign is not canonicalised (w >= 0 is
    not forced): the paper's quaternion loss against w >= 0 targets pushes w >= 0.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.net = _transformer(cfg, n_enc_in=cfg.n_features, n_dec_in=None, n_out=4, net=cfg.attitude)

    def forward(self, imu: Tensor) -> Tensor:
        q = torch.tanh(self.net(imu, None))  # (B, T, 4)
        return F.normalize(q, dim=-1, eps=1e-8)  # (B, T, 4)


class ARIOT(OdometryModel):
    """Attitude RIOT: an attitude network whose quaternions feed a RIOT position network.

    ``quat = attitude(imu)``; the position network is a RIOT whose encoder input is
    ``concat(imu, quat, prior)`` (n_features + 4 + n_prior per step) and whose decoder
    reads the priors. The quaternion enters as the normalised tanh output, so the position
    network sees a unit quaternion, and it is not detached: the position loss reaches the
    attitude network unless the trainer freezes it (``model.attitude.requires_grad_(False)``).
    The paper trains the attitude network on its own first (300 epochs, quaternion loss:
    call ``model.attitude(imu)``); the model imposes no schedule.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.config = cfg
        self.attitude = AttitudeNet(cfg)
        self.position = _transformer(
            cfg, n_enc_in=cfg.n_features + 4 + cfg.n_prior, n_dec_in=cfg.n_prior, n_out=3, net=cfg
        )
        #: with ``cfg.covariance``: beside the position network's head
        self.var_head = VarianceHead(cfg.d_model) if cfg.covariance else None

    def forward(self, imu: Tensor, prior: Tensor) -> dict[str, Tensor]:
        self._check_inputs(imu, prior)
        quat = self.attitude(imu)  # (B, T, 4)
        enc_in = torch.cat([imu, quat, prior], dim=-1)  # (B, T, F + 4 + P)
        out = self._outputs(self.position.head, self.position.hidden(enc_in, prior))  # (B, T, 3)
        return {**out, "quat": quat}  # (B, T, 4)


class GRU(OdometryModel):
    """The paper's baseline: stacked LeakyReLU GRU layers over ``concat(imu, prior)``, linear head to 3.

    ``gru_layers`` layers of ``gru_hidden`` units (paper: 2 x 200), hidden state zero at
    the start of each window, dropout between layers (as ``nn.GRU(dropout=...)``) with the
    paper's shared dropout of 0.2, LeakyReLU slope ``leaky_slope`` (the paper defines one
    LeakyReLU, slope 1e-3, and names no other).
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.config = cfg
        n_in = cfg.n_features + cfg.n_prior
        self.layers = nn.ModuleList(
            LeakyGRULayer(n_in if i == 0 else cfg.gru_hidden, cfg.gru_hidden, cfg.leaky_slope)
            for i in range(cfg.gru_layers)
        )
        self.drop = nn.Dropout(cfg.dropout)
        self.head = nn.Linear(cfg.gru_hidden, 3)
        self.var_head = VarianceHead(cfg.gru_hidden) if cfg.covariance else None

    def forward(self, imu: Tensor, prior: Tensor) -> dict[str, Tensor]:
        self._check_inputs(imu, prior)
        x = torch.cat([imu, prior], dim=-1)  # (B, T, F + P)
        for i, layer in enumerate(self.layers):
            if i > 0:
                x = self.drop(x)
            x = layer(x)  # (B, T, H)
        return self._outputs(self.head, x)  # (B, T, 3) each


_KINDS: dict[str, type[OdometryModel]] = {"riot": RIOT, "ariot": ARIOT, "gru": GRU}


def build_model(cfg: ModelConfig) -> OdometryModel:
    """The model ``cfg.kind`` names, freshly initialised (seed torch before calling)."""
    return _KINDS[cfg.kind](cfg)


def model_from_args(args: Mapping[str, Any]) -> OdometryModel:
    """Rebuild any model from a checkpoint's model-argument dict (``model.model_args()``)."""
    return OdometryModel.from_model_args(args)


__all__ = [
    "ARIOT",
    "GRU",
    "RIOT",
    "AttitudeNet",
    "DecoderLayer",
    "EncoderDecoder",
    "EncoderLayer",
    "FeedForward",
    "InputEmbedding",
    "LeakyGRULayer",
    "MultiHeadAttention",
    "OdometryModel",
    "VAR_FLOOR",
    "VarianceHead",
    "build_model",
    "model_from_args",
    "sinusoidal_encoding",
]
