"""``LAKE/runs/<version>/run.json``: what a training run is, one typed record.

:class:`RunInfo` is the one definition of run.json's fields. The trainer writes it
(:func:`encode`), ``riotlog.train.runs`` reads it back (:func:`decode`) for inference, the
runs listing and ``riotlog reproduce``, and the catalog's ``runs`` view reads the files with
the columns :data:`SQL_COLUMNS` (DuckDB types) and, empty, :data:`ARROW_SCHEMA`.

Reading is lenient where a run written by an earlier riotlog lacks a field (it takes its
default: ``stride`` None means half the window, ``features`` ``imu9``, ``input_frame``
``body``; a field of the results not written yet, None) and ignores keys it does not know;
it is strict about types: a field of the wrong type is a :class:`RunInfoError` naming the
key, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa

from riotlog.schemas import names

#: DuckDB type -> (Arrow type, the JSON value types it holds, what the error says is expected)
_TYPES: dict[str, tuple[pa.DataType, tuple[type, ...], str]] = {
    "VARCHAR": (pa.string(), (str,), "a string"),
    "INTEGER": (pa.int32(), (int,), "an integer"),
    "BIGINT": (pa.int64(), (int,), "an integer"),
    "DOUBLE": (pa.float64(), (int, float), "a number"),
    "JSON": (pa.string(), (dict,), "an object"),
}
_REQUIRED = dataclasses.MISSING


def _f(sql: str, default: Any = None) -> Any:
    return field(default=default, metadata={"sql": sql})


class RunInfoError(ValueError):
    """A run.json that is not one: bad JSON, a missing field or a value of the wrong type.
    ``line``: where the JSON breaks (None: a field's fault); ``detail``: what is wrong."""

    def __init__(self, detail: str, line: int | None = None) -> None:
        self.detail, self.line = detail, line
        super().__init__(detail if line is None else f"line {line}: {detail}")


@dataclass(frozen=True, kw_only=True)
class RunInfo:
    """One run's run.json, its fields in the file's order."""

    version: str = _f("VARCHAR", _REQUIRED)  #: the run's name, its folder's
    model: str = _f("VARCHAR", _REQUIRED)  #: one of names.MODEL_KINDS
    split: str = _f("VARCHAR", _REQUIRED)  #: the split it was trained on
    split_sql_sha256: str | None = _f("VARCHAR")  #: the split's SQL, hashed
    table_hashes: dict[str, str] | None = _f("JSON")  #: table -> sha256, as the split saw them
    window: int = _f("INTEGER", _REQUIRED)  #: samples a window
    stride: int | None = _f("INTEGER")  #: samples between windows; None: window // 2
    features: str = _f("VARCHAR", names.FEATURES_IMU9)  #: names.FEATURES_*
    input_frame: str = _f("VARCHAR", names.FRAME_INPUT_BODY)  #: names.FRAME_INPUT_*
    #: the field learned from the training sequences (riotlog.train.field); None: none
    magnetic_field: dict[str, Any] | None = _f("JSON")
    config: dict[str, Any] | None = _f("JSON")  #: RunConfig.to_dict()
    norm: dict[str, Any] | None = _f("JSON")  #: NormStats.to_dict()
    #: an ensemble's members (``{"members": [{"version", "seed", "sha256"}, ...]}``, see
    #: :class:`EnsembleMember`); None: a single run
    ensemble: dict[str, Any] | None = _f("JSON")
    n_train: int | None = _f("BIGINT")  #: train windows
    n_val: int | None = _f("BIGINT")  #: validation windows
    code_version: str | None = _f("VARCHAR")  #: riotlog's version
    git_commit: str | None = _f("VARCHAR")  #: the source tree's commit, if git tracks it
    world_size: int | None = _f("INTEGER")  #: torchrun processes
    device: str | None = _f("VARCHAR")  #: the torch device of rank 0
    epochs: int | None = _f("INTEGER")  #: epochs done
    epochs_planned: int | None = _f("INTEGER")  #: epochs of the schedule
    cycle: int | None = _f("INTEGER")  #: the cycle of the last epoch done
    steps: int | None = _f("BIGINT")  #: optimizer steps done
    best_val_loss: float | None = _f("DOUBLE")  #: m^2, the lowest validation loss
    best_epoch: int | None = _f("INTEGER")  #: the epoch that had it
    seconds: float | None = _f("DOUBLE")  #: s of training, all calls
    created: str | None = _f("VARCHAR")  #: UTC, ISO 8601
    updated: str | None = _f("VARCHAR")  #: UTC, ISO 8601

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def members(self) -> tuple[EnsembleMember, ...]:
        """An ensemble's members, in order; () for a single run."""
        if self.ensemble is None:
            return ()
        return tuple(EnsembleMember(**m) for m in self.ensemble["members"])

    @classmethod
    def from_dict(cls, data: Any) -> RunInfo:
        """Checked as the module docstring says; :class:`RunInfoError` in one line."""
        if not isinstance(data, dict):
            raise RunInfoError(f"expected a JSON object, got {type(data).__name__}")
        values = {}
        for f in dataclasses.fields(cls):
            if f.name not in data or data[f.name] is None:
                if f.default is _REQUIRED:
                    raise RunInfoError(f"key '{f.name}': missing (every run.json has "
                                       f"{', '.join(REQUIRED)})")
                continue
            value = data[f.name]
            _, kinds, expected = _TYPES[f.metadata["sql"]]
            if isinstance(value, bool) or not isinstance(value, kinds):
                raise RunInfoError(f"key '{f.name}': expected {expected}, got {value!r}")
            values[f.name] = float(value) if f.metadata["sql"] == "DOUBLE" else value
        if "ensemble" in values:
            _check_ensemble(values["ensemble"])
        return cls(**values)


@dataclass(frozen=True)
class EnsembleMember:
    """One member run of an ensemble, as the ensemble's run.json lists it."""

    version: str  #: the member's run, ``<ensemble>-s<i>``
    seed: int  #: its train.seed
    sha256: str  #: of the member's weights file (best.pt) when the ensemble was made

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def ensemble_field(members: list[EnsembleMember]) -> dict[str, Any]:
    """RunInfo.ensemble of ``members``."""
    return {"members": [m.to_dict() for m in members]}


def _check_ensemble(value: dict[str, Any]) -> None:
    members = value.get("members")
    expected = "expected {\"members\": [{\"version\": str, \"seed\": int, \"sha256\": str}, ...]}"
    if not isinstance(members, list) or not members:
        raise RunInfoError(f"key 'ensemble': {expected}, got {value!r}")
    for i, m in enumerate(members):
        ok = (isinstance(m, dict) and set(m) == {"version", "seed", "sha256"}
              and isinstance(m["version"], str) and isinstance(m["sha256"], str)
              and isinstance(m["seed"], int) and not isinstance(m["seed"], bool))
        if not ok:
            raise RunInfoError(f"key 'ensemble': member {i + 1} is {m!r}; {expected}")


REQUIRED = tuple(f.name for f in dataclasses.fields(RunInfo) if f.default is _REQUIRED)
#: run.json's fields as the catalog's DuckDB ``read_json`` reads them: name -> DuckDB type
SQL_COLUMNS = {f.name: f.metadata["sql"] for f in dataclasses.fields(RunInfo)}
#: the ``runs`` view's columns (JSON fields as their text)
ARROW_SCHEMA = pa.schema([pa.field(k, _TYPES[v][0]) for k, v in SQL_COLUMNS.items()])


def encode(info: RunInfo) -> bytes:
    """run.json's bytes: the fields in order, indented, a final newline."""
    return (json.dumps(info.to_dict(), indent=2) + "\n").encode()


def decode(data: bytes | str) -> RunInfo:
    """A run.json's bytes back; :class:`RunInfoError` (with the line where the JSON breaks)."""
    try:
        obj = json.loads(data)
    except json.JSONDecodeError as exc:
        raise RunInfoError(f"invalid JSON: {exc.msg}", exc.lineno) from exc
    except UnicodeDecodeError as exc:
        raise RunInfoError(f"not UTF-8 text ({exc.reason})") from exc
    return RunInfo.from_dict(obj)
