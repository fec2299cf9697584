"""Configuration of a training run: one dataclass drives each model, one the trainer.

A :class:`RunConfig` is ``RunConfig(model: ModelConfig, train: TrainConfig)``. It is read
from JSON with :func:`load_config` (or :func:`builtin_config` for the shipped files in
``train/configs/``), and a checkpoint stores ``RunConfig.to_dict()`` so a model can be
rebuilt from the checkpoint alone: ``RunConfig.from_dict(cfg.to_dict()) == cfg`` exactly.

Reading is strict: an unknown key, a value of the wrong type or an out-of-range value
raises :class:`riotlog.errors.RiotlogError` in one line that names the file and the dotted
key (``model.attitude.d_model``). A key left out takes its default, which is the paper's
number; the shipped ``*-paper.json`` files still spell every relevant number out.

This module does not import torch, so the CLI can read configs without it.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

from riotlog.errors import InputError, RiotlogError
from riotlog.schemas import names

MODEL_KINDS: tuple[str, ...] = names.MODEL_KINDS
ModelKind = Literal[MODEL_KINDS]  # type: ignore[valid-type]  # a str of MODEL_KINDS

# Where the shipped configs live: package data of riotlog.train (pyproject.toml).
_BUILTIN_PACKAGE = "riotlog.train"
_BUILTIN_FOLDER = "configs"


class _BadValue(RiotlogError):
    """A value out of range, raised by a config's ``__post_init__``; carries the key."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.detail = message
        super().__init__(f"key '{key}': {message}")


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise _BadValue(key, message)


