"""Parameter-range robustness sweeps: one design, many plants, the spread of its metrics.

A sweep file (TOML, ``docs/sweep-format.md``) names a design (a study's best design, or one
given inline), ranges of plant (or servo) parameters and a sampler. :func:`run_sweep` draws the
samples (the nominal design is always sample 0), evaluates them in chunks, streams every chunk
to ``samples.parquet`` (one row group per chunk) and writes ``summary.json`` / ``summary.md``
(stable fraction, yield against the study's constraints, worst cases, percentiles, the nominal
sample) and plots, all atomically.

Two engines: ``"batch"`` is :class:`~swashlab.design.batch.BatchEvaluator` as it is;
``"fast"`` (default, about five times faster) is :class:`SweepEvaluator`, which computes only
what a sweep reports, shares one eigen-decomposition of the closed loop per sample between the
rotor channel's metrics (:mod:`.batch_metrics`' certified modal algorithm, so identical
numbers), the usage amplitudes and the phase margin, and builds the matrices with compiled C
(:mod:`.compiled`). They agree to 1e-9 (tests) except where BatchEvaluator's 90-point margin
grid misses a gain crossover; the fast engine brackets every one and matches
:func:`~swashlab.design.evaluation.evaluate`.

>>> sweep = Sweep.from_dict({
...     "sweep": {"name": "demo", "samples": 64},
...     "design": {"kind": "2mass", "values": {"K_ls": 0.147}},
...     "ranges": {"rotor_mass": {"pct": 30}},
... })
>>> [round(v, 3) for v in sweep.ranges["rotor_mass"]]
[38.538, 71.57]
>>> bad = {**sweep.plan.to_dict(), "ranges": {"rotor_mass": [20.0, 10.0]}}
>>> try:
...     Sweep.from_dict(bad)
... except StudyError as exc:
...     print(exc)
<dict>: ranges.rotor_mass: low must be below high (20.0 >= 10.0)
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import difflib
import hashlib
import json
import math
import os
import platform
import re
import tempfile
import threading
import time
import types
import typing
import warnings
from collections.abc import Iterator, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    PlainValidator,
    ValidationError,
    field_validator,
    model_validator,
)

from swashlab.models.parameters import PlantParameters, parameter_info, thesis

from . import batch_metrics as _bm
from .controller import (
    DESIGN_ALIASES,
    ControllerParameters,
    controller_parameter_info,
)
from .evaluation import Design
from .modal import direct_response, phase_margins_from_t
from .records import save_figure_atomic, write_text_atomic
from .schema_errors import (
    PARAMETER_NEEDS,
    FieldIssue,
    dotted,
    error_message,
    parameter_message,
    short,
    unknown_choice,
)
from .study import (
    HARDWARE_LIMITS,
    METRICS,
    Constraint,
    Structure,
    StudyError,
    check_name,
    check_results,
    load_study,
    read_toml,
)

__all__ = [
    "DEFAULT_HEATMAP",
    "SAMPLERS",
    "SUMMARY_METRICS",
    "Sweep",
    "SweepEvaluator",
    "format_value",
    "json_number",
    "load_sweep",
    "plot_heatmap",
    "run_sweep",
    "sample_unit",
]

Sampler = Literal["grid", "vertices", "sobol", "lhs", "montecarlo"]
SAMPLERS: tuple[str, ...] = typing.get_args(Sampler)
SAMPLES_FILE = "samples.parquet"
SUMMARY_FILE = "summary.json"
MAX_ROWS = 10_000_000
SUMMARY_METRICS = ("x_R.bandwidth_hz", "x_R.peak_db", "x_R.peak_hz", "phase_margin_deg")
"""The metrics whose 5th/50th/95th percentiles the summary reports (rotor output x_R)."""
DEFAULT_HEATMAP = "x_R.peak_db"
HISTOGRAMS = (
    ("x_R.bandwidth_hz", "x_R bandwidth [Hz]"),
    ("x_R.peak_db", "x_R resonant peak [dB re DC]"),
    ("phase_margin_deg", "phase margin at the valve [deg]"),
)
_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
_PCT_RE = re.compile(r"\s*(?:±|\+-|\+/-)\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*%\s*")
_PLANT = PlantParameters.names()
_CONTROLLER = ControllerParameters.names()
_UNITS = {i.name: i.unit for i in parameter_info()} | {
    i["name"]: i["unit"] for i in controller_parameter_info()
}
_CHANNEL_KEYS = ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz", "has_peak")


# --------------------------------------------------------------------------------------------
# the file format
# --------------------------------------------------------------------------------------------


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class RangeSpec(NamedTuple):
    """A range as written: absolute ``[low, high]`` or ``±pct`` % of the nominal value."""

    low: float | None
    high: float | None
    pct: float | None

    def resolve(self, nominal: float) -> tuple[float, float]:
        if self.pct is None:
            return float(self.low), float(self.high)  # type: ignore[arg-type]
        a, b = nominal * (1.0 - self.pct / 100.0), nominal * (1.0 + self.pct / 100.0)
        return (min(a, b), max(a, b))

    def to_toml(self) -> Any:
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

    name: str
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = 0
    samples: Annotated[int, Field(ge=1, le=MAX_ROWS)] = 10_000
    sampler: Sampler = "sobol"
    grid_points: Annotated[int, Field(ge=2)] = 5
    results: str | None = None
    precision: Literal["float32", "float64"] = "float32"
    usage_frequency_hz: Annotated[FiniteFloat, Field(gt=0)] | None = None
    """Frequency [Hz] of the 1 cm pilot sine for the usage limits; default each sample's own
    rotor bandwidth, or the guaranteed bandwidth of a robust study's design."""

    @field_validator("name")
    @classmethod
    def _name(cls, value: str) -> str:
        return check_name(value)

    @field_validator("results")
    @classmethod
    def _results(cls, value: str | None) -> str | None:
        return check_results(value)


def _canonical(name: str) -> str:
    return DESIGN_ALIASES.get(name, name)


def _check_parameter_names(names, clash: str) -> None:
    """Every name a known parameter (aliases allowed), none naming one twice."""
    seen: dict[str, str] = {}
    for name in names:
        target = _canonical(name)
        if target not in (*_PLANT, *_CONTROLLER):
            choices = (*DESIGN_ALIASES, *_PLANT, *_CONTROLLER)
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


class SweepFile(_Table):
    """The whole file; build it with :func:`load_sweep` or :meth:`Sweep.from_dict`."""

    sweep: SweepInfo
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
        data = self.model_dump(mode="json", exclude_none=True, exclude={"ranges"})
        data["ranges"] = {k: v.to_toml() for k, v in self.ranges.items()}
        return data


def _keys(cls: type[BaseModel]) -> list[str]:
    return [f.alias or n for n, f in cls.model_fields.items()]


def _table_at(loc: tuple[str | int, ...]) -> type[BaseModel] | None:
    cls: Any = SweepFile
    for part in loc:
        if isinstance(part, int):
            continue
        fields = cls.model_fields if isinstance(cls, type) and issubclass(cls, BaseModel) else {}
        if part not in fields:
            return None
        cls = _table_in(fields[part].annotation)
        if cls is None:
            return None
    return cls


