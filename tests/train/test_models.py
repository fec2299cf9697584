"""riotlog.train.models and riotlog.train.config: shapes, causality, the GRU equations,
learning, determinism, rebuild from checkpoint args, strict JSON configs."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import pytest
import torch
from torch import nn

from riotlog.errors import RiotlogError
from riotlog.schemas import names
from riotlog.train.config import (
    AttitudeConfig,
    ModelConfig,
    RunConfig,
    TrainConfig,
    builtin_config,
    builtin_config_names,
    load_config,
)
from riotlog.train.losses import position_loss
from riotlog.train.models import (
    ARIOT,
    GRU,
    RIOT,
    DecoderLayer,
    EncoderLayer,
    VAR_FLOOR,
    LeakyGRULayer,
    build_model,
    model_from_args,
    sinusoidal_encoding,
)

KINDS = list(names.MODEL_KINDS)
SIZES = ["paper", "small", "small-body"]

# A model small enough that a few hundred steps take a second or two.
TINY = dict(
    window=20,
    d_model=32,
    n_heads=2,
    n_encoder_layers=1,
    n_decoder_layers=1,
    d_ff=64,
    dropout=0.0,
    attitude=AttitudeConfig(d_model=16, n_heads=2, n_encoder_layers=1, n_decoder_layers=1, d_ff=32, dropout=0.0),
    gru_hidden=32,
    gru_layers=2,
)


def tiny(kind: str, **changes: object) -> ModelConfig:
    return ModelConfig(kind=kind, **{**TINY, **changes})  # type: ignore[arg-type]


def inputs(B: int, T: int, seed: int = 0, features: int = 9) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(B, T, features, generator=g), torch.randn(B, T, 3, generator=g)


# -- shapes -------------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "size"), list(itertools.product(KINDS, SIZES)), ids=lambda v: v)
def test_output_shapes_of_shipped_configs(kind: str, size: str) -> None:
    cfg = builtin_config(f"{kind}-{size}").model
    assert cfg.kind == kind
    model = build_model(cfg)
    assert model.config == cfg
    for T in (cfg.window, 37):
        imu, prior = inputs(2, T, features=cfg.n_features)
        out = model(imu, prior)
        assert set(out) == ({"pos", "quat"} if kind == "ariot" else {"pos"})
        assert out["pos"].shape == (2, T, 3)
        if kind == "ariot":
            assert out["quat"].shape == (2, T, 4)
            assert torch.allclose(out["quat"].norm(dim=-1), torch.ones(2, T), atol=1e-5)


def test_kinds_map_to_classes() -> None:
    assert isinstance(build_model(tiny("riot")), RIOT)
    assert isinstance(build_model(tiny("ariot")), ARIOT)
    assert isinstance(build_model(tiny("gru")), GRU)


def test_bad_input_shapes_are_refused() -> None:
    model = build_model(tiny("riot"))
    imu, prior = inputs(2, 10)
    with pytest.raises(ValueError, match="imu"):
        model(imu[..., :6], prior)
    with pytest.raises(ValueError, match="prior"):
        model(imu, prior[:, :5])
    with pytest.raises(ValueError, match="window"):
        model(*inputs(2, TINY["window"] + 1))  # type: ignore[operator]


# -- the Transformer pieces ---------------------------------------------------------------


def test_sinusoidal_encoding_is_the_papers_formula() -> None:
    pe = sinusoidal_encoding(100, 224)
    assert pe.shape == (100, 224)
    for pos, i in [(0, 0), (1, 0), (7, 3), (99, 111), (42, 56)]:
        angle = pos / 10000 ** (2 * i / 224)
        assert pe[pos, 2 * i].item() == pytest.approx(math.sin(angle), abs=1e-6)
        assert pe[pos, 2 * i + 1].item() == pytest.approx(math.cos(angle), abs=1e-6)


def _copy_attention(mine: nn.Module, theirs: nn.MultiheadAttention) -> None:
    with torch.no_grad():
        theirs.in_proj_weight.copy_(torch.cat([mine.q_proj.weight, mine.kv_proj.weight]))
        theirs.in_proj_bias.copy_(torch.cat([mine.q_proj.bias, mine.kv_proj.bias]))
        theirs.out_proj.weight.copy_(mine.out_proj.weight)
        theirs.out_proj.bias.copy_(mine.out_proj.bias)


def _copy_ff_and_norms(mine: nn.Module, theirs: nn.Module, norms: list[str]) -> None:
    with torch.no_grad():
        theirs.linear1.load_state_dict(mine.ff.fc1.state_dict())
        theirs.linear2.load_state_dict(mine.ff.fc2.state_dict())
        for i, name in enumerate(norms, start=1):
            getattr(theirs, f"norm{i}").load_state_dict(getattr(mine, name).state_dict())


def test_encoder_layer_matches_torch_post_norm_layer() -> None:
    torch.manual_seed(0)
    mine = EncoderLayer(32, 2, 64, 0.2, 1e-3).eval()
    theirs = nn.TransformerEncoderLayer(32, 2, 64, 0.2, activation=nn.LeakyReLU(1e-3), batch_first=True).eval()
    _copy_attention(mine.self_attn, theirs.self_attn)
    _copy_ff_and_norms(mine, theirs, ["ln1", "ln2"])
    x = torch.randn(3, 11, 32)
    mask = nn.Transformer.generate_square_subsequent_mask(11)
    with torch.no_grad():
        assert torch.allclose(mine(x, False), theirs(x), atol=1e-5)
        assert torch.allclose(mine(x, True), theirs(x, src_mask=mask, is_causal=True), atol=1e-5)


def test_decoder_layer_matches_torch_post_norm_layer() -> None:
    torch.manual_seed(0)
    mine = DecoderLayer(32, 2, 64, 0.2, 1e-3).eval()
    theirs = nn.TransformerDecoderLayer(32, 2, 64, 0.2, activation=nn.LeakyReLU(1e-3), batch_first=True).eval()
    _copy_attention(mine.self_attn, theirs.self_attn)
    _copy_attention(mine.cross_attn, theirs.multihead_attn)
    _copy_ff_and_norms(mine, theirs, ["ln1", "ln2", "ln3"])
    x, memory = torch.randn(3, 11, 32), torch.randn(3, 11, 32)
    mask = nn.Transformer.generate_square_subsequent_mask(11)
    with torch.no_grad():
        assert torch.allclose(mine(x, memory, False), theirs(x, memory, tgt_mask=mask), atol=1e-5)
        assert torch.allclose(
            mine(x, memory, True), theirs(x, memory, tgt_mask=mask, memory_mask=mask), atol=1e-5
        )


# -- the covariance head --------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_covariance_head_gives_a_positive_variance_a_step_and_axis(kind: str) -> None:
    torch.manual_seed(0)
    plain = build_model(tiny(kind)).eval()
    torch.manual_seed(0)
    model = build_model(tiny(kind, covariance=True)).eval()
    imu, prior = inputs(3, 20)
    with torch.no_grad():
        out, out_plain = model(imu, prior), plain(imu, prior)
    assert "pos_var" not in out_plain and set(out) - set(out_plain) == {"pos_var"}
    var = out["pos_var"]
    assert var.shape == (3, 20, 3) and (var > VAR_FLOOR).all() and torch.isfinite(var).all()
    assert var.std() > 0  # it varies with the inputs, step and axis
    # a head beside the position head: the rest of the model is the model without one (the
    # same weights from the same seed) and gives the same positions
    missing, unexpected = model.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("var_head.") for k in missing)
    with torch.no_grad():
        assert torch.equal(model(imu, prior)["pos"], out_plain["pos"])
        # bounded below: a head driven far down gives the floor, not 0 or a NaN
        model.var_head.proj.bias.fill_(-1e4)  # type: ignore[union-attr]
        low = model(imu, prior)["pos_var"]
        assert torch.equal(low, torch.full_like(low, VAR_FLOOR))
        assert torch.isfinite(torch.log(low)).all()
        model.var_head.proj.bias.fill_(50.0)  # type: ignore[union-attr]
        assert torch.isfinite(model(imu, prior)["pos_var"]).all()


@pytest.mark.parametrize("kind", KINDS)
def test_args_of_a_model_without_the_head_rebuild_it_without_one(kind: str) -> None:
    """A checkpoint written before the head existed has no ``covariance`` in its args: it
    rebuilds the model it was, and its weights load strictly."""
    torch.manual_seed(0)
    old = build_model(tiny(kind)).eval()
    args = json.loads(json.dumps(old.model_args()))
    del args["covariance"]
    rebuilt = model_from_args(args)
    assert rebuilt.config.covariance is False and rebuilt.var_head is None
    rebuilt.load_state_dict(old.state_dict())  # strict: the same keys
    assert set(old.state_dict()) == set(build_model(tiny(kind)).state_dict())
    assert not any(k.startswith("var_head") for k in old.state_dict())


# -- causality ------------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "covariance"), list(itertools.product(KINDS, [False, True])),
                         ids=lambda v: v if isinstance(v, str) else ("head" if v else "no-head"))
def test_output_at_k_ignores_every_input_after_k(kind: str, covariance: bool) -> None:
    """With causal_encoder (the default) the whole model is causal in imu and prior, its
    covariance head too."""
    torch.manual_seed(0)
    model = build_model(tiny(kind, dropout=0.2, covariance=covariance)).eval()
    imu, prior = inputs(2, 20)
    k = 8
    imu2, prior2 = imu.clone(), prior.clone()
    imu2[:, k + 1 :] += 5.0 * torch.randn_like(imu2[:, k + 1 :])
    prior2[:, k + 1 :] += 5.0 * torch.randn_like(prior2[:, k + 1 :])
    with torch.no_grad():
        a, b = model(imu, prior), model(imu2, prior2)
    for key in a:
        assert torch.allclose(a[key][:, : k + 1], b[key][:, : k + 1], atol=1e-6), key
        assert not torch.allclose(a[key][:, k + 1 :], b[key][:, k + 1 :], atol=1e-3), key


@pytest.mark.parametrize("kind", ["riot", "ariot"])
def test_paper_literal_encoder_is_bidirectional_but_decoder_stack_is_causal(kind: str) -> None:
    """causal_encoder=False: priors after k reach outputs at k through the encoder (the
    leak the default avoids), while the decoder stack alone, for fixed memory, is causal."""
    torch.manual_seed(0)
    model = build_model(tiny(kind, causal_encoder=False)).eval()
    imu, prior = inputs(2, 20)
    k = 8
    prior2 = prior.clone()
    prior2[:, k + 1 :] += 5.0
    with torch.no_grad():
        a, b = model(imu, prior)["pos"], model(imu, prior2)["pos"]
    assert not torch.allclose(a[:, : k + 1], b[:, : k + 1], atol=1e-4)

    net = model.net if kind == "riot" else model.position
    n_enc_in = net.enc_embed.proj.in_features
    with torch.no_grad():
        _, memory = net.encode(torch.randn(2, 20, n_enc_in))
        y = torch.randn(2, 20, net.enc_embed.proj.out_features)
        y2 = y.clone()
        y2[:, k + 1 :] += 5.0
        a, b = net.decode(y, memory), net.decode(y2, memory)
    assert torch.allclose(a[:, : k + 1], b[:, : k + 1], atol=1e-6)
    assert not torch.allclose(a[:, k + 1 :], b[:, k + 1 :], atol=1e-3)


# -- the GRU cell -----------------------------------------------------------------------------


def _leaky_gru_by_hand(layer: LeakyGRULayer, x: torch.Tensor) -> torch.Tensor:
    """Equations gru1-gru4 of the paper, one gate at a time."""
    H = layer.hidden
    W_ir, W_iz, W_ix = layer.weight_ih.split(H)
    W_hr, W_hz, W_hx = layer.weight_hh.split(H)
    b_ir, b_iz, b_ix = layer.bias_ih.split(H)
    b_hr, b_hz, b_hx = layer.bias_hh.split(H)
    h = torch.zeros(x.shape[0], H)
    out = []
    for t in range(x.shape[1]):
        x_t = x[:, t]
        r = torch.sigmoid(x_t @ W_ir.T + b_ir + h @ W_hr.T + b_hr)
        z = torch.sigmoid(x_t @ W_iz.T + b_iz + h @ W_hz.T + b_hz)
        pre = x_t @ W_ix.T + b_ix + r * (h @ W_hx.T + b_hx)
        cand = torch.where(pre >= 0, pre, layer.leaky_slope * pre)
        h = (1 - z) * h + z * cand
        out.append(h)
    return torch.stack(out, dim=1)


def test_leaky_gru_layer_follows_the_papers_equations() -> None:
    torch.manual_seed(0)
    layer = LeakyGRULayer(12, 16, 1e-3)
    with torch.no_grad():  # widen the weights so the candidate's negative side is exercised
        layer.weight_ih.mul_(4.0)
    x = torch.randn(3, 15, 12)
    with torch.no_grad():
        assert torch.allclose(layer(x), _leaky_gru_by_hand(layer, x), atol=1e-5)


def test_gru_model_is_stacked_layers_and_a_linear_head() -> None:
    torch.manual_seed(0)
    model = build_model(tiny("gru")).eval()
    imu, prior = inputs(2, 12)
    with torch.no_grad():
        h = torch.cat([imu, prior], dim=-1)
        for layer in model.layers:
            h = _leaky_gru_by_hand(layer, h)
        expected = model.head(h)
        assert torch.allclose(model(imu, prior)["pos"], expected, atol=1e-5)


def test_paper_gru_has_two_layers_of_200() -> None:
    model = build_model(builtin_config("gru-paper").model)
    assert [layer.hidden for layer in model.layers] == [200, 200]
    assert model.layers[0].weight_ih.shape == (600, 12)


# -- learning and determinism -------------------------------------------------------------------


def _synthetic(g: torch.Generator, B: int, T: int = 20) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Positions = cumulative sum of a fixed linear function of the IMU; prior = pos at t-1."""
    imu = torch.randn(B, T, 9, generator=g)
    A = torch.linspace(-1.0, 1.0, 27).view(9, 3) * 0.3
    pos = torch.cumsum(imu @ A, dim=1)  # (B, T, 3)
    prior = torch.cat([torch.zeros(B, 1, 3), pos[:, :-1]], dim=1)  # (B, T, 3)
    return imu, prior, pos


