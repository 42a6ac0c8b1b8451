"""Identification files: which model, which data, which parameters are free, which additions.

A TOML file (``docs/identify-format.md`` is the reference) read and checked completely before
anything runs; every problem is one :class:`FileError` line ``<file>: <field>: <problem>``.

>>> spec = IdentifySpec.model_validate({
...     "identify": {"name": "demo", "seed": 1},
...     "model": {"kind": "1mass"},
...     "data": {"fit": "bode.csv"},
...     "free": [{"name": "layshaft_ratio", "low": 0.05, "high": 1.0}],
...     "additions": {"candidates": ["none", "delay"]},
... })
>>> spec.candidate_additions()
[(), ('delay',)]
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from swashlab.design.identify.additions import ADDITIONS
from swashlab.models.errors import FileError, MissingFile
from swashlab.models.parameters import PlantParameters

__all__ = ["IdentifySpec", "load_identify"]

_PLANT = PlantParameters.names()
_ADDITION_PARAMETERS = {p.name: a.name for a in ADDITIONS.values() for p in a.parameters}


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Info(_Table):
    """``[identify]``: name (names the results folder), seed, starts, selection rule."""

    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    description: str = ""
    seed: int = Field(ge=0)
    starts: int = Field(default=6, ge=1, le=100)
    results: str | None = None
    selection: Literal["validation", "aic", "bic"] = "validation"


class Model(_Table):
    """``[model]``: plant kind, hydraulics and an optional base parameter file."""

    kind: Literal["1mass", "2mass", "3mass"] = "1mass"
    hydraulics: Literal["linear", "nonlinear"] = "linear"
    parameters: str | None = None


class Data(_Table):
    """``[data]``: Bode files (fitted, validation) or a time log (and a validation log, also in
    ``validation``), and the noise levels."""

    fit: str | None = None
    validation: str | None = None
    log: str | None = None
    sigma_amplitude_db: float = Field(default=0.1, gt=0, allow_inf_nan=False)
    sigma_phase_deg: float = Field(default=1.0, gt=0, allow_inf_nan=False)
    sigma_position_m: float = Field(default=1e-5, gt=0, allow_inf_nan=False)
    static_load_n: float = Field(default=0.0, allow_inf_nan=False)
    interval: int = Field(default=50, ge=1, le=1000)

    @model_validator(mode="after")
    def _one_kind(self) -> Data:
        if (self.fit is None) == (self.log is None):
            raise ValueError("give either fit (a Bode CSV) or log (a time log)")
        return self


class Free(_Table):
    """``[[free]]``: a fitted parameter with its bounds (SI) and scaling."""

    name: str
    low: float = Field(allow_inf_nan=False)
    high: float = Field(allow_inf_nan=False)
    initial: float | None = Field(default=None, allow_inf_nan=False)
    log: bool | None = None

    @field_validator("name")
    @classmethod
    def _known(cls, value: str) -> str:
        if value not in _PLANT and value not in _ADDITION_PARAMETERS:
            raise ValueError(f"unknown parameter {value!r} (plant or addition parameter)")
        return value

    @model_validator(mode="after")
    def _bounds(self) -> Free:
        if self.low >= self.high:
            raise ValueError(f"low must be below high ({self.low:g} >= {self.high:g})")
        if self.uses_log and self.low <= 0:
            raise ValueError(f"log scaling needs low > 0, got {self.low:g}")
        if self.initial is not None and not self.low <= self.initial <= self.high:
            raise ValueError(f"initial {self.initial:g} is outside [low, high]")
        return self

    @property
    def uses_log(self) -> bool:
        return self.name in _PLANT if self.log is None else self.log


class Additions(_Table):
    """``[additions]``: candidate structures ("none", "delay", "delay+valve_lag", …)."""

    candidates: list[str] = Field(default_factory=lambda: ["none"], min_length=1)

    @field_validator("candidates")
    @classmethod
    def _known(cls, value: list[str]) -> list[str]:
        for item in value:
            for part in item.split("+"):
                if part != "none" and part not in ADDITIONS:
                    raise ValueError(
                        f"unknown addition {part!r}; expected none or {', '.join(ADDITIONS)}"
                    )
        return value


class NextTests(_Table):
    """``[next_tests]``: the rig's limits for the proposed bench tests."""

    frequency_range_hz: tuple[float, float] = (0.1, 7.0)
    amplitude_m: float = Field(default=0.01, gt=0, le=0.04)
    grid: int = Field(default=60, ge=2, le=2000)
    steps: bool = True
    step_duration_s: float = Field(default=1.0, gt=0, le=60)
    step_rate_hz: float = Field(default=1000.0, ge=10, le=20000)

    @field_validator("frequency_range_hz")
    @classmethod
    def _range(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not (0 < value[0] < value[1] and math.isfinite(value[1])):
            raise ValueError(f"must be [low, high] with 0 < low < high, got {list(value)}")
        return value


class IdentifySpec(_Table):
    """A whole identification file."""

    identify: Info
    model: Model = Field(default_factory=Model)
    data: Data
    free: list[Free] = Field(min_length=1)
    additions: Additions = Field(default_factory=Additions)
    next_tests: NextTests = Field(default_factory=NextTests)

    @model_validator(mode="after")
    def _consistent(self) -> IdentifySpec:
        names = [f.name for f in self.free]
        for i, name in enumerate(names):
            if names.index(name) != i:
                raise _Issue(("free", i, "name"), f"{name} is free twice")
        used = {a for c in self.candidate_additions() for a in c}
        for i, f in enumerate(self.free):
            owner = _ADDITION_PARAMETERS.get(f.name)
            if owner is not None and owner not in used:
                raise _Issue(
                    ("free", i, "name"), f"{f.name} belongs to addition {owner}, in no candidate"
                )
        return self

    def candidate_additions(self) -> list[tuple[str, ...]]:
        return [
            tuple(p for p in item.split("+") if p != "none") for item in self.additions.candidates
        ]


class _Issue(ValueError):
    def __init__(self, loc: tuple, problem: str) -> None:
        super().__init__(problem)
        self.loc, self.problem = loc, problem


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def load_identify(path: str | Path) -> tuple[IdentifySpec, Path, str]:
    """(spec, folder of the file, sha256 of its bytes); problems are :class:`FileError`."""
    label = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise MissingFile(label, "", "no such identification file") from None
    except OSError as exc:
        raise FileError(label, "", f"cannot read ({exc.strerror})") from None
    try:
        data: dict[str, Any] = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise FileError(label, "", f"invalid TOML ({exc})") from None
    try:
        spec = IdentifySpec.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        loc = tuple(error["loc"])
        message = error["msg"].removeprefix("Value error, ")
        context = error.get("ctx", {}).get("error")
        if isinstance(context, _Issue):
            loc, message = context.loc, context.problem
        if error["type"] == "extra_forbidden":
            message = "unknown key"
        raise FileError(label, _dotted(loc), message) from None
    return spec, Path(path).resolve().parent, hashlib.sha256(raw).hexdigest()