def _table_in(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _table_in(arg)
        if found is not None:
            return found
    return None


def _message(error: Mapping[str, Any]) -> tuple[tuple[str | int, ...], str]:
    """(loc, one-line message) of a pydantic error in a sweep file."""
    loc, kind = tuple(error["loc"]), error["type"]
    if kind == "missing" and len(loc) == 1:
        return loc, f"missing (the [{loc[0]}] table is required)"
    if kind == "extra_forbidden":
        table = _table_at(loc[:-1])
        keys = f"; expected one of {', '.join(_keys(table))}" if table else ""
        return loc, f"unknown key{keys}"
    return error_message(error)


# --------------------------------------------------------------------------------------------
# the validated sweep
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep: the plan, the resolved design, ranges and constraints."""

    plan: SweepFile
    source: str
    design: Design
    ranges: dict[str, tuple[float, float]]
    """Canonical parameter name -> (low, high), in file order."""
    constraints: tuple[Constraint, ...]
    constraints_from: str
    origin: dict[str, Any]
    base_dir: Path | None = None
    file_hash: str | None = None
    samples_override: int | None = None

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        source: str = "<dict>",
        *,
        base_dir: Path | None = None,
        file_hash: str | None = None,
        overrides: Mapping[str, float] | None = None,
    ) -> Sweep:
        """Validate a parsed sweep; every problem is one :class:`StudyError` line.

        ``overrides`` (parameter name -> value, e.g. from ``swashlab sweep --set``) change the
        resolved design, whatever its source; errors name them as ``--set NAME``.
        """
        if not isinstance(data, Mapping):
            raise StudyError(source, "", f"a sweep must be a table, got {short(data)}")
        try:
            plan = SweepFile.model_validate(dict(data))
        except ValidationError as exc:
            loc, message = _message(exc.errors()[0])
            raise StudyError(source, dotted(loc), message) from None
        base = base_dir if base_dir is not None else Path.cwd()
        design, origin, study_constraints = _resolve_design(plan.design, source, base)
        if overrides:
            design = _override(design, overrides, source)
            origin = {**origin, "overrides": {k: float(v) for k, v in overrides.items()}}
        ranges = _resolve_ranges(plan, design, source)
        if plan.constraints is not None:
            constraints, origin_c = plan.constraints, "the sweep file"
            field = "constraints"
        elif study_constraints is not None:
            constraints, origin_c = study_constraints, f"study {plan.design.study}"
            field = "design.study"
        else:
            constraints, origin_c, field = (), "none (yield = fraction stable)", "constraints"
        _check_constraints(constraints, design, source, field)
        _check_used(design, ranges, plan, source)
        sweep = cls(
            plan,
            source,
            design,
            ranges,
            tuple(constraints),
            origin_c,
            origin,
            base_dir=base_dir,
            file_hash=file_hash,
        )
        if plan.sweep.sampler in ("grid", "vertices"):
            sweep.row_count()  # checks the size
        return sweep

    @property
    def usage_frequency_hz(self) -> float | None:
        """The usage limits' pilot-sine frequency [Hz], None for each sample's own bandwidth."""
        given = self.plan.sweep.usage_frequency_hz
        return given if given is not None else self.origin.get("guaranteed_bandwidth_hz")

    def with_samples(self, samples: int) -> Sweep:
        """The same sweep with another sample budget (sobol, lhs, montecarlo only)."""
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"--samples: must be a positive integer, got {samples!r}")
        if samples > MAX_ROWS:
            raise ValueError(f"--samples: at most {MAX_ROWS}, got {samples}")
        if self.plan.sweep.sampler in ("grid", "vertices"):
            raise ValueError(
                f"--samples: the {self.plan.sweep.sampler} sampler's count is fixed by the "
                "ranges (grid_points^d or 2^d)"
            )
        return dataclasses.replace(self, samples_override=samples)

    # --- places and sizes -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.plan.sweep.name

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.ranges)

    @property
    def low(self) -> np.ndarray:
        return np.array([lo for lo, _ in self.ranges.values()])

    @property
    def high(self) -> np.ndarray:
        return np.array([hi for _, hi in self.ranges.values()])

    @property
    def nominal(self) -> np.ndarray:
        """The design's own values of the swept parameters (sample 0)."""
        return np.array([_value(self.design, v) for v in self.variables])

    @property
    def results_dir(self) -> Path:
        """``results`` (default ``results/<name>``) from the file's folder."""
        base = self.base_dir if self.base_dir is not None else Path.cwd()
        return (base / (self.plan.sweep.results or f"results/{self.name}")).resolve()

    def row_count(self) -> int:
        """Drawn samples (the file holds one more row: the nominal sample 0)."""
        info = self.plan.sweep
        d = len(self.ranges)
        if info.sampler == "grid":
            n, field = info.grid_points**d, "sweep.grid_points"
        elif info.sampler == "vertices":
            n, field = 2**d, "ranges"
        else:
            return self.samples_override or info.samples
        if n > MAX_ROWS:
            raise StudyError(
                self.source,
                field,
                f"{info.sampler} of {d} parameters is {n} samples; at most {MAX_ROWS}",
            )
        return n


def _value(design: Design, name: str) -> float:
    if name in _PLANT:
        return float(getattr(design.params, name))
    return float(getattr(design.controller, name))


def _resolve_design(
    table: DesignTable, source: str, base: Path
) -> tuple[Design, dict[str, Any], tuple[Constraint, ...] | None]:
    """The design, where it came from, and its study's constraints (None for inline)."""
    from .study_run import design_from_dict, load_result

    if table.table is not None:
        from .gain_table import load_table, row_design

        path = base / table.table
        try:
            loaded = load_table(path)
            design = row_design(loaded, table.row)
        except (OSError, ValueError) as exc:
            raise StudyError(
                source,
                "design.table" if not str(exc).startswith("row") else "design.row",
                str(exc).splitlines()[0],
            ) from None
        origin = {
            "from": "gain table",
            "table_file": str(path),
            "row": table.row,
            "table_provenance": loaded.get("provenance"),
        }
        return (
            design,
            origin,
            tuple(Constraint.model_validate(c) for c in loaded["study"].get("constraints", [])),
        )
    if table.study is not None:
        path = base / table.study
        if not path.is_file():
            raise StudyError(source, "design.study", f"no such study file {str(path)!r}")
        study = load_study(path)
        try:
            record = load_result(study.results_dir)
        except ValueError:
            raise StudyError(
                source,
                "design.study",
                f"no result at {study.results_dir}; run `swashlab study run {path}` first",
            ) from None
        best = record.get("best")
        if not best or "design" not in best:
            raise StudyError(source, "design.study", f"the result of {path} has no best design")
        design = design_from_dict(best["design"])
        provenance = record.get("provenance", {})
        origin = {
            "from": "study",
            "study_file": str(path),
            "study_file_sha256": study.file_hash,
            "result_created": provenance.get("created"),
            "result_study_file_sha256": provenance.get("study_file_sha256"),
            "stale": provenance.get("study_file_sha256") not in (None, study.file_hash),
            "best_source": best.get("source"),
            "best_feasible": best.get("feasible"),
        }
        robust = record.get("robust") or {}
        if robust.get("usage_at") == "guaranteed":
            worst = {
                k: v
                for k, v in robust["robust_design"].items()
                if k.startswith("worst_") and k.endswith("bandwidth_hz") and "feasible" not in k
            }
            if worst:
                origin["guaranteed_bandwidth_hz"] = next(iter(worst.values()))
        return design, origin, tuple(study.constraints)
    structure = (table.structure or Structure()).build()
    values = {_canonical(k): float(v) for k, v in table.values.items()}
    for name in values:
        need = PARAMETER_NEEDS.get(name)
        if need is not None and not need[0](structure):
            alias = next(k for k in table.values if _canonical(k) == name)
            raise StudyError(source, f"design.values.{alias}", f"needs {need[1]}")
    plant = {k: v for k, v in values.items() if k in _PLANT}
    controller = {k: v for k, v in values.items() if k in _CONTROLLER}
    try:
        params = thesis(**plant)
        gains = ControllerParameters.default(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        alias = next((k for k in table.values if _canonical(k) == name), name)
        raise StudyError(source, f"design.values.{alias}" if alias else "design", problem) from None
    design = Design(table.kind, params, structure, gains)  # type: ignore[arg-type]
    return design, {"from": "inline"}, None


def _override(design: Design, overrides: Mapping[str, float], source: str) -> Design:
    """``design`` with the given plant/controller values changed (``--set NAME=VALUE``)."""
    plant: dict[str, float] = {}
    controller: dict[str, float] = {}
    for written, value in overrides.items():
        where = f"--set {written}"
        name = _canonical(written)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise StudyError(source, where, f"must be a finite number, got {value!r}")
        if name in _PLANT:
            plant[name] = float(value)
        elif name in _CONTROLLER:
            controller[name] = float(value)
        else:
            close = difflib.get_close_matches(name, [*_PLANT, *_CONTROLLER, *DESIGN_ALIASES], 1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise StudyError(source, where, f"unknown parameter {written!r}{hint}")
        need = PARAMETER_NEEDS.get(name)
        if need is not None and not need[0](design.structure):
            raise StudyError(source, where, f"needs {need[1]}")
    try:
        params = design.params.replace(**plant)
        gains = design.controller.replace(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        written = next((k for k in overrides if _canonical(k) == name), name)
        raise StudyError(source, f"--set {written}", problem) from None
    return dataclasses.replace(design, params=params, controller=gains)


def _resolve_ranges(plan: SweepFile, design: Design, source: str) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for written, spec in plan.ranges.items():
        name = _canonical(written)
        where = f"ranges.{written}"
        nominal = _value(design, name)
        if spec.pct is not None and nominal == 0.0:
            raise StudyError(
                source,
                where,
                f"the nominal value is 0, so ±{spec.pct:g}% is empty; give [low, high]",
            )
        low, high = spec.resolve(nominal)
        for end, value in (("low", low), ("high", high)):
            problem = _invalid(design, {name: value})
            if problem:
                raise StudyError(source, where, f"{end} end {value:.6g} is invalid: {problem}")
        out[name] = (low, high)
    if "supply_pressure" in out and "tank_pressure" in out:
        problem = _invalid(
            design,
            {
                "supply_pressure": out["supply_pressure"][0],
                "tank_pressure": out["tank_pressure"][1],
            },
        )
        if problem:
            raise StudyError(source, "ranges.supply_pressure", f"low end vs tank high: {problem}")
    return out


def _invalid(design: Design, values: dict[str, float]) -> str:
    """Why ``values`` make the design's parameters invalid ("" if they do not)."""
    plant = {k: v for k, v in values.items() if k in _PLANT}
    controller = {k: v for k, v in values.items() if k in _CONTROLLER}
    try:
        if plant:
            design.params.replace(**plant)
        if controller:
            design.controller.replace(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        return f"{name} {problem}" if name else problem
    return ""


def _check_constraints(
    constraints: Sequence[Constraint], design: Design, source: str, field: str
) -> None:
    from .study_run import batch_key

    for i, c in enumerate(constraints):
        where = f"{field}[{i}].metric" if field == "constraints" else field
        if c.metric != "stable" and batch_key(c.metric, c.output) is None:
            raise StudyError(
                source,
                where,
                f"{c.label} is not available in a sweep (batched metrics only: "
                f"{', '.join(m for m in METRICS if batch_key(m, 'x_R') or m == 'stable')})"
                + ("; give [[constraints]] in the sweep file" if field != "constraints" else ""),
            )
        if c.metric == "sine_sca_travel_m" and not design.structure.has_sca_actuator:
            raise StudyError(source, where, "sine_sca_travel_m needs an SCA in the structure")


def _check_used(
    design: Design, ranges: Mapping[str, tuple[float, float]], plan: SweepFile, source: str
) -> None:
    """Every swept parameter must change the design's closed loop."""
    import casadi as ca

    from .architecture import controlled_linear_model

    model = controlled_linear_model(design.kind, design.structure)
    broken = controlled_linear_model(design.kind, design.structure, break_at_valve=True)
    names = model.parameter_names
    p = ca.SX.sym("p", len(names))
    expr = ca.vertcat(*[ca.vec(m) for m in (*model.abcd(p), *broken.abcd(p))])
    written = {_canonical(k): k for k in plan.ranges}
    for name in ranges:
        if name not in names or not ca.depends_on(expr, p[names.index(name)]):
            hint = ""
            if design.kind == "3mass" and name.startswith("rotor_"):
                hint = " (the 3-mass rotor is swashplate_* and blade_*)"
            elif name in PARAMETER_NEEDS:
                hint = f" (it needs {PARAMETER_NEEDS[name][1]})"
            raise StudyError(
                source,
                f"ranges.{written[name]}",
                f"has no effect on the {design.kind} design ({design.structure.key}){hint}",
            )


def load_sweep(
    path: str | Path,
    *,
    design: Mapping[str, Any] | None = None,
    overrides: Mapping[str, float] | None = None,
) -> Sweep:
    """Read and validate a sweep file; every problem is one :class:`StudyError` line.

    ``design`` replaces the file's ``[design]`` table (its paths relative to the current
    folder, as a command line gives them); ``overrides`` change single design values. Both
    enter the sweep's hash, so stored results of the plain file are not taken for theirs.
    """
    label = str(path)
    file = Path(path)
    data, raw = read_toml(path, "sweep")
    digest = hashlib.sha256(raw)
    base = file.parent
    if design is not None:
        data = {**data, "design": {**design}}
        for key in ("study", "table"):
            if isinstance(data["design"].get(key), str):
                data["design"][key] = str(Path(data["design"][key]).resolve())
    if design is not None or overrides:
        extra = {"design": data.get("design") if design else None, "overrides": overrides}
        digest.update(json.dumps(extra, sort_keys=True, default=str).encode())
    return Sweep.from_dict(
        data, source=label, base_dir=base, file_hash=digest.hexdigest(), overrides=overrides
    )


# --------------------------------------------------------------------------------------------
# sampling
# --------------------------------------------------------------------------------------------


def _qmc(kind: str, d: int, seed: int):
    from scipy.stats import qmc

    cls = qmc.Sobol if kind == "sobol" else qmc.LatinHypercube
    try:
        return cls(d, scramble=True, rng=seed)
    except TypeError:  # scipy < 1.15
        return cls(d, scramble=True, seed=seed)


def sample_unit(
    sampler: str, d: int, n: int, *, seed: int = 0, grid_points: int = 5, chunk: int = 4096
) -> Iterator[np.ndarray]:
    """Points of the unit cube [0, 1]^d, ``n`` in all, in chunks of at most ``chunk`` rows.

    ``grid``: the full factorial of ``grid_points`` levels per axis (n = grid_points^d);
    ``vertices``: the 2^d corners; ``sobol``/``lhs``: scrambled :mod:`scipy.stats.qmc`
    sequences (LHS is drawn whole, it stratifies over all n); ``montecarlo``:
    ``numpy.random.default_rng(seed)``.
    """
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler: {unknown_choice(sampler, SAMPLERS)}")
    if sampler == "sobol":
        engine = _qmc("sobol", d, seed)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*balance properties.*")
            for start in range(0, n, chunk):
                yield engine.random(min(chunk, n - start))
    elif sampler == "lhs":
        points = _qmc("lhs", d, seed).random(n)
        for start in range(0, n, chunk):
            yield points[start : start + chunk]
    elif sampler == "montecarlo":
        rng = np.random.default_rng(seed)
        for start in range(0, n, chunk):
            yield rng.random((min(chunk, n - start), d))
    else:
        levels = grid_points if sampler == "grid" else 2
        for start in range(0, n, chunk):
            index = np.arange(start, min(n, start + chunk))
            digits = np.stack(np.unravel_index(index, (levels,) * d), axis=1)
            yield digits / (levels - 1.0)


def _scale(u: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    values = np.where(u >= 1.0, high, low + u * (high - low))
    return np.clip(values, low, high)


# --------------------------------------------------------------------------------------------
# the fast engine
# --------------------------------------------------------------------------------------------


class SweepEvaluator:
    """Sweep metrics of one design at many values of ``variables``, one eig per sample.

    Keys (as :class:`~swashlab.design.batch.BatchEvaluator`): ``stable``, ``max_real_pole``,
    ``x_R.<dc_gain|bandwidth_hz|upper_bandwidth_hz|peak_db|peak_hz|has_peak>`` (and ``x_p.*``
    when ``channels`` asks), ``<output>.phase_deg`` for ``phase`` outputs,
    ``phase_margin_deg``, ``sine.*`` usage. ``seconds`` accumulates the time spent on the
    matrices and on the metrics.
    """

    def __init__(
        self,
        design: Design,
        variables: Sequence[str],
        *,
        channels: Sequence[str] = ("x_R",),
        phase: Sequence[str] = (),
        usage: bool = True,
        usage_frequency_hz: float | None = None,
        margins: bool = True,
        compile: bool = True,
    ) -> None:
        import casadi as ca

        from .architecture import controlled_linear_model
        from .batch import USAGE
        from .compiled import batch_function

        self.design = design
        self.model = controlled_linear_model(design.kind, design.structure)
        self.broken = controlled_linear_model(design.kind, design.structure, break_at_valve=True)
        names = self.model.parameter_names
        unknown = [v for v in variables if v not in names]
        if unknown:
            raise ValueError(f"design variable {unknown[0]}: not a parameter of the model")
        self.variables = tuple(variables)
        self.index = np.array([names.index(v) for v in variables], dtype=int)
        self.base = self.model.parameter_vector(design.params, design.controller.vector())
        self.rotor = "x_p" if design.kind == "1mass" else "x_R"
        self.channels = tuple(dict.fromkeys((self.rotor, *channels)))
        self.phase = tuple(phase)
        self.usage_frequency_hz = usage_frequency_hz
        out_names = [s.name for s in self.model.outputs]
        self.usage = {s: k for s, k in USAGE.items() if s in out_names} if usage else {}
        self.margins = margins
        rows = list(dict.fromkeys((*self.channels, *self.phase, *self.usage)))
        self.rows = {name: i for i, name in enumerate(rows)}
        self.n = self.model.abcd.size_out(0)[0]

        # one function: values of the variables -> every matrix entry the metrics need
        v = ca.SX.sym("v", len(self.variables))
        entries = [ca.SX(float(x)) for x in self.base]
        for j, i in enumerate(self.index):
            entries[i] = v[j]
        p = ca.vertcat(*entries)
        a, b, c, d = self.model.abcd(p)
        i_x = [s.name for s in self.model.inputs].index("x_i")
        o = [out_names.index(r) for r in rows]
        parts = {
            "A": ca.vec(a.T),
            "b": b[:, i_x],
            "C": ca.vec(c[o, :].T),
            "d": d[o, i_x],
        }
        _, bo, co, do = self.broken.abcd(p)
        i_brk = [s.name for s in self.broken.inputs].index("x_v_break")
        o_cmd = [s.name for s in self.broken.outputs].index("x_v_cmd")
        parts |= {"b_brk": bo[:, i_brk], "c_cmd": co[o_cmd, :].T, "d_cmd": do[o_cmd, i_brk]}
        self._layout: dict[str, slice] = {}
        start = 0
        for key, expr in parts.items():
            self._layout[key] = slice(start, start + expr.numel())
            start += expr.numel()
        fn = ca.Function("swashlab_sweep", [v], [ca.densify(ca.vertcat(*parts.values()))])
        self.function = batch_function(fn, compile=compile, check=self.base[self.index])
        self.seconds = {"matrices": 0.0, "metrics": 0.0}
        self._lock = threading.Lock()
        self.fallbacks = {"exact_phase_margin": 0, "robust_channel": 0}
        self._margin_via_closed_loop = self._closed_loop_identity()
        self._batch = None

    @property
    def compiled(self) -> bool:
        return self.function.compiled

    @property
    def keys(self) -> tuple[str, ...]:
        keys = ["stable", "max_real_pole"]
        for ch in self.channels:
            keys += [f"{ch}.{k}" for k in _CHANNEL_KEYS]
        keys += [f"{o}.phase_deg" for o in self.phase]
        if self.margins:
            keys.append("phase_margin_deg")
        from .batch import USAGE

        keys += [f"sine.{USAGE[s]}" for s in self.usage]
        return tuple(keys)

    def matrices(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The closed loop's A, b (x_i), C/d rows, and the loop-break vectors, per sample."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        if values.shape[1] != len(self.variables):
            raise ValueError(
                f"values: expected {len(self.variables)} columns ({', '.join(self.variables)}),"
                f" got {values.shape[1]}"
            )
        if not np.all(np.isfinite(values)):
            raise ValueError("values: must be finite")
        y = self.function(values)
        N, n, m = y.shape[0], self.n, len(self.rows)
        lay = self._layout
        return {
            "A": y[:, lay["A"]].reshape(N, n, n),
            "b": y[:, lay["b"]],
            "C": y[:, lay["C"]].reshape(N, m, n),
            "d": y[:, lay["d"]],
            "b_brk": y[:, lay["b_brk"]],
            "c_cmd": y[:, lay["c_cmd"]],
            "d_cmd": y[:, lay["d_cmd"]][:, 0],
        }

    def evaluate(self, values: np.ndarray, *, chunk: int = 4096) -> dict[str, np.ndarray]:
        """Metrics of every row of ``values`` (N × len(variables))."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        parts = []
        for i in range(0, values.shape[0], chunk):
            t0 = time.perf_counter()
            mats = self.matrices(values[i : i + chunk])
            t1 = time.perf_counter()
            parts.append(self.metrics(mats, values[i : i + chunk]))
            with self._lock:
                self.seconds["matrices"] += t1 - t0
                self.seconds["metrics"] += time.perf_counter() - t1
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _closed_loop_identity(self) -> bool:
        """Is A = A_open + b_brk c_cmd/(1 − d_cmd) (the loop closed at the valve)?"""
        m = self.matrices(self.base[self.index][None, :])
        ao, *_ = (np.array(x, dtype=float) for x in self.broken.abcd(self.base))
        d = m["d_cmd"][0]
        if abs(1.0 - d) < 1e-9:
            return False
        closed = ao + np.outer(m["b_brk"][0], m["c_cmd"][0]) / (1.0 - d)
        return bool(np.allclose(closed, m["A"][0], rtol=1e-12, atol=1e-12 * np.abs(ao).max()))

    # --- metrics ----------------------------------------------------------------------------
    def metrics(self, m: dict[str, np.ndarray], values: np.ndarray) -> dict[str, np.ndarray]:
        """Metrics from the matrices of :meth:`matrices` (``values``: the rows they came from)."""
        from .batch import L_PER_MIN, MODAL_COND_MAX, USAGE

        clock = [time.perf_counter()]

        def lap(key: str) -> None:
            clock.append(time.perf_counter())
            with self._lock:
                self.seconds[key] = self.seconds.get(key, 0.0) + clock[-1] - clock[-2]

        A, b = m["A"], m["b"]
        N, n = A.shape[0], A.shape[1]
        lam, V = np.linalg.eig(A)
        max_re = lam.real.max(axis=1)
        stable = max_re < -_bm._STABILITY_RTOL * np.abs(lam).max(axis=1)
        Vinv, good = _bm._batched_inverse(V)
        kappa = np.full(N, np.inf)
        kappa[good] = _bm._frobenius(V[good]) * _bm._frobenius(Vinv[good]) / n
        modal_ok = good & (kappa <= _bm._KAPPA_MAX)
        # residues of every output row at once: r = (c v_k)(w_k b)
        wb = (Vinv @ b[:, :, None])[:, :, 0]
        residues = (m["C"] @ V) * wb[:, None, :]
        modal = _ModalStack(A, lam, residues, direct=~(kappa * n < MODAL_COND_MAX))
        out: dict[str, np.ndarray] = {"stable": stable, "max_real_pole": max_re}
        lap("eig")
        for ch in self.channels:
            row = self.rows[ch]
            fm, robust = _channel_metrics(
                A,
                b,
                m["C"][:, row, :],
                m["d"][:, row],
                lam,
                residues[:, row, :],
                stable,
                modal_ok,
            )
            for key in _CHANNEL_KEYS:
                out[f"{ch}.{key}"] = fm[key]
            with self._lock:
                self.fallbacks["robust_channel"] += robust
        for o in self.phase:
            row = self.rows[o]
            c, d = m["C"][:, row, :], m["d"][:, row]
            dc = out[f"{o}.dc_gain"] if f"{o}.dc_gain" in out else _dc_gain(A, b, c, d)
            phase = _phase_from_dc(modal, row, b, c, d, dc)
            out[f"{o}.phase_deg"] = np.where(stable, phase, np.nan)
        lap("channels")
        if self.margins:
            out["phase_margin_deg"] = self._phase_margin(m, values, lam, V, Vinv, stable, modal_ok)
            lap("phase_margin")
        if self.usage:
            f_b = out[f"{self.rotor}.bandwidth_hz"]
            if self.usage_frequency_hz is not None:
                f_b = np.full_like(f_b, self.usage_frequency_hz)
            ok = stable & np.isfinite(f_b)
            w = 2 * np.pi * np.where(ok, f_b, 1.0)
            for signal in self.usage:
                row = self.rows[signal]
                g = modal.response(row, b, m["C"][:, row, :], m["d"][:, row], w)
                g = np.abs(g) * 0.01
                if signal == "Q_L":
                    g = g * L_PER_MIN
                out[f"sine.{USAGE[signal]}"] = np.where(ok, g, np.nan)
            lap("usage")
        return out

    def _phase_margin(self, m, values, lam, V, Vinv, stable, modal_ok) -> np.ndarray:
        """Phase margin of L = −x_v_cmd/x_v_break from the closed loop's modal form.

        With T = c_cmd (sI − A)⁻¹ b_brk/(1 − d)² + d/(1 − d), the closed-loop transfer from a
        disturbance at the break to x_v_cmd, L = −T/(1 + T); so |L| = 1 exactly where
        Re T(jω) = −1/2, a real rational function of ω² with the closed loop's poles, whose
        crossings :func:`phase_margins_from_t` brackets with certified bounds and refines.
        """
        N = values.shape[0]
        pm = np.full(N, np.nan)
        if not self._margin_via_closed_loop:
            return np.where(stable, self._batch_margin(values), np.nan)
        g = 1.0 / (1.0 - m["d_cmd"])
        dd = m["d_cmd"] * g
        fast = stable & modal_ok
        exact = list(np.flatnonzero(stable & ~modal_ok))
        if fast.any():
            every = bool(fast.all())
            sel = slice(None) if every else np.flatnonzero(fast)
            cv = (m["c_cmd"][sel][:, None, :] @ V[sel])[:, 0, :]
            wb = (Vinv[sel] @ m["b_brk"][sel][:, :, None])[:, :, 0]
            r = cv * wb * (g[sel] ** 2)[:, None]
            value, failed = phase_margins_from_t(lam[sel], r, dd[sel])
            pm[sel] = value
            exact += list(np.arange(N)[sel][failed])
        for i in exact:
            pm[i] = self._exact_margin(values[i])
        with self._lock:
            self.fallbacks["exact_phase_margin"] += len(exact)
        return pm

    def _exact_margin(self, row: np.ndarray) -> float:
        from . import metrics

        p = self.base.copy()
        p[self.index] = row
        a, b, c, d = (np.array(x, dtype=float) for x in self.broken.abcd(p))
        o = [s.name for s in self.broken.outputs].index("x_v_cmd")
        i = [s.name for s in self.broken.inputs].index("x_v_break")
        return metrics.loop_margins(a, -b[:, i], c[o, :], -d[o, i]).phase_margin_deg

    def _batch_margin(self, values: np.ndarray) -> np.ndarray:
        from .batch import BatchEvaluator

        if self._batch is None:
            d = self.design
            self._batch = BatchEvaluator(
                d.kind, d.structure, d.params, d.controller, self.variables
            )
        return self._batch.phase_margin(values)


class _ModalStack:
    """``G(jω) = d + Σ r_k/(jω − λ_k)`` from shared poles and residues; direct solves for the
    samples flagged ``direct`` (ill-conditioned eigenvectors), as BatchEvaluator does."""

    def __init__(self, a, lam, residues, direct) -> None:
        self.a, self.lam, self.residues, self.direct = a, lam, residues, direct

    def response(self, row: int, b, c, d, w: np.ndarray) -> np.ndarray:
        """G(jw) of output ``row`` for w of shape (N,) or (N, m), rad/s."""
        r = self.residues[:, row, :]
        w2 = w if w.ndim == 2 else w[:, None]
        g = d[:, None] + np.sum(
            r[:, None, :] / (1j * w2[:, :, None] - self.lam[:, None, :]), axis=2
        )
        idx = np.flatnonzero(self.direct)
        for j in range(w2.shape[1]) if idx.size else ():
            g[idx, j] = direct_response(self.a[idx], b[idx], c[idx], d[idx], w2[idx, j])
        return g if w.ndim == 2 else g[:, 0]


def _dc_gain(A, b, c, d) -> np.ndarray:
    """``d − c A⁻¹ b`` per sample (nan where A is singular)."""
    try:
        return d - np.einsum("ij,ij->i", c, np.linalg.solve(A, b[:, :, None])[:, :, 0])
    except np.linalg.LinAlgError:
        out = np.full(A.shape[0], np.nan)
        for i in range(A.shape[0]):
            out[i] = _bm._dc_gain_direct(A[i], b[i], c[i], float(d[i]))
        return out


def _channel_metrics(A, b, c, d, lam, r, stable, modal_ok) -> tuple[dict[str, np.ndarray], int]:
    """:func:`~swashlab.design.batch_metrics.batch_frequency_metrics` from shared poles and
    residues ``r``: the same certified fast path, robust path and unstable handling."""
    N = A.shape[0]
    level_sq = 10.0 ** (-3.0 / 10.0)
    res: dict[str, np.ndarray] = {
        "dc_gain": np.full(N, np.nan),
        "bandwidth_hz": np.full(N, np.nan),
        "upper_bandwidth_hz": np.full(N, np.nan),
        "peak_db": np.full(N, np.nan),
        "peak_hz": np.full(N, np.nan),
        "has_peak": np.zeros(N, dtype=bool),
    }
    unstable = np.flatnonzero(~stable)
    if unstable.size:
        res["dc_gain"][unstable] = _dc_gain(A[unstable], b[unstable], c[unstable], d[unstable])
    fast = np.flatnonzero(stable & modal_ok)
    robust = list(np.flatnonzero(stable & ~modal_ok))
    if fast.size:
        every = fast.size == N
        sel = slice(None) if every else fast
        fres, failed = _bm._fast_path(lam[sel], r[sel], d[sel], level_sq)
        for key, val in fres.items():
            res[key][fast] = val
        robust.extend(fast[failed].tolist())
    for i in robust:
        one = _bm._robust_sample(A[i], b[i], c[i], float(d[i]), level_sq)
        for key, val in one.items():
            if key in res:
                res[key][i] = val
    return res, len(robust)


def _phase_from_dc(modal: _ModalStack, row, b, c, d, dc, f_hz: float = 10.0) -> np.ndarray:
    """Phase at f_hz re the DC sign [deg], unwrapped on a log grid (as BatchEvaluator)."""
    n = b.shape[0]
    grid = np.tile(2 * np.pi * np.logspace(-3, math.log10(f_hz), 80), (n, 1))
    with np.errstate(invalid="ignore"):
        g = modal.response(row, b, c, d, grid) / np.sign(dc)[:, None]
    return np.degrees(np.unwrap(np.angle(g), axis=1)[:, -1])


# --------------------------------------------------------------------------------------------
# constraints
# --------------------------------------------------------------------------------------------


def _limits(sweep: Sweep, values: np.ndarray) -> list[tuple[Constraint, Any, Any]]:
    """Each constraint with its bounds; hardware limits per sample when their inputs vary."""
    params: dict[str, Any] = dict(sweep.design.params.as_dict())
    for j, name in enumerate(sweep.variables):
        if name in _PLANT:
            params[name] = values[:, j]
    ns = types.SimpleNamespace(**params)
    out = []
    for c in sweep.constraints:
        high = c.max
        if isinstance(high, str):
            high = HARDWARE_LIMITS[high][1](ns)  # type: ignore[arg-type]
        out.append((c, c.min, high))
    return out


def _within(value: np.ndarray, low, high) -> np.ndarray:
    """``study_run._within`` on arrays (nan fails; bounds widened by CONSTRAINT_RTOL)."""
    from .study_run import CONSTRAINT_RTOL

    ok = ~np.isnan(value)
    with np.errstate(invalid="ignore"):
        if low is not None:
            ok &= value >= low - CONSTRAINT_RTOL * np.maximum(np.abs(low), 1e-12)
        if high is not None:
            ok &= value <= high + CONSTRAINT_RTOL * np.maximum(np.abs(high), 1e-12)
    return ok


def _check(sweep: Sweep, out: Mapping[str, np.ndarray], values: np.ndarray):
    """(meets every constraint, per-constraint satisfied) — ``StudyContext.check`` on arrays."""
    from .study_run import batch_key

    stable = np.asarray(out["stable"], dtype=bool)
    ok = stable.copy()
    each = []
    for c, low, high in _limits(sweep, values):
        if c.metric == "stable":
            sat = stable
        else:
            sat = _within(np.asarray(out[batch_key(c.metric, c.output)], float), low, high)
        ok &= sat
        each.append(sat)
    return ok, each


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------


def _needs(sweep: Sweep) -> tuple[list[str], list[str]]:
    """Channels and phase outputs the constraints need beyond the rotor channel."""
    channels, phase = [], []
    for c in sweep.constraints:
        if c.output and c.metric in ("bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz"):
            channels.append(c.output)
        if c.metric == "phase_deg_at_10hz":
            phase.append(c.output)
    return list(dict.fromkeys(channels)), list(dict.fromkeys(phase))


def metric_columns(sweep: Sweep) -> tuple[str, ...]:
    """The metric columns every engine stores for ``sweep``."""
    from .batch import USAGE

    channels, phase = _needs(sweep)
    keys = ["stable", "max_real_pole"]
    for ch in dict.fromkeys(("x_R", *channels)):
        keys += [f"{ch}.{k}" for k in _CHANNEL_KEYS]
    keys += [f"{o}.phase_deg" for o in phase]
    keys.append("phase_margin_deg")
    from .architecture import controlled_linear_model

    model = controlled_linear_model(sweep.design.kind, sweep.design.structure)
    outputs = {s.name for s in model.outputs}
    keys += [f"sine.{key}" for signal, key in USAGE.items() if signal in outputs]
    return tuple(keys)


class _Engine:
    """Either evaluator behind one call: values -> metric arrays (and the time split)."""

    def __init__(self, sweep: Sweep, engine: str) -> None:
        channels, phase = _needs(sweep)
        d = sweep.design
        self.kind = engine
        if engine == "fast":
            self.fast = SweepEvaluator(
                d,
                sweep.variables,
                channels=channels,
                phase=phase,
                usage_frequency_hz=sweep.usage_frequency_hz,
            )
            self.compiled = self.fast.compiled
            self.reason = self.fast.function.reason
        elif engine == "batch":
            from .batch import BatchEvaluator

            self.batch = BatchEvaluator(
                d.kind, d.structure, d.params, d.controller, sweep.variables
            )
            self.compiled, self.reason = False, "BatchEvaluator: interpreted Function.map"
        else:
            raise ValueError(f"engine: {unknown_choice(engine, ('fast', 'batch'))}")
        self.columns = list(metric_columns(sweep))
        self.usage_frequency_hz = sweep.usage_frequency_hz
        self.seconds = {"matrices": 0.0, "metrics": 0.0}

    def __call__(self, values: np.ndarray) -> dict[str, np.ndarray]:
        if self.kind == "fast":
            out = self.fast.evaluate(values, chunk=values.shape[0])
            self.seconds = dict(self.fast.seconds)
        else:
            t = time.perf_counter()
            out = self.batch.evaluate(values, chunk=values.shape[0])
            if self.usage_frequency_hz is not None:
                usage = self.batch.usage(values, self.usage_frequency_hz, chunk=values.shape[0])
                out.update({k: np.where(out["stable"], v, np.nan) for k, v in usage.items()})
            self.seconds["metrics"] += time.perf_counter() - t
        missing = [k for k in self.columns if k not in out]
        if missing:
            raise RuntimeError(f"engine {self.kind} did not compute {missing[0]}")
        return out


class _Worst:
    """The extreme value of one metric over the stable drawn samples, and where it was."""

    def __init__(self, key: str, mode: Literal["min", "max"]) -> None:
        self.key, self.mode = key, mode
        self.value, self.sample, self.parameters = math.nan, None, {}

    def update(self, values, mask, params, first: int, names: Sequence[str]) -> None:
        idx = np.flatnonzero(mask & ~np.isnan(values))
        if not idx.size:
            return
        j = int(idx[np.argmin(values[idx]) if self.mode == "min" else np.argmax(values[idx])])
        value = float(values[j])
        if self.sample is None or (
            value < self.value if self.mode == "min" else value > self.value
        ):
            self.value, self.sample = value, first + j
            self.parameters = {n: float(params[j, k]) for k, n in enumerate(names)}

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "sample": self.sample, "parameters": self.parameters}


def _schema_types(columns: Sequence[str], names: Sequence[str], precision: str):
    import pyarrow as pa

    real = pa.float32() if precision == "float32" else pa.float64()
    fields = [pa.field("sample", pa.int64())]
    fields += [pa.field(n, pa.float64()) for n in names]
    for key in (*columns, "meets_constraints"):
        boolean = key in ("stable", "meets_constraints") or key.endswith(".has_peak")
        fields.append(pa.field(key, pa.bool_() if boolean else real))
    return pa.schema(fields)


def _percentiles(values: np.ndarray) -> dict[str, float]:
    v = values[~np.isnan(values)]
    if not v.size:
        return {"p5": math.nan, "p50": math.nan, "p95": math.nan, "count": 0}
    with np.errstate(invalid="ignore"):
        p = np.percentile(v, [5.0, 50.0, 95.0])
    p = np.where(np.isnan(p), np.inf, p)  # inf - inf between two infinite values
    return {"p5": float(p[0]), "p50": float(p[1]), "p95": float(p[2]), "count": int(v.size)}


def check_heatmap(sweep: Sweep, heatmap: Sequence[str]) -> tuple[str, str, str]:
    """``(metric, x, y)`` checked against the sweep's columns; a ValueError names the problem."""
    if len(heatmap) != 3:
        raise ValueError("--heatmap: expected METRIC PARAM_X PARAM_Y")
    metric, px, py = heatmap
    columns = [k for k in metric_columns(sweep) if k != "stable"]
    if metric not in columns:
        raise ValueError(f"--heatmap: {unknown_choice(metric, columns, 'metric ')}")
    names = list(sweep.variables)
    for p in (px, py):
        if _canonical(p) not in names:
            raise ValueError(f"--heatmap: {unknown_choice(p, names, 'swept parameter ')}")
    if _canonical(px) == _canonical(py):
        raise ValueError("--heatmap: PARAM_X and PARAM_Y must differ")
    return metric, _canonical(px), _canonical(py)


def default_heatmap(sweep: Sweep) -> tuple[str, str, str] | None:
    names = sweep.variables
    return (DEFAULT_HEATMAP, names[0], names[1]) if len(names) >= 2 else None


def _evaluated(items: Iterator[tuple], engine: _Engine, threads: int) -> Iterator[tuple]:
    """``(item, metrics)`` in order; with ``threads`` > 1 a few chunks are in flight at once
    (numpy's LAPACK and ufunc loops and the compiled matrices release the GIL)."""
    if threads <= 1:
        for item in items:
            yield item, engine(item[-1])
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque = deque()
        for item in items:
            pending.append((item, pool.submit(engine, item[-1])))
            if len(pending) > threads:
                done, future = pending.popleft()
                yield done, future.result()
        while pending:
            done, future = pending.popleft()
            yield done, future.result()


class _Accumulator:
    """Streams evaluated chunks to the Parquet writer and keeps what the summary needs."""

    def __init__(self, sweep: Sweep, columns, schema, real, n: int, hm, writer) -> None:
        self.sweep, self.columns, self.schema, self.real, self.writer = (
            sweep,
            columns,
            schema,
            real,
            writer,
        )
        self.names = sweep.variables
        self.keep_keys = list(dict.fromkeys([*SUMMARY_METRICS, *(k for k, _ in HISTOGRAMS)]))
        if hm is not None and hm[0] not in self.keep_keys:
            self.keep_keys.append(hm[0])
        self.kept = {k: np.empty(n) for k in self.keep_keys}
        self.stable = np.empty(n, dtype=bool)
        self.hm_params = {p: np.empty(n) for p in (hm[1:] if hm else ())}
        self.worst = {
            "min_bandwidth_hz": _Worst("x_R.bandwidth_hz", "min"),
            "max_peak_db": _Worst("x_R.peak_db", "max"),
            "min_phase_margin_deg": _Worst("phase_margin_deg", "min"),
        }
        self.counts = {"stable": 0, "meets": 0}
        self.each = [0] * len(sweep.constraints)
        self.nominal: dict[str, Any] = {}
        self.write_seconds = 0.0

    def add(self, done: int, first: bool, m: int, values: np.ndarray, out) -> None:
        import pyarrow as pa

        meets, each = _check(self.sweep, out, values)
        t = time.perf_counter()
        rows = np.arange(done + (0 if first else 1), done + 1 + m)
        arrays = [pa.array(rows, pa.int64())]
        arrays += [pa.array(values[:, j]) for j in range(len(self.names))]
        for key in self.columns:
            v = np.asarray(out[key])
            arrays.append(pa.array(v if v.dtype == bool else v.astype(self.real)))
        arrays.append(pa.array(meets))
        self.writer.write_batch(pa.RecordBatch.from_arrays(arrays, schema=self.schema))
        self.write_seconds += time.perf_counter() - t
        sl = slice(1, None) if first else slice(None)
        if first:
            self.nominal = {k: _py(out[k][0]) for k in self.columns}
            self.nominal["meets_constraints"] = bool(meets[0])
            self.nominal["constraints"] = _constraint_rows(self.sweep, out, values, 0, each)
        stable = np.asarray(out["stable"], dtype=bool)[sl]
        for k in self.keep_keys:
            self.kept[k][done : done + m] = np.asarray(out[k])[sl]
        self.stable[done : done + m] = stable
        for p in self.hm_params:
            self.hm_params[p][done : done + m] = values[sl, self.names.index(p)]
        for w in self.worst.values():
            w.update(np.asarray(out[w.key], float)[sl], stable, values[sl], done + 1, self.names)
        self.counts["stable"] += int(stable.sum())
        self.counts["meets"] += int(meets[sl].sum())
        for i, sat in enumerate(each):
            self.each[i] += int(sat[sl].sum())


def run_sweep(
    sweep: Sweep,
    *,
    progress: bool = True,
    heatmap: Sequence[str] | None = None,
    engine: str = "fast",
    chunk: int = 4096,
    threads: int = 1,
    results_dir: Path | None = None,
) -> dict[str, Any]:
    """Run ``sweep``, write its samples, summary and plots; return the summary.

    Memory stays bounded: chunks of ``chunk`` samples are evaluated, written as one Parquet row
    group each and dropped; only the columns the percentiles, histograms and heatmap need are
    kept (float64, N each). ``threads`` > 1 evaluates that many chunks concurrently.
    """
    import pyarrow.parquet as pq

    for label, value in (("chunk", chunk), ("threads", threads)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label}: must be a positive integer, got {value!r}")
    hm = check_heatmap(sweep, heatmap) if heatmap is not None else default_heatmap(sweep)
    started = time.perf_counter()
    cpu_started = time.process_time()
    eng = _Engine(sweep, engine)
    setup_seconds = time.perf_counter() - started
    info = sweep.plan.sweep
    n = sweep.row_count()
    names = sweep.variables
    low, high, nominal = sweep.low, sweep.high, sweep.nominal
    columns = eng.columns
    schema = _schema_types(columns, names, info.precision)
    real = np.float32 if info.precision == "float32" else np.float64

    out_dir = results_dir or sweep.results_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{SAMPLES_FILE}.", suffix=".tmp", dir=out_dir)
    os.close(fd)
    tmp = Path(tmp_name)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n + 1, unit="sample", desc=sweep.name, leave=False, unit_scale=True)

    def chunks() -> Iterator[tuple]:
        done = 0
        units = sample_unit(
            info.sampler, len(names), n, seed=info.seed, grid_points=info.grid_points, chunk=chunk
        )
        for u in units:
            values = _scale(u, low, high)
            if done == 0:
                values = np.vstack([nominal[None, :], values])
            yield done, done == 0, u.shape[0], values
            done += u.shape[0]

    try:
        writer = pq.ParquetWriter(tmp, schema, compression="zstd")
        acc = _Accumulator(sweep, columns, schema, real, n, hm, writer)
        try:
            for (done, first, m, values), out in _evaluated(chunks(), eng, threads):
                acc.add(done, first, m, values, out)
                if bar is not None:
                    bar.update(m + first)
        finally:
            writer.close()
        seconds = time.perf_counter() - started
        os.replace(tmp, out_dir / SAMPLES_FILE)
    finally:
        if bar is not None:
            bar.close()
        if tmp.exists():
            tmp.unlink()

    kept, kept_stable, counts, each_counts = acc.kept, acc.stable, acc.counts, acc.each
    worst, nominal_row, hm_params, write_seconds = (
        acc.worst,
        acc.nominal,
        acc.hm_params,
        acc.write_seconds,
    )
    stable_all = kept_stable
    percentiles = {k: _percentiles(np.where(stable_all, kept[k], np.nan)) for k in SUMMARY_METRICS}
    summary: dict[str, Any] = {
        "sweep": {
            "name": sweep.name,
            "description": info.description,
            "file": sweep.source,
            "file_sha256": sweep.file_hash,
            "sampler": info.sampler,
            "seed": info.seed,
            "grid_points": info.grid_points if info.sampler == "grid" else None,
            "samples": n,
            "rows": n + 1,
            "precision": info.precision,
            "plan": sweep.plan.to_dict(),
        },
        "design": {
            **sweep.origin,
            "kind": sweep.design.kind,
            "structure": sweep.design.structure.key,
            "layshaft_ratio": sweep.design.params.layshaft_ratio,
            "controller": sweep.design.controller.as_dict(),
        },
        "ranges": {
            name: {
                "low": lo,
                "high": hi,
                "nominal": float(nom),
                "unit": _UNITS.get(name, ""),
            }
            for (name, (lo, hi)), nom in zip(sweep.ranges.items(), nominal, strict=True)
        },
        "statistics_over": "the drawn samples 1..N (sample 0, the nominal design, is apart)",
        "stable_fraction": counts["stable"] / n,
        "stable_count": counts["stable"],
        "yield": {
            "fraction": counts["meets"] / n,
            "count": counts["meets"],
            "constraints_from": sweep.constraints_from,
            "usage_frequency_hz": sweep.usage_frequency_hz,
            "constraints": [
                {
                    "constraint": c.label,
                    "min": c.min,
                    "max": c.max,
                    "fraction_satisfied": k / n,
                }
                for c, k in zip(sweep.constraints, each_counts, strict=True)
            ],
        },
        "worst_case": {k: w.to_dict() for k, w in worst.items()},
        "percentiles": percentiles,
        "nominal": nominal_row,
        "engine": {
            "name": engine,
            "compiled_matrices": eng.compiled,
            "compiled_reason": eng.reason,
            "chunk": chunk,
            "threads": threads,
            "fallback_samples": dict(eng.fast.fallbacks) if engine == "fast" else None,
        },
        "timing": {
            "seconds": seconds,
            "cpu_seconds": time.process_time() - cpu_started,
            "us_per_sample": seconds / (n + 1) * 1e6,
            "setup_seconds": setup_seconds,
            "matrices_seconds": eng.seconds["matrices"],
            "metrics_seconds": eng.seconds["metrics"],
            "metrics_split_seconds": {
                k: v for k, v in eng.seconds.items() if k not in ("matrices", "metrics")
            },
            "write_seconds": write_seconds,
        },
        "files": {"samples": SAMPLES_FILE, "summary": SUMMARY_FILE, "report": "summary.md"},
        "provenance": _provenance(),
    }
    plots = {"histograms": _histograms(out_dir / "histograms.png", kept, stable_all, summary)}
    if hm is not None:
        path = plot_heatmap(
            out_dir, hm, kept[hm[0]], stable_all, hm_params[hm[1]], hm_params[hm[2]], summary
        )
        plots["heatmap"] = path.name
    summary["files"]["plots"] = plots
    summary["timing"]["total_seconds"] = time.perf_counter() - started
    write_summary(out_dir, summary)
    return summary


def _py(value: Any) -> Any:
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    return float(value)


def _constraint_rows(sweep, out, values, i, each) -> list[dict[str, Any]]:
    from .study_run import batch_key

    rows = []
    for (c, low, high), sat in zip(_limits(sweep, values[i : i + 1]), each, strict=True):
        value = (
            float(out["stable"][i])
            if c.metric == "stable"
            else float(out[batch_key(c.metric, c.output)][i])
        )
        hi = None if high is None else float(np.ravel(high)[0])
        rows.append(
            {
                "constraint": c.label,
                "value": value,
                "min": low,
                "max": hi,
                "satisfied": bool(sat[i]),
            }
        )
    return rows


def _provenance() -> dict[str, Any]:
    versions = {}
    for package in ("swashlab", "casadi", "numpy", "scipy", "pyarrow"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {
        "versions": versions,
        "python": platform.python_version(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


# --------------------------------------------------------------------------------------------
# records and plots
# --------------------------------------------------------------------------------------------


def write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    """``summary.json`` and ``summary.md``, each written atomically."""
    from .records import write_json_atomic

    write_json_atomic(out_dir / SUMMARY_FILE, summary)
    _write_text_atomic(out_dir / "summary.md", summary_markdown(summary))


def load_summary(out_dir: Path) -> dict[str, Any] | None:
    path = out_dir / SUMMARY_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def _write_text_atomic(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def format_value(value: Any, digits: int = 4) -> str:
    """A summary value for a table cell: ``digits`` significant digits, "-" for None, yes/no."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


SUMMARY_LABELS = {
    "x_R.bandwidth_hz": "x_R bandwidth [Hz]",
    "x_R.peak_db": "x_R peak [dB]",
    "x_R.peak_hz": "x_R peak frequency [Hz]",
    "phase_margin_deg": "phase margin [deg]",
}
_WORST_OF = {
    "x_R.bandwidth_hz": "min_bandwidth_hz",
    "x_R.peak_db": "max_peak_db",
    "phase_margin_deg": "min_phase_margin_deg",
}


def summary_rows(summary: Mapping[str, Any]) -> list[tuple[str, str, str, str, str, str]]:
    """(metric, nominal, p5, p50, p95, worst) rows of the summary table."""
    rows = []
    for key, label in SUMMARY_LABELS.items():
        p = summary["percentiles"][key]
        worst = summary["worst_case"].get(_WORST_OF.get(key, ""), {}).get("value")
        rows.append(
            (
                label,
                format_value(summary["nominal"].get(key)),
                format_value(json_number(p["p5"])),
                format_value(json_number(p["p50"])),
                format_value(json_number(p["p95"])),
                format_value(json_number(worst)) if key in _WORST_OF else "-",
            )
        )
    return rows


def json_number(value: Any) -> Any:
    """JSON's spelled-out non-finite numbers back to floats."""
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def summary_markdown(summary: Mapping[str, Any]) -> str:
    s, d, y = summary["sweep"], summary["design"], summary["yield"]
    lines = [
        f"# Sweep {s['name']}",
        "",
        s["description"] or "",
        "",
        f"- design: {d['kind']} ({d['structure']}), from {d.get('study_file') or 'the sweep file'}"
        + (" — STALE: the study file changed since its result" if d.get("stale") else ""),
        f"- sampler: {s['sampler']}, seed {s['seed']}, {s['samples']} samples (+ the nominal "
        "sample 0)",
        f"- stable: {summary['stable_fraction']:.4%} ({summary['stable_count']} of {s['samples']})",
        f"- yield: {y['fraction']:.4%} ({y['count']}) against {y['constraints_from']}",
        "- usage limits: 1 cm pilot sine at "
        + (
            f"{y['usage_frequency_hz']:.4g} Hz on every sample"
            if y.get("usage_frequency_hz")
            else "each sample's own rotor bandwidth"
        ),
        "",
        "| parameter | low | high | nominal | unit |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, r in summary["ranges"].items():
        low, high, nominal = (format_value(r[k], 6) for k in ("low", "high", "nominal"))
        lines.append(f"| {name} | {low} | {high} | {nominal} | {r['unit']} |")
    lines += [
        "",
        "| metric | nominal | p5 | p50 | p95 | worst |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in summary_rows(summary)]
    if y["constraints"]:
        lines += ["", "| constraint | min | max | satisfied by |", "| --- | --- | --- | --- |"]
        for c in y["constraints"]:
            lines.append(
                f"| {c['constraint']} | {format_value(c['min'])} | {format_value(c['max'])} "
                f"| {c['fraction_satisfied']:.4%} |"
            )
    lines += ["", "Worst cases over the stable samples:", ""]
    for key, w in summary["worst_case"].items():
        params = ", ".join(f"{k} = {format_value(v, 6)}" for k, v in w["parameters"].items())
        value = format_value(json_number(w["value"]), 6)
        lines.append(f"- {key}: {value} at sample {w['sample']} ({params})")
    t = summary["timing"]
    lines += [
        "",
        f"{s['rows']} rows in {t['seconds']:.1f} s ({t['us_per_sample']:.1f} µs/sample; matrices "
        f"{t['matrices_seconds']:.1f} s, metrics {t['metrics_seconds']:.1f} s, writing "
        f"{t['write_seconds']:.1f} s), engine {summary['engine']['name']}.",
        "",
    ]
    for name in summary["files"].get("plots", {}).values():
        lines.append(f"![{name}]({name})")
    return "\n".join(lines).rstrip() + "\n"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    return save_figure_atomic(fig, path)


def _bounds_of(summary: Mapping[str, Any], key: str) -> list[float]:
    out = []
    for c in summary["yield"]["constraints"]:
        label = {"x_R.peak_db": "peak_db(x_R)", "x_R.bandwidth_hz": "bandwidth_hz(x_R)"}.get(
            key, key
        )
        if c["constraint"] == label:
            out += [v for v in (c["min"], c["max"]) if isinstance(v, int | float)]
    return out


def _histograms(path: Path, kept, stable, summary) -> str:
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(HISTOGRAMS), figsize=(5.0 * len(HISTOGRAMS), 3.8))
    for ax, (key, label) in zip(axes, HISTOGRAMS, strict=True):
        v = kept[key][stable]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(80, max(10, int(np.sqrt(v.size)))), color="C0", alpha=0.8)
        nominal = summary["nominal"].get(key)
        if isinstance(nominal, float) and math.isfinite(nominal):
            ax.axvline(nominal, color="k", lw=1.2, label="nominal")
        for bound in _bounds_of(summary, key):
            ax.axvline(bound, color="C3", lw=1.2, ls="--", label="constraint")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(
        f"{summary['sweep']['name']}: {summary['stable_count']} stable of "
        f"{summary['sweep']['samples']} samples"
    )
    fig.tight_layout()
    return _save(fig, path).name


def heatmap_name(metric: str, px: str, py: str) -> str:
    return f"heatmap-{metric}-{px}-{py}.png"


def plot_heatmap(
    out_dir: Path,
    heatmap: Sequence[str],
    values: np.ndarray,
    stable: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    summary: Mapping[str, Any],
    *,
    bins: int | None = None,
) -> Path:
    """Median of ``values`` per (x, y) bin over the stable samples, as a PNG (atomic)."""
    plt = _pyplot()
    metric, px, py = heatmap
    ranges = summary["ranges"]
    x_lo, x_hi = ranges[px]["low"], ranges[px]["high"]
    y_lo, y_hi = ranges[py]["low"], ranges[py]["high"]
    if bins is None:
        if summary["sweep"]["sampler"] == "grid":
            bins = summary["sweep"]["grid_points"]
        elif summary["sweep"]["sampler"] == "vertices":
            bins = 2
        else:
            bins = int(np.clip(np.sqrt(values.size / 25.0), 4, 40))
    ok = stable & np.isfinite(values)
    ix = np.clip(((x[ok] - x_lo) / (x_hi - x_lo) * bins).astype(int), 0, bins - 1)
    iy = np.clip(((y[ok] - y_lo) / (y_hi - y_lo) * bins).astype(int), 0, bins - 1)
    grid = np.full(bins * bins, np.nan)
    if ok.any():
        key = iy * bins + ix
        v = values[ok]
        order = np.lexsort((v, key))
        key, v = key[order], v[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        counts = np.diff(np.r_[starts, key.size])
        grid[key[starts]] = 0.5 * (v[starts + (counts - 1) // 2] + v[starts + counts // 2])
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    mesh = ax.imshow(
        grid.reshape(bins, bins),
        origin="lower",
        extent=(x_lo, x_hi, y_lo, y_hi),
        aspect="auto",
        cmap="viridis",
        interpolation="nearest",
    )
    fig.colorbar(mesh, ax=ax, label=f"median {metric}")
    nx, ny = ranges[px]["nominal"], ranges[py]["nominal"]
    ax.plot([nx], [ny], marker="+", color="w", ms=12, mew=2, label="nominal")
    ax.set_xlabel(f"{px} [{ranges[px]['unit']}]")
    ax.set_ylabel(f"{py} [{ranges[py]['unit']}]")
    ax.set_title(f"{summary['sweep']['name']}: median {metric} per bin (stable samples)")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return _save(fig, out_dir / heatmap_name(metric, px, py))


def heatmap_from_samples(out_dir: Path, heatmap: Sequence[str], summary: dict[str, Any]) -> Path:
    """Redraw a heatmap from a finished sweep's ``samples.parquet`` (three columns read)."""
    import pyarrow.parquet as pq

    metric, px, py = heatmap
    table = pq.read_table(out_dir / SAMPLES_FILE, columns=["sample", "stable", metric, px, py])
    drawn = table.column("sample").to_numpy() > 0
    col = {k: table.column(k).to_numpy(zero_copy_only=False)[drawn] for k in (metric, px, py)}
    stable = table.column("stable").to_numpy(zero_copy_only=False)[drawn].astype(bool)
    path = plot_heatmap(
        out_dir, heatmap, col[metric].astype(float), stable, col[px], col[py], summary
    )
    summary.setdefault("files", {}).setdefault("plots", {})[f"heatmap {metric}"] = path.name
    write_summary(out_dir, summary)
    return path


def matches(sweep: Sweep, summary: Mapping[str, Any] | None, engine: str) -> bool:
    """Does a stored summary belong to this very sweep (same file bytes, samples, engine)?"""
    if not summary or not (sweep.results_dir / SAMPLES_FILE).exists():
        return False
    s = summary.get("sweep", {})
    return (
        sweep.file_hash is not None
        and s.get("file_sha256") == sweep.file_hash
        and s.get("samples") == sweep.row_count()
        and summary.get("engine", {}).get("name") == engine
    )