@pytest.mark.parametrize("kind", KINDS)
def test_short_training_run_learns_the_motion(kind: str) -> None:
    torch.manual_seed(0)
    model = build_model(tiny(kind))
    g = torch.Generator().manual_seed(1)
    imu_v, prior_v, pos_v = _synthetic(g, 256)

    def val_loss() -> float:
        model.eval()
        with torch.no_grad():
            loss = position_loss(model(imu_v, prior_v)["pos"], pos_v).item()
        model.train()
        return loss

    before = val_loss()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(150):
        imu, prior, pos = _synthetic(g, 32)
        loss = position_loss(model(imu, prior)["pos"], pos)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = val_loss()
    copy_prior = position_loss(prior_v, pos_v).item()  # standing still for one step
    assert after < 0.1 * before
    assert after < 0.5 * copy_prior  # it learned the displacement, not only to copy the prior


def _train_a_few_steps(cfg: ModelConfig, seed: int) -> dict[str, torch.Tensor]:
    torch.manual_seed(seed)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    imu, prior = inputs(4, 20, seed=3)
    for _ in range(3):
        out = model(imu, prior)  # dropout is on: the seed must fix its masks too
        loss = sum(v.square().mean() for v in out.values())
        opt.zero_grad()
        loss.backward()
        opt.step()
    return model.state_dict()


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_weights(kind: str) -> None:
    cfg = tiny(kind, dropout=0.2)
    a, b, c = _train_a_few_steps(cfg, 7), _train_a_few_steps(cfg, 7), _train_a_few_steps(cfg, 8)
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


