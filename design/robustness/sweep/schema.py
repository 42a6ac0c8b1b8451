"""The sweep file's tables: pydantic models of ``[sweep]``, ``[design]``, ``[ranges]``.

Only the file's shape and values are checked here; what the design and ranges resolve to
(study results, gain-table rows, valid parameter ends) is :mod:`.resolve`'s job.
"""

from __future__ import annotations

import math
import re
import typing
from collections.abc import Mapping
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    PlainValidator,
    field_validator,
    model_validator,
)

from swashlab.design.limits import MAX_GRID_POINTS, MAX_SWEEP_SAMPLES
from swashlab.design.loop.controller import (
    DESIGN_ALIASES,
    ControllerParameters,
    controller_parameter_info,
)
from swashlab.design.study.schema import Constraint, ResultsFolder, ResultsName, Structure
from swashlab.design.study.validation import (
    FieldIssue,
    error_message,
    short,
    table_at,
    table_keys,
    unknown_choice,
)
from swashlab.models.parameters import PlantParameters, parameter_info

__all__ = [
    "CONTROLLER",
    "MAX_ROWS",
    "PLANT",
    "SAMPLERS",
    "UNITS",
    "DesignTable",
    "Range",
    "RangeSpec",
    "Sampler",
    "SweepFile",
    "SweepInfo",
    "SweepModel",
    "canonical",
    "issue_message",
]

Sampler = Literal["grid", "vertices", "sobol", "lhs", "montecarlo"]
SAMPLERS: tuple[str, ...] = typing.get_args(Sampler)
MAX_ROWS = MAX_SWEEP_SAMPLES
"""The most samples a sweep may draw (a grid or vertex count above it is refused)."""
PLANT = PlantParameters.names()
"""Plant parameter names a sweep can set or vary."""
CONTROLLER = ControllerParameters.names()
"""Controller parameter names a sweep can set or vary."""
UNITS = {i.name: i.unit for i in parameter_info()} | {
    i["name"]: i["unit"] for i in controller_parameter_info()
}
"""Parameter name -> unit, for the summary's range table."""
_PCT_RE = re.compile(r"\s*(?:±|\+-|\+/-)\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*%\s*")


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class RangeSpec(NamedTuple):
    """A range as written: absolute ``[low, high]`` or ``±pct`` % of the nominal value."""

    low: float | None
    high: float | None
    pct: float | None

    def resolve(self, nominal: float) -> tuple[float, float]:
        """``(low, high)``: as given, or ``nominal`` ± ``pct`` per cent."""
        if self.pct is None:
            return float(self.low), float(self.high)  # type: ignore[arg-type]
        a, b = nominal * (1.0 - self.pct / 100.0), nominal * (1.0 + self.pct / 100.0)
        return (min(a, b), max(a, b))

    def to_toml(self) -> Any:
        """The range as written in a sweep file."""
        return [self.low, self.high] if self.pct is None else {"pct": self.pct}


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} must be a number, got {short(value)}")
    if not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _range(value: Any) -> RangeSpec:
    """``[low, high]``, ``{ pct = P }`` or ``"±P%"``."""
    pct: Any = None
    if isinstance(value, list | tuple):
        if len(value) != 2:
            raise ValueError(f"must be [low, high] (two numbers), got {len(value)} entries")
        low, high = _number(value[0], "low"), _number(value[1], "high")
        if low >= high:
            raise ValueError(f"low must be below high ({low} >= {high})")
        return RangeSpec(low, high, None)
    if isinstance(value, dict):
        if set(value) != {"pct"}:
            extra = sorted(set(value) - {"pct"})
            raise ValueError(
                f"unknown key {extra[0]!r}; a relative range is {{ pct = P }}"
                if extra
                else "missing pct (a relative range is { pct = P })"
            )
        pct = value["pct"]
    elif isinstance(value, str):
        match = _PCT_RE.fullmatch(value)
        if not match:
            raise ValueError(f"expected '±P%' such as '±30%', got {value!r}")
        pct = float(match[1])
    else:
        raise ValueError(f"must be [low, high], {{ pct = P }} or '±P%', got {short(value)}")
    pct = _number(pct, "pct")
    if pct <= 0:
        raise ValueError(f"pct must be > 0, got {pct}")
    return RangeSpec(None, None, pct)


Range = Annotated[RangeSpec, PlainValidator(_range)]