@dataclass(frozen=True)
class AttitudeConfig:
    """The attitude network of ARIOT: an encoder-decoder like RIOT's, smaller.

    The paper gives d_model 64 for it (Section "Positional Encoding"); the number of
    layers and heads is shared with the position network in the paper's description of
    "both networks" (2 + 2 layers, 2 heads). ``d_ff`` is not in the paper: 4 x d_model, the
    ratio of "Attention is all you need" (2048 / 512).
    """

    d_model: int = 64
    n_heads: int = 2
    n_encoder_layers: int = 2
    n_decoder_layers: int = 2
    d_ff: int = 256
    dropout: float = 0.2

    def __post_init__(self) -> None:
        _check_transformer(self)


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to build one model (``riotlog.train.models.build_model``).

    Inputs per step: ``n_features`` IMU values (9: gyro 3 rad/s, accelerometer 3 m/s²,
    magnetometer 3 µT, in the order the data loader writes them) and ``n_prior`` position
    prior values (3: the window-relative position at the previous step, m). The models do
    not standardise their inputs: that is the data loader's job.

    Transformer fields (``d_model`` ... ``d_ff``, ``causal_encoder``) are RIOT's, and
    ARIOT's position network's; ``attitude`` is ARIOT's attitude network; ``gru_hidden`` and
    ``gru_layers`` are the GRU baseline's; ``dropout`` and ``leaky_slope`` serve every kind
    (the paper uses one dropout, 0.2, "across each implementation", and defines one
    LeakyReLU, slope 1e-3). Fields a kind does not use are kept (and stored) but ignored.
    ``window`` is the longest sequence a Transformer accepts (its position-encoding table).

    ``d_ff`` (the feed-forward inner size) is not given in the paper: 4 x d_model = 896,
    the ratio of "Attention is all you need".

    ``covariance``: a covariance head beside the position head (RIOT, ARIOT's position
    network, the GRU), giving ``"pos_var"``, the diagonal variance of each step's position
    (:class:`riotlog.train.models.VarianceHead`); trained on the Gaussian NLL after
    ``train.nll_after_epochs`` epochs of the MSE. Not the paper's; off by default.

    ``causal_encoder``: the paper masks the decoder's self-attention only. Its encoder
    input, though, is the IMU concatenated with the position priors, and prior[t + 1] is
    the target position at t: an encoder that sees the whole window can copy the answer
    in cycle 1 (true priors), and its outputs at t would depend on priors after t, which
    recursive inference does not have yet. With ``causal_encoder`` (the default) the
    encoder's self-attention and the decoder's attention over the encoder output are
    causally masked too, so the output at step t depends on inputs at steps <= t only.
    ``False`` gives the paper-literal, bidirectional encoder.
    """

    kind: ModelKind = "riot"
    n_features: int = 9
    n_prior: int = 3
    window: int = 100
    d_model: int = 224
    n_heads: int = 2
    n_encoder_layers: int = 2
    n_decoder_layers: int = 2
    d_ff: int = 896
    dropout: float = 0.2
    leaky_slope: float = 1e-3
    causal_encoder: bool = True
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    gru_hidden: int = 200
    gru_layers: int = 2
    covariance: bool = False

    def __post_init__(self) -> None:
        _require(self.kind in MODEL_KINDS, "kind", f"expected one of {list(MODEL_KINDS)}, got {self.kind!r}")
        for key in ("n_features", "n_prior", "window", "gru_hidden", "gru_layers"):
            value = getattr(self, key)
            _require(value >= 1, key, f"expected an integer >= 1, got {value}")
        _require(self.leaky_slope >= 0.0, "leaky_slope", f"expected >= 0, got {self.leaky_slope}")
        _check_transformer(self)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str | Path = "<model config>") -> ModelConfig:
        return _build(cls, data, source, "")


@dataclass(frozen=True)
class TrainConfig:
    """What a trainer needs beyond the model: optimisation, epochs, seed, device.

    Paper numbers: Adam, lr 1e-3, no weight decay mentioned (0), no gradient clipping
    mentioned (``grad_clip`` 0 = off), 120 epochs with true priors (cycle 1) then 30 with
    the model's own estimated priors (cycle 2), and an attitude network that "converges
    after 300 epochs" (``epochs_attitude``, ARIOT only: the attitude network trained on
    the quaternion loss before the position cycles). The paper gives no batch size; the
    paper configs use 256 (63,614 training windows -> 249 steps per epoch).

    ``device``: "auto" (CUDA if available, else CPU) or anything ``torch.device`` takes.
    """

    seed: int = 1337
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.0
    epochs_cycle1: int = 120
    epochs_cycle2: int = 30
    epochs_attitude: int = 300
    grad_clip: float = 0.0
    device: str = "auto"
    num_workers: int = 0
    #: input features (riotlog.train.data.FEATURE_SETS): imu9 (gyro, accel, mag), imu6, imu9+att
    features: str = names.FEATURES_IMU9
    #: the frame of inputs, targets and priors (riotlog.train.frames): body (the paper's),
    #: level or walk
    input_frame: str = names.FRAME_INPUT_BODY
    #: level and walk frames only: turn each training window (inputs and targets) by a random yaw
    augment_yaw: bool = False
    #: a random constant gyro bias a window, this standard deviation an axis (deg/s); 0: off
    augment_gyro_bias_dps: float = 0.0
    #: shift each training window's inputs against its targets by a random whole number of
    #: samples in [-L, L] (an IMU-ground-truth lag, as OxIOD's two clocks carry); 0: off
    augment_lag_samples: int = 0
    #: a random constant hard-iron offset of the magnetometer a window, this standard
    #: deviation an axis (µT); features with the magnetometer only; 0: off
    augment_hard_iron_ut: float = 0.0
    #: the share of training windows whose position priors are zeroed: the model must then
    #: find the motion from the IMU alone, as recursive inference asks at its start and
    #: wherever its own earlier estimates are off; 0: off (the paper)
    prior_dropout: float = 0.0
    #: a model with a covariance head (``model.covariance``) only: the first position epochs
    #: (cycle 1) that train the mean alone on the position MSE before every later one trains
    #: mean and variance on the Gaussian NLL (TLIO's warm-up: the mean is good before the
    #: variance is fitted to its errors); 0: the NLL from the first epoch
    nll_after_epochs: int = 0

    def __post_init__(self) -> None:
        _require(self.features in (names.FEATURES_IMU9, names.FEATURES_IMU6, names.FEATURES_IMU9_ATT,
                                   names.FEATURES_IMU6_WALK),
                 "features", f"expected imu9, imu6, imu9+att or imu6+walk, got {self.features!r}")
        _require(not (self.features == names.FEATURES_IMU6_WALK
                      and self.input_frame != names.FRAME_INPUT_LEVEL),
                 "features", "imu6+walk is an input of the level frame only")
        _require(self.input_frame in (names.FRAME_INPUT_BODY, *names.FRAMES_INPUT_LEVELLED),
                 "input_frame", f"expected body, level or walk, got {self.input_frame!r}")
        _require(not (self.input_frame in names.FRAMES_INPUT_LEVELLED
                      and self.features == names.FEATURES_IMU9_ATT),
                 "features", f"imu9+att has no meaning in the {self.input_frame} frame: use imu9 or imu6")
        _require(not (self.augment_yaw and self.input_frame not in names.FRAMES_INPUT_LEVELLED),
                 "augment_yaw", "a random yaw is an augmentation of the level and walk frames only")
        _require(0.0 <= self.prior_dropout <= 1.0, "prior_dropout",
                 f"expected a share in [0, 1], got {self.prior_dropout}")
        _require(self.augment_gyro_bias_dps >= 0.0, "augment_gyro_bias_dps",
                 f"expected >= 0, got {self.augment_gyro_bias_dps}")
        _require(self.augment_lag_samples >= 0, "augment_lag_samples",
                 f"expected an integer >= 0, got {self.augment_lag_samples}")
        _require(self.augment_hard_iron_ut >= 0.0, "augment_hard_iron_ut",
                 f"expected >= 0, got {self.augment_hard_iron_ut}")
        _require(not (self.augment_hard_iron_ut > 0.0
                      and self.features in (names.FEATURES_IMU6, names.FEATURES_IMU6_WALK)),
                 "augment_hard_iron_ut", "imu6 inputs have no magnetometer to offset")
        _require(self.batch_size >= 1, "batch_size", f"expected an integer >= 1, got {self.batch_size}")
        _require(self.lr > 0.0, "lr", f"expected > 0, got {self.lr}")
        for key in ("weight_decay", "grad_clip"):
            _require(getattr(self, key) >= 0.0, key, f"expected >= 0, got {getattr(self, key)}")
        for key in ("epochs_cycle1", "epochs_cycle2", "epochs_attitude", "num_workers",
                    "nll_after_epochs"):
            _require(getattr(self, key) >= 0, key, f"expected an integer >= 0, got {getattr(self, key)}")
        _require(self.device != "", "device", "expected 'auto' or a torch device name, got ''")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str | Path = "<train config>") -> TrainConfig:
        return _build(cls, data, source, "")


@dataclass(frozen=True)
class RunConfig:
    """A whole run: ``{"model": {...}, "train": {...}}`` in JSON; a checkpoint stores it."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        t = self.train
        _require(self.model.covariance or t.nll_after_epochs == 0, "train.nll_after_epochs",
                 f"an MSE warm-up before the NLL ({t.nll_after_epochs} epochs) needs a covariance "
                 "head: set model.covariance true, or nll_after_epochs 0")
        position = t.epochs_cycle1 + t.epochs_cycle2
        _require(not self.model.covariance or t.nll_after_epochs < position, "train.nll_after_epochs",
                 f"expected fewer than the {position} position epochs (epochs_cycle1 + "
                 f"epochs_cycle2), or the covariance head is never trained; got {t.nll_after_epochs}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str | Path = "<run config>") -> RunConfig:
        return _build(cls, data, source, "")


def load_config(path: str | Path) -> RunConfig:
    """Read a run config from a JSON file; one-line :class:`RiotlogError` on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RiotlogError(f"{path}: cannot read config: {exc.strerror or exc}") from exc
    return _parse(text, path)


def builtin_config_names() -> list[str]:
    """Names of the configs shipped in ``train/configs/`` ("riot-paper", "gru-small", ...)."""
    folder = resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


def builtin_config(name: str) -> RunConfig:
    """A shipped config by name, e.g. ``builtin_config("riot-small")``."""
    resource = resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER / f"{name}.json"
    if not resource.is_file():
        raise RiotlogError(f"no built-in config named {name!r} (known: {', '.join(builtin_config_names())})")
    return _parse(resource.read_text(encoding="utf-8"), f"{_BUILTIN_FOLDER}/{name}.json")


# -- strict dict -> dataclass ---------------------------------------------------------------

_C = TypeVar("_C")


def _parse(text: str, source: str | Path) -> RunConfig:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(source, exc.lineno, f"invalid JSON: {exc.msg} (column {exc.colno})") from exc
    return _build(RunConfig, data, source, "")


def _check_transformer(cfg: ModelConfig | AttitudeConfig) -> None:
    for key in ("d_model", "n_heads", "d_ff"):
        value = getattr(cfg, key)
        _require(value >= 1, key, f"expected an integer >= 1, got {value}")
    for key in ("n_encoder_layers", "n_decoder_layers"):
        value = getattr(cfg, key)
        _require(value >= 1, key, f"expected an integer >= 1, got {value}")
    _require(
        cfg.d_model % cfg.n_heads == 0,
        "d_model",
        f"expected a multiple of n_heads ({cfg.n_heads}), got {cfg.d_model}",
    )
    _require(cfg.d_model % 2 == 0, "d_model", f"expected an even number (sin/cos pairs), got {cfg.d_model}")
    _require(0.0 <= cfg.dropout < 1.0, "dropout", f"expected 0 <= dropout < 1, got {cfg.dropout}")


def _fields(cls: type) -> Iterator[tuple[str, Any]]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        yield f.name, hints[f.name]


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, Mapping):
        return "an object"
    if isinstance(value, list):
        return "an array"
    name = {bool: "boolean", int: "integer", float: "number", str: "string"}.get(type(value), type(value).__name__)
    return f"{name} {json.dumps(value)}"


def _convert(value: Any, kind: Any, key: str, source: str | Path) -> Any:
    """Check one JSON value against a field type; ints are accepted for floats."""

    def bad(expected: str) -> InputError:
        return InputError(source, None, f"key '{key}': expected {expected}, got {_describe(value)}")

    if dataclasses.is_dataclass(kind):
        if not isinstance(value, Mapping):
            raise bad("an object")
        return _build(kind, value, source, key + ".")
    if typing.get_origin(kind) is Literal:
        choices = typing.get_args(kind)
        if not isinstance(value, str) or value not in choices:
            raise bad(f"one of {list(choices)}")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    raise TypeError(f"config field type {kind!r} is not supported")  # a bug, not user input


def _build(cls: type[_C], data: Any, source: str | Path, prefix: str) -> _C:
    if not isinstance(data, Mapping):
        where = f"key '{prefix[:-1]}'" if prefix else "top level"
        raise InputError(source, None, f"{where}: expected an object, got {_describe(data)}")
    types_by_name = dict(_fields(cls))
    for key in data:
        if key not in types_by_name:
            hint = difflib.get_close_matches(str(key), list(types_by_name), n=1)
            suggestion = f"did you mean '{prefix}{hint[0]}'? " if hint else ""
            raise InputError(
                source,
                None,
                f"unknown key '{prefix}{key}' ({suggestion}known keys: {', '.join(types_by_name)})",
            )
    kwargs = {key: _convert(data[key], types_by_name[key], prefix + key, source) for key in data}
    try:
        return cls(**kwargs)
    except _BadValue as exc:
        raise InputError(source, None, f"key '{prefix}{exc.key}': {exc.detail}") from exc


__all__ = [
    "MODEL_KINDS",
    "AttitudeConfig",
    "ModelConfig",
    "ModelKind",
    "RunConfig",
    "TrainConfig",
    "builtin_config",
    "builtin_config_names",
    "load_config",
]


# --- what a config implies -----------------------------------------------------------------
def nll_epoch(cfg: RunConfig, epoch: int) -> bool:
    """Whether epoch ``epoch`` (0-based, of :func:`schedule`) trains on the Gaussian NLL: a
    position epoch (cycle 1 or 2) of a model with a covariance head, after the first
    ``train.nll_after_epochs`` position epochs."""
    if not cfg.model.covariance:
        return False
    plan = schedule(cfg)
    return plan[epoch] > 0 and sum(c > 0 for c in plan[: epoch + 1]) > cfg.train.nll_after_epochs


def schedule(cfg: RunConfig) -> list[int]:
    """The cycle of every epoch: ``[0] * epochs_attitude`` (ARIOT only) + ``[1] * ...`` + ``[2] * ...``."""
    t = cfg.train
    attitude = t.epochs_attitude if cfg.model.kind == "ariot" else 0
    return [0] * attitude + [1] * t.epochs_cycle1 + [2] * t.epochs_cycle2


def input_features(cfg: RunConfig) -> str:
    """The run's input feature set (riotlog.train.data.FEATURE_SETS): ``train.features`` if the
    config has that field, else ``imu9``."""
    return cfg.train.features


def resolve_config(model_kind: str, config: RunConfig | Path | str | None) -> RunConfig:
    """``config``: a RunConfig, a JSON file, a built-in's name ("riot-small"), or None for
    ``<model_kind>-small``. Its model kind must be ``model_kind``."""
    if config is None:
        cfg, source = builtin_config(f"{model_kind}-small"), f"built-in {model_kind}-small"
    elif isinstance(config, RunConfig):
        cfg, source = config, "the given config"
    else:
        path = Path(config)
        if isinstance(config, Path) or path.suffix == ".json" or path.exists():
            cfg, source = load_config(path), str(path)
        else:
            cfg, source = builtin_config(str(config)), f"built-in {config}"
    if cfg.model.kind != model_kind:
        raise RiotlogError(f"{source}: a config for model {cfg.model.kind!r}, not {model_kind!r}")
    return cfg