# -- rebuild from a checkpoint ------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_rebuild_from_checkpoint_args(kind: str) -> None:
    torch.manual_seed(0)
    model = build_model(tiny(kind)).eval()
    args = json.loads(json.dumps(model.model_args()))  # as a checkpoint would keep them
    rebuilt = model_from_args(args)
    assert type(rebuilt) is type(model) and rebuilt.config == model.config
    assert type(model).from_model_args(args).config == model.config
    rebuilt.load_state_dict(model.state_dict())
    rebuilt.eval()
    imu, prior = inputs(2, 10)
    with torch.no_grad():
        assert torch.equal(rebuilt(imu, prior)["pos"], model(imu, prior)["pos"])
    other = "gru" if kind != "gru" else "riot"
    with pytest.raises(ValueError, match=other):
        type(model).from_model_args(tiny(other).to_dict())


def test_parameter_counts_of_paper_models() -> None:
    counts = {kind: build_model(builtin_config(f"{kind}-paper").model).num_params() for kind in KINDS}
    assert counts == {"riot": 2_828_675, "ariot": 3_063_943, "gru": 370_203}


# -- configs --------------------------------------------------------------------------------------


def test_builtin_configs_are_all_there_and_round_trip() -> None:
    names = builtin_config_names()
    assert names == sorted([*(f"{k}-{s}" for k, s in itertools.product(KINDS, SIZES)),
                            "riot-small-cov", "gru-small-cov"])
    for name in names:
        cfg = builtin_config(name)
        assert RunConfig.from_dict(cfg.to_dict()) == cfg
        assert RunConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))).to_dict() == cfg.to_dict()
        assert ModelConfig.from_dict(cfg.model.to_dict()) == cfg.model
        assert TrainConfig.from_dict(cfg.train.to_dict()) == cfg.train