class SweepInfo(_Table):
    """``[sweep]``: name, seed, sampler, budget, results folder and stored precision."""

    name: ResultsName
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = 0
    samples: Annotated[int, Field(ge=1, le=MAX_ROWS)] = 10_000
    sampler: Sampler = "sobol"
    grid_points: Annotated[int, Field(ge=2, le=MAX_GRID_POINTS)] = 5
    results: ResultsFolder = None
    precision: Literal["float32", "float64"] = "float32"
    usage_frequency_hz: Annotated[FiniteFloat, Field(gt=0)] | None = None
    """Frequency [Hz] of the 1 cm pilot sine for the usage limits; default each sample's own
    rotor bandwidth, or the guaranteed bandwidth of a robust study's design."""


def canonical(name: str) -> str:
    """A parameter's own name for a design alias (``K_ls`` -> ``layshaft_ratio``)."""
    return DESIGN_ALIASES.get(name, name)


def _check_parameter_names(names, clash: str) -> None:
    """Every name a known parameter (aliases allowed), none naming one twice."""
    seen: dict[str, str] = {}
    for name in names:
        target = canonical(name)
        if target not in (*PLANT, *CONTROLLER):
            choices = (*DESIGN_ALIASES, *PLANT, *CONTROLLER)
            raise FieldIssue((name,), unknown_choice(name, choices, "parameter "))
        if target in seen:
            raise FieldIssue((name,), f"{name} and {seen[target]} " + clash.format(target=target))
        seen[target] = name


class DesignTable(_Table):
    """``[design]``: a study file (its result's best design), a gain-table row, or inline."""

    study: str | None = None
    table: str | None = None
    row: Annotated[int, Field(ge=0)] = 0
    kind: Literal["2mass", "3mass"] | None = None
    values: dict[str, FiniteFloat] = Field(default_factory=dict)
    structure: Structure | None = None

    @field_validator("values")
    @classmethod
    def _values(cls, value: dict[str, float]) -> dict[str, float]:
        _check_parameter_names(value, "both set {target}")
        return value

    @model_validator(mode="after")
    def _one(self) -> DesignTable:
        given = [k for k in ("study", "table", "kind") if getattr(self, k) is not None]
        if not given:
            raise FieldIssue(
                (),
                "missing; give study = 'FILE' (its result's best design), table = 'FILE' with "
                "row = N (a gain-table row), or kind = '2mass'/'3mass' with values and structure",
            )
        if len(given) > 1:
            raise FieldIssue(
                (given[1],), f"give one of study, table or kind, not {' and '.join(given)}"
            )
        if self.table is not None:
            for key in ("values", "structure"):
                if getattr(self, key):
                    raise FieldIssue((key,), "only with kind (the table row fixes the design)")
            return self
        if self.study is not None:
            if self.kind is not None:
                raise FieldIssue(("kind",), "give study or kind, not both")
            for key in ("values", "structure"):
                if getattr(self, key):
                    raise FieldIssue((key,), "only with kind (the study's result fixes the design)")
            if not self.study.strip():
                raise FieldIssue(("study",), "must be a study file path")
        return self


class SweepModel(_Table):
    """``[model]``: ``parameters = "FILE"``, a parameter set (e.g. from ``swashlab identify``,
    relative to the sweep file) under the design; the design's own values win over it."""

    parameters: Annotated[str, Field(min_length=1)]


class SweepFile(_Table):
    """The whole file; build it with :func:`load_sweep` or :meth:`Sweep.from_dict`."""

    sweep: SweepInfo
    model: SweepModel | None = None
    design: DesignTable
    ranges: dict[str, Range]
    constraints: Annotated[tuple[Constraint, ...], Field(strict=False)] | None = None

    @field_validator("ranges")
    @classmethod
    def _ranges(cls, value: dict[str, RangeSpec]) -> dict[str, RangeSpec]:
        if not value:
            raise ValueError("needs at least one parameter range")
        _check_parameter_names(value, "are the same parameter")
        return value

    def to_dict(self) -> dict[str, Any]:
        """The plan as plain data (what is recorded and fingerprinted)."""
        data = self.model_dump(mode="json", exclude_none=True, exclude={"ranges"})
        data["ranges"] = {k: v.to_toml() for k, v in self.ranges.items()}
        return data


def issue_message(error: Mapping[str, Any]) -> tuple[tuple[str | int, ...], str]:
    """(loc, one-line message) of a pydantic error in a sweep file (unknown keys list the
    table's keys)."""
    loc, kind = tuple(error["loc"]), error["type"]
    if kind == "missing" and len(loc) == 1:
        return loc, f"missing (the [{loc[0]}] table is required)"
    if kind == "extra_forbidden":
        table = table_at(SweepFile, loc[:-1])
        keys = f"; expected one of {', '.join(table_keys(table))}" if table else ""
        return loc, f"unknown key{keys}"
    return error_message(error)