@pytest.mark.parametrize("kind", ["riot", "gru"])
def test_the_cov_configs_are_small_with_a_head_and_a_warm_up(kind: str) -> None:
    """``<kind>-small-cov``: ``<kind>-small`` and a covariance head on the NLL after 10 of
    its 20 cycle-1 epochs, nothing else changed; every other shipped config has no head."""
    small, cov = builtin_config(f"{kind}-small"), builtin_config(f"{kind}-small-cov")
    assert cov.model == dataclasses.replace(small.model, covariance=True)
    assert cov.train == dataclasses.replace(small.train, nll_after_epochs=10)
    assert small.train.epochs_cycle1 == 20
    out = build_model(cov.model)(*inputs(2, 100, features=cov.model.n_features))
    assert out["pos_var"].shape == (2, 100, 3)
    for name in builtin_config_names():
        if not name.endswith("-cov"):
            assert not builtin_config(name).model.covariance, name


def test_paper_configs_use_the_papers_numbers() -> None:
    riot, ariot, gru = (builtin_config(f"{k}-paper") for k in KINDS)
    for run in (riot, ariot):
        m = run.model
        assert (m.d_model, m.n_heads, m.n_encoder_layers, m.n_decoder_layers) == (224, 2, 2, 2)
        assert (m.dropout, m.leaky_slope, m.window, m.n_features, m.n_prior) == (0.2, 1e-3, 100, 9, 3)
    assert ariot.model.attitude.d_model == 64
    assert (gru.model.gru_layers, gru.model.gru_hidden, gru.model.dropout) == (2, 200, 0.2)
    for run in (riot, ariot, gru):
        assert (run.train.lr, run.train.epochs_cycle1, run.train.epochs_cycle2) == (1e-3, 120, 30)
    assert ariot.train.epochs_attitude == 300


def test_load_config_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "run.json"
    path.write_text(json.dumps({"model": {"kind": "gru", "gru_hidden": 8}, "train": {"lr": 1}}))
    cfg = load_config(path)
    assert cfg.model.kind == "gru" and cfg.model.gru_hidden == 8
    assert cfg.train.lr == 1.0 and isinstance(cfg.train.lr, float)
    assert cfg.model.d_model == ModelConfig().d_model  # left out: the default


@pytest.mark.parametrize(
    ("content", "key", "expected"),
    [
        ({"model": {"dmodel": 3}}, "model.dmodel", "did you mean 'model.d_model'"),
        ({"model": {"attitude": {"heads": 2}}}, "model.attitude.heads", "unknown key"),
        ({"trian": {}}, "trian", "unknown key"),
        ({"model": {"d_model": "224"}}, "model.d_model", 'expected an integer, got string "224"'),
        ({"train": {"batch_size": 2.0}}, "train.batch_size", "expected an integer"),
        ({"train": {"lr": True}}, "train.lr", "expected a number, got boolean"),
        ({"model": {"causal_encoder": 1}}, "model.causal_encoder", "expected true or false"),
        ({"model": {"kind": "lstm"}}, "model.kind", "expected one of"),
        ({"model": {"d_model": 225}}, "model.d_model", "multiple of n_heads"),
        ({"model": {"attitude": {"dropout": 1.5}}}, "model.attitude.dropout", "0 <= dropout < 1"),
        ({"model": []}, "model", "expected an object"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_config_errors_name_the_file_and_the_key(tmp_path: Path, content: object, key: str, expected: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(content))
    with pytest.raises(RiotlogError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert f"'{key}'" in message and expected in message


def test_config_file_problems_are_one_line_errors(tmp_path: Path) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text('{"model": {\n  "d_model": ,\n}}')
    with pytest.raises(RiotlogError, match=r"broken\.json:2: invalid JSON") as e:
        load_config(broken)
    assert str(e.value).startswith(f"{broken}:2: ") and "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match="cannot read config") as e:
        load_config(tmp_path / "missing.json")
    assert str(tmp_path / "missing.json") in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(RiotlogError, match=r"no built-in config named 'riot-huge'.*riot-small") as e:
        builtin_config("riot-huge")
    assert "\n" not in str(e.value)


def test_direct_construction_is_checked_and_configs_are_frozen() -> None:
    with pytest.raises(RiotlogError, match="n_heads"):
        ModelConfig(d_model=100, n_heads=3)
    cfg = ModelConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.d_model = 3  # type: ignore[misc]
    assert dataclasses.replace(cfg, d_model=64).d_model == 64


def test_leaky_slope_reaches_every_activation() -> None:
    model = build_model(tiny("ariot", leaky_slope=0.25))
    slopes = {m.negative_slope for m in model.modules() if isinstance(m, nn.LeakyReLU)}
    assert slopes == {0.25}
    assert build_model(tiny("gru", leaky_slope=0.25)).layers[0].leaky_slope == 0.25
