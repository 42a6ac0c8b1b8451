"""Study files: one optimisation experiment written as a TOML plan, validated before it runs.

A study names the plant model, the control structure, the design variables and their bounds,
the objectives, the constraints and the optimiser (``docs/study-format.md`` is the reference).
:func:`load_study` reads and checks a file completely, so a typo fails in milliseconds with one
line ``<file>: <dotted.field>: <problem>`` (:class:`StudyError`) rather than hours into a run.

>>> study = Study.from_dict({
...     "study": {"name": "demo", "seed": 1},
...     "model": {"kind": "2mass"},
...     "variables": [{"name": "K_ls", "low": 0.05, "high": 0.6}],
...     "objectives": [{"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}],
...     "optimizer": {"method": "ipopt"},
... })
>>> study.variable_names
('layshaft_ratio',)
>>> bad = {**study.to_dict(), "variables": [{"name": "K_ls", "low": 0.6, "high": 0.2}]}
>>> try:
...     Study.from_dict(bad)
... except StudyError as exc:
...     print(exc)
<dict>: variables[0].low: must be below high (0.6 >= 0.2)
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    PlainValidator,
    PrivateAttr,
    field_validator,
    model_validator,
)

from swashlab.design.analysis.registry import HARDWARE_LIMITS, REGISTRY
from swashlab.design.limits import (
    MAX_BATCH_SIZE,
    MAX_ITER,
    MAX_ROBUST_SAMPLES,
    MAX_STARTS,
    MAX_TRIALS,
)
from swashlab.design.loop.controller import (
    DESIGN_ALIASES,
    ControllerParameters,
    ControllerStructure,
)
from swashlab.design.optimise.registry import OPTIMISERS
from swashlab.design.records import read_toml
from swashlab.design.study.validation import (
    NEEDS_SCA,
    PARAMETER_NEEDS,
    FieldIssue,
    error_message,
    parameter_message,
    short,
    table_at,
    table_keys,
    unknown_choice,
    validate_file,
)
from swashlab.models.errors import BadInput, FileError
from swashlab.models.parameter_files import file_overrides
from swashlab.models.parameters import PlantParameters, thesis

__all__ = [
    "HARDWARE_LIMITS",
    "METHODS",
    "METRICS",
    "MULTI_OBJECTIVE_METHODS",
    "Acceptance",
    "Compare",
    "Constraint",
    "MetricInfo",
    "Objective",
    "Optimizer",
    "PlantModel",
    "ResultsFolder",
    "ResultsName",
    "Structure",
    "Study",
    "StudyError",
    "StudyInfo",
    "Variable",
    "load_study",
    "parameter_file_overrides",
    "read_toml",
    "resolve_limit",
    "with_parameter_file",
]

# --------------------------------------------------------------------------------------------
# vocabulary
# --------------------------------------------------------------------------------------------

METHODS: tuple[str, ...] = tuple(OPTIMISERS)
Method = Literal[METHODS]  # type: ignore[valid-type]
MULTI_OBJECTIVE_METHODS = tuple(n for n, e in OPTIMISERS.items() if e.multi_objective)
ROBUST_METHODS = tuple(n for n, e in OPTIMISERS.items() if e.robust)
Output = Literal["x_p", "x_R"]
ObjectiveMetric = Literal[REGISTRY.objective_metrics]  # type: ignore[valid-type]
ConstraintMetric = Literal[REGISTRY.constraint_metrics]  # type: ignore[valid-type]


class MetricInfo(NamedTuple):
    """A metric's unit, scope (``channel`` needs an output; ``loop``/``usage`` do not), meaning."""

    unit: str
    scope: Literal["channel", "loop", "usage"]
    meaning: str


METRICS: dict[str, MetricInfo] = {
    name: MetricInfo(REGISTRY[name].unit, REGISTRY[name].scope, REGISTRY[name].meaning)
    for name in REGISTRY.constraint_metrics
}
"""The metrics a study may name (:data:`~swashlab.design.analysis.registry.REGISTRY`'s)."""

_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
_URL_RE = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*://.+")
_PLANT_NAMES = PlantParameters.names()
_CONTROLLER_NAMES = ControllerParameters.names()


def resolve_limit(value: float | str, params: PlantParameters) -> float:
    """A constraint bound as a number: floats pass, hardware-limit names read ``params``."""
    if isinstance(value, str):
        if value not in HARDWARE_LIMITS:
            raise BadInput(f"unknown hardware limit {value!r}")
        return float(HARDWARE_LIMITS[value][1](params))
    return float(value)


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


StudyError = FileError
"""A study, sweep or schedule file problem, one line: ``<file>: <dotted.field.path>: <problem>``
(the name this module has always used for :class:`~swashlab.models.errors.FileError`)."""


def _human(error: Mapping[str, Any]) -> tuple[tuple[str | int, ...], str]:
    """(loc, short message) of one pydantic error; names the study's tables and keys."""
    loc, kind = tuple(error["loc"]), error["type"]
    if kind == "missing" and len(loc) == 1 and table_at(Study, loc) is not None:
        return loc, f"missing (the [{loc[-1]}] table is required)"
    if kind == "extra_forbidden":
        table = table_at(Study, loc[:-1])
        if table is not None:
            return loc, f"unknown key; expected one of {', '.join(table_keys(table))}"
    return error_message(error)


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


def _limit(value: Any) -> float | str:
    if isinstance(value, str):
        if value not in HARDWARE_LIMITS:
            raise ValueError(unknown_choice(value, list(HARDWARE_LIMITS), "hardware limit "))
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ValueError(f"must be a finite number, got {value!r}")
        return float(value)
    raise ValueError(f"must be a number or a hardware-limit name, got {short(value)}")


Limit = Annotated[float | str, PlainValidator(_limit)]
PositiveInt = Annotated[int, Field(ge=1)]


def check_name(value: str) -> str:
    """A study or sweep name: it names the results folder."""
    if not _NAME_RE.fullmatch(value):
        raise ValueError(
            f"must be letters, digits, '_' or '-' only (it names the results folder), got {value!r}"
        )
    return value


def check_results(value: str | None) -> str | None:
    """A results folder: a non-empty path, or None for results/<name>."""
    if value is not None and not value.strip():
        raise ValueError("must be a folder path; leave it out for results/<name>")
    return value


ResultsName = Annotated[str, AfterValidator(check_name)]
"""A study or sweep name (it names the results folder)."""
ResultsFolder = Annotated[str | None, AfterValidator(check_results)]
"""A results folder, relative to the file's folder; None for results/<name>."""


class StudyInfo(_Table):
    """``[study]``: what the experiment is called, why, its seed, and where results go."""

    name: ResultsName
    description: str = ""
    seed: Annotated[int, Field(ge=0)]
    results: ResultsFolder = None
    storage: str = ""

    @field_validator("storage")
    @classmethod
    def _storage(cls, value: str) -> str:
        if value and not _URL_RE.fullmatch(value):
            raise ValueError(
                f"must be '' (journal file in the results folder) or an SQLAlchemy URL "
                f"such as sqlite:///study.db or postgresql://host/db, got {value!r}"
            )
        return value


def _checked_parameters(
    value: dict[str, float], names: Sequence[str], what: str, build: Callable[..., object]
) -> dict[str, float]:
    """``value`` if every key is one of ``names`` (an alias is named as such) and ``build``
    accepts the values; else the :class:`FieldIssue` of the first problem."""
    for name in value:
        if name not in names:
            hint = DESIGN_ALIASES.get(name)
            if hint in names:
                raise FieldIssue((name,), f"{name} is an alias; write {hint} here")
            raise FieldIssue((name,), unknown_choice(name, names, what))
    try:
        build(**value)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        raise FieldIssue((name,) if name in value else (), problem) from None
    return value


class PlantModel(_Table):
    """``[model]``: the plant kind and parameter overrides of :func:`thesis`."""

    kind: Literal["2mass", "3mass"]
    parameters: dict[str, FiniteFloat] = Field(default_factory=dict)

    @field_validator("parameters")
    @classmethod
    def _parameters(cls, value: dict[str, float]) -> dict[str, float]:
        return _checked_parameters(value, _PLANT_NAMES, "plant parameter ", thesis)


class Structure(_Table):
    """``[structure]``: which control blocks exist (:class:`ControllerStructure` fields)."""

    sca: Literal["none", "P", "PI", "PID"] = "none"
    feedback_actuator: Literal["none", "servo", "ideal"] = "none"
    stability_input: bool = False
    rotor_velocity_feedback: bool = False
    pressure_feedback: bool = False
    prefilter: bool = False

    def build(self) -> ControllerStructure:
        """The :class:`ControllerStructure` this table describes."""
        return ControllerStructure(**self.model_dump())


class Variable(_Table):
    """``[[variables]]``: one design variable and its search interval."""

    name: str
    low: FiniteFloat
    high: FiniteFloat
    log: bool = False
    start: FiniteFloat | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, value: str) -> str:
        if DESIGN_ALIASES.get(value, value) not in (*_PLANT_NAMES, *_CONTROLLER_NAMES):
            choices = (*DESIGN_ALIASES, *_PLANT_NAMES, *_CONTROLLER_NAMES)
            close = difflib.get_close_matches(value, choices, n=1)
            hint = (
                f"; did you mean {close[0]!r}?"
                if close
                else (
                    f"; expected an alias ({', '.join(DESIGN_ALIASES)}) "
                    "or a plant/controller parameter name"
                )
            )
            raise ValueError(f"unknown design variable {value!r}{hint}")
        return value

    @model_validator(mode="after")
    def _interval(self) -> Variable:
        if self.low >= self.high:
            raise FieldIssue(("low",), f"must be below high ({self.low} >= {self.high})")
        if self.log and self.low <= 0:
            raise FieldIssue(("low",), f"must be > 0 when log = true, got {self.low}")
        if self.start is not None and not self.low <= self.start <= self.high:
            raise FieldIssue(
                ("start",),
                f"must lie within [low, high] = [{self.low}, {self.high}], got {self.start}",
            )
        return self

    @property
    def parameter(self) -> str:
        """The canonical parameter name (aliases resolved)."""
        return DESIGN_ALIASES.get(self.name, self.name)

    @property
    def target(self) -> Literal["plant", "controller"]:
        """Whether the variable is a plant or a controller parameter."""
        return "plant" if self.parameter in _PLANT_NAMES else "controller"

    @property
    def label(self) -> str:
        """The name as written, with the canonical name when it was an alias."""
        return self.name if self.name == self.parameter else f"{self.name} ({self.parameter})"

    @property
    def initial(self) -> float:
        """``start``, else the interval's middle (geometric for log variables)."""
        if self.start is not None:
            return self.start
        return math.sqrt(self.low * self.high) if self.log else 0.5 * (self.low + self.high)


class Objective(_Table):
    """``[[objectives]]``: one channel metric to maximise or minimise."""

    metric: ObjectiveMetric
    output: Output
    direction: Literal["maximize", "minimize"]

    @property
    def label(self) -> str:
        """``metric(output)``, as printed."""
        return f"{self.metric}({self.output})"


class Constraint(_Table):
    """``[[constraints]]``: a bounded metric, or ``stable``."""

    metric: ConstraintMetric
    output: Output | None = None
    min: FiniteFloat | None = None
    max: Limit | None = None

    @field_validator("min", mode="before")
    @classmethod
    def _min(cls, value: Any) -> Any:
        if isinstance(value, str):
            raise ValueError("must be a number (hardware limits are upper bounds: use max)")
        return value

    @model_validator(mode="after")
    def _bounds(self) -> Constraint:
        info = METRICS[self.metric]
        if info.scope == "channel" and self.output is None:
            raise FieldIssue(("output",), f"missing; {self.metric} needs x_p or x_R")
        if info.scope != "channel" and self.output is not None:
            raise FieldIssue(("output",), f"not used by {self.metric} (a {info.scope} metric)")
        if self.metric == "stable":
            if self.min is not None or self.max is not None:
                key = "min" if self.min is not None else "max"
                raise FieldIssue((key,), "stable takes no bounds (it means 'must be stable')")
            return self
        if self.min is None and self.max is None:
            raise FieldIssue((), f"needs min and/or max to bound {self.metric}")
        if isinstance(self.max, str):
            unit = HARDWARE_LIMITS[self.max][0]
            if unit != info.unit:
                raise FieldIssue(
                    ("max",), f"{self.max!r} is in {unit} but {self.metric} is in {info.unit}"
                )
        elif self.min is not None and self.max is not None and self.min >= self.max:
            raise FieldIssue(("min",), f"must be below max ({self.min} >= {self.max})")
        return self

    @property
    def label(self) -> str:
        """``metric(output)``, or the metric alone when it has no output."""
        return f"{self.metric}({self.output})" if self.output else self.metric


class Optimizer(_Table):
    """``[optimizer]``: the method and its budgets."""

    method: Method
    trials: Annotated[int, Field(ge=1, le=MAX_TRIALS)] = 2000
    batch_size: Annotated[int, Field(ge=1, le=MAX_BATCH_SIZE)] = 64
    starts: Annotated[int, Field(ge=1, le=MAX_STARTS)] = 8
    max_iter: Annotated[int, Field(ge=1, le=MAX_ITER)] = 200
    quick_trials: Annotated[int, Field(ge=1, le=MAX_TRIALS)] = 200
    quick_starts: Annotated[int, Field(ge=1, le=MAX_STARTS)] = 2

    def trial_budget(self, quick: bool = False) -> int:
        """Optuna trials; ``quick`` (``--quick``) never exceeds the full budget."""
        return min(self.quick_trials, self.trials) if quick else self.trials

    def start_budget(self, quick: bool = False) -> int:
        """IPOPT starts; ``quick`` never exceeds the full count."""
        return min(self.quick_starts, self.starts) if quick else self.starts


class Compare(_Table):
    """``[compare]``: what the report puts beside the optimum."""

    thesis_strategies: bool = False


class Robust(_Table):
    """``[robust]``: optimise the worst case over a set of plant samples (multi-model design).

    ``ranges`` maps plant parameters to ``[lo, hi]`` or to a percentage ``±p`` given as the
    number ``p`` (e.g. ``blade_mass = 30.0`` is ±30 % of the study's value). The sample set is
    the nominal plant, the box's vertices (when ``vertices``) and ``samples`` Sobol points.
    """

    ranges: dict[str, float | list[float]]
    vertices: bool = True
    samples: Annotated[int, Field(ge=0, le=MAX_ROBUST_SAMPLES)] = 16
    usage_at: Literal["guaranteed", "each_sample"] = "guaranteed"
    """Where the usage limits are read: at the guaranteed (worst-case) bandwidth on every
    sample, or at each sample's own bandwidth."""

    @field_validator("ranges")
    @classmethod
    def _ranges(cls, value: dict) -> dict:
        if not value:
            raise ValueError("needs at least one parameter range")
        for name, spec in value.items():
            if isinstance(spec, list):
                if len(spec) != 2 or not all(isinstance(v, int | float) for v in spec):
                    raise FieldIssue((name,), "a range is [lo, hi] or a ±percentage number")
                spec = tuple(float(v) for v in spec)
            if not all(math.isfinite(v) for v in (spec if isinstance(spec, tuple) else (spec,))):
                raise FieldIssue((name,), f"must be finite, got {spec}")
            if name not in _PLANT_NAMES:
                close = difflib.get_close_matches(name, _PLANT_NAMES, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise FieldIssue((name,), f"unknown plant parameter {name!r}{hint}")
            if isinstance(spec, tuple) and spec[0] >= spec[1]:
                raise FieldIssue((name,), f"lo must be below hi ({spec[0]} >= {spec[1]})")
            if not isinstance(spec, tuple) and not 0 < spec < 100:
                raise FieldIssue((name,), f"a ±percentage must lie in (0, 100), got {spec}")
        return value

    def box(self, params: PlantParameters) -> dict[str, tuple[float, float]]:
        """Each range as (lo, hi) in the parameter's unit, around ``params``."""
        out = {}
        for name, spec in self.ranges.items():
            if isinstance(spec, list | tuple):
                out[name] = (float(spec[0]), float(spec[1]))
            else:
                nominal = getattr(params, name)
                out[name] = (nominal * (1 - spec / 100), nominal * (1 + spec / 100))
        return out


class Acceptance(_Table):
    """``[acceptance]``: nonlinear checks of the final candidates after the linear search.

    The best ``candidates`` feasible designs of the search (best first) are simulated on the
    nonlinear rig (:func:`~swashlab.design.verify.nonlinear.accept_design`); the study's best
    is the best one that passes every criterion given, and the record says which candidates
    were rejected and why. Not part of the plan: stored trials stay valid when it changes.
    """

    amplitude_m: Annotated[FiniteFloat, Field(gt=0.0, le=0.05)] = 0.01
    """Pilot amplitude of the sine tests [m]."""
    bandwidth_ratio_min: Annotated[FiniteFloat, Field(gt=0.0, le=2.0)] | None = None
    """Large-signal −3 dB bandwidth at ``amplitude_m`` / small-signal bandwidth, at least."""
    collective_supply_pressure_min_mpa: Annotated[FiniteFloat, Field(gt=0.0, le=100.0)] | None = (
        None
    )
    """Minimum supply pressure [MPa] of a collective sine (all three FCAs) at the bandwidth."""
    candidates: Annotated[int, Field(ge=1, le=8)] = 3

    @model_validator(mode="after")
    def _some(self) -> Acceptance:
        if self.bandwidth_ratio_min is None and self.collective_supply_pressure_min_mpa is None:
            raise FieldIssue(
                (), "needs bandwidth_ratio_min and/or collective_supply_pressure_min_mpa"
            )
        return self


# --------------------------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------------------------


class Study(_Table):
    """A validated study; build it with :func:`load_study` or :meth:`from_dict`.

    Equality compares the plan (the tables), not where it was read from.
    """

    model_config = ConfigDict(protected_namespaces=())

    study: StudyInfo
    model: PlantModel
    structure_table: Structure = Field(default_factory=Structure, alias="structure")
    controller: dict[str, FiniteFloat] = Field(default_factory=dict)
    variables: Annotated[tuple[Variable, ...], Field(strict=False)] = ()
    objectives: Annotated[tuple[Objective, ...], Field(strict=False, max_length=3)] = ()
    constraints: Annotated[tuple[Constraint, ...], Field(strict=False)] = ()
    optimizer: Optimizer
    compare: Compare = Field(default_factory=Compare)
    robust: Robust | None = None
    acceptance: Acceptance | None = None

    _source: str = PrivateAttr(default="<dict>")
    _file_hash: str | None = PrivateAttr(default=None)
    _base_dir: Path | None = PrivateAttr(default=None)

    # --- validation -------------------------------------------------------------------------
    @field_validator("controller")
    @classmethod
    def _controller(cls, value: dict[str, float]) -> dict[str, float]:
        return _checked_parameters(
            value, _CONTROLLER_NAMES, "controller parameter ", ControllerParameters.default
        )

    @model_validator(mode="after")
    def _consistent(self) -> Study:
        self._read_by_kind()
        structure = self.structure()
        method = self.optimizer.method
        seen: dict[str, int] = {}
        for i, var in enumerate(self.variables):
            where = ("variables", i, "name")
            if var.parameter in seen:
                raise FieldIssue(where, f"{var.label} is already variables[{seen[var.parameter]}]")
            seen[var.parameter] = i
            fixed = "model.parameters" if var.target == "plant" else "controller"
            if var.parameter in (
                self.model.parameters if var.target == "plant" else self.controller
            ):
                raise FieldIssue(
                    where, f"{var.label} is also set in [{fixed}]; fix it or vary it, not both"
                )
            need = PARAMETER_NEEDS.get(var.parameter)
            if need is not None and not need[0](structure):
                raise FieldIssue(where, f"{var.label} needs {need[1]} (missing in [structure])")
            for bound in ("low", "high"):
                self._check_value(var, getattr(var, bound), ("variables", i, bound))
        if method != "none" and not self.variables:
            raise FieldIssue(
                ("variables",), f"missing; optimizer.method = {method!r} needs [[variables]]"
            )
        count = len(self.objectives)
        if method != "none" and count == 0:
            raise FieldIssue(("objectives",), f"missing; optimizer.method = {method!r} needs one")
        if count > 1 and method not in MULTI_OBJECTIVE_METHODS:
            raise FieldIssue(
                ("objectives",),
                f"{method} takes one objective, got {count} "
                f"(multi-objective needs {' or '.join(MULTI_OBJECTIVE_METHODS)})",
            )
        labels = [o.label for o in self.objectives]
        for i, label in enumerate(labels):
            if label in labels[:i]:
                raise FieldIssue(
                    ("objectives", i), f"{label} is already objectives[{labels.index(label)}]"
                )
        params = self.plant_parameters()
        if self.acceptance is not None and self.robust is not None:
            raise FieldIssue(("acceptance",), "not available with [robust] (a nominal check)")
        if self.robust is not None:
            if self.optimizer.method not in ROBUST_METHODS:
                needs = " or ".join(ROBUST_METHODS)
                raise FieldIssue(("robust",), f"needs optimizer.method {needs}")
            for name, (lo, hi) in self.robust.box(params).items():
                for end, value in (("lo", lo), ("hi", hi)):
                    try:
                        thesis(**{**self.model.parameters, name: value})
                    except ValueError as exc:
                        raise FieldIssue(
                            ("robust", "ranges", name),
                            f"{end} end {value:g} is not a valid value: "
                            f"{parameter_message(exc)[1]}",
                        ) from None
        for i, con in enumerate(self.constraints):
            if con.metric == "sine_sca_travel_m" and not structure.has_sca_actuator:
                raise FieldIssue(
                    ("constraints", i, "metric"), f"sine_sca_travel_m needs {NEEDS_SCA}"
                )
            if isinstance(con.max, str) and con.min is not None:
                limit = resolve_limit(con.max, params)
                if con.min >= limit:
                    raise FieldIssue(
                        ("constraints", i, "min"),
                        f"must be below max = {con.max} ({con.min} >= {limit:g})",
                    )
        return self

    def _read_by_kind(self) -> None:
        """Every plant parameter the file sets, varies or samples is read by ``model.kind``."""
        from swashlab.models.reads import unread

        kind = self.model.kind
        groups: list[tuple[tuple[str | int, ...], list[str]]] = [
            (("model", "parameters"), list(self.model.parameters)),
            *(
                (("variables", i, "name"), [var.parameter])
                for i, var in enumerate(self.variables)
                if var.target == "plant"
            ),
        ]
        if self.robust is not None:
            groups.append((("robust", "ranges"), list(self.robust.ranges)))
        for where, names in groups:
            problem = unread(kind, names)
            if problem is not None:
                name, why = problem
                loc = where if where[0] == "variables" else (*where, name)
                raise FieldIssue(loc, f"{name}: {why}" if where[0] == "variables" else why)

    def _check_value(self, var: Variable, value: float, where: tuple[str | int, ...]) -> None:
        """A variable's bound must be a valid parameter value (signs, supply > tank)."""
        try:
            if var.target == "plant":
                thesis(**{**self.model.parameters, var.parameter: value})
            else:
                ControllerParameters.default(**{**self.controller, var.parameter: value})
        except ValueError as exc:
            name, problem = parameter_message(exc)
            text = f"{name} {problem}" if name else problem
            raise FieldIssue(where, text) from None

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], source: str = "<dict>", *, base_dir: Path | None = None
    ) -> Study:
        """Validate a parsed study; errors are :class:`StudyError` naming ``source``.

        ``base_dir`` anchors a relative ``results`` path (default: the current directory).
        """
        study = validate_file(cls, data, source, "study", _human)
        study._source = source
        study._base_dir = base_dir
        return study

    def to_dict(self) -> dict[str, Any]:
        """Plain TOML-shaped data; ``Study.from_dict(s.to_dict()) == s``."""
        return self.model_dump(mode="json", by_alias=True, exclude_none=True)

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and self.__dict__ == other.__dict__

    __hash__ = None  # type: ignore[assignment]

    # --- provenance and places --------------------------------------------------------------
    @property
    def source(self) -> str:
        """The file name as given to :func:`load_study`, or ``<dict>``."""
        return self._source

    @property
    def file_hash(self) -> str | None:
        """sha256 (hex) of the study file's bytes; None for a study built from a dict."""
        return self._file_hash

    @property
    def results_dir(self) -> Path:
        """Resolved results folder: ``results`` (default ``results/<name>``) from the file's
        folder."""
        base = self._base_dir if self._base_dir is not None else Path.cwd()
        return (base / (self.study.results or f"results/{self.study.name}")).resolve()

    @property
    def storage_url(self) -> str | None:
        """The SQLAlchemy URL, or None for the embedded journal file (:attr:`journal_path`)."""
        return self.study.storage or None

    @property
    def journal_path(self) -> Path:
        """The embedded Optuna journal file used when ``storage`` is empty."""
        return self.results_dir / "optuna-journal.log"

    # --- the design -------------------------------------------------------------------------
    @property
    def variable_names(self) -> tuple[str, ...]:
        """Canonical parameter names of the design variables, in file order."""
        return tuple(v.parameter for v in self.variables)

    @property
    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(low, high) arrays in :attr:`variable_names` order."""
        low = np.array([v.low for v in self.variables], dtype=float)
        high = np.array([v.high for v in self.variables], dtype=float)
        return low, high

    @property
    def initial(self) -> NDArray[np.float64]:
        """Each variable's ``start`` (or interval middle): where ``method = "none"`` evaluates."""
        return np.array([v.initial for v in self.variables], dtype=float)

    def structure(self) -> ControllerStructure:
        """The control structure of ``[structure]``."""
        return self.structure_table.build()

    def plant_parameters(self, values: Mapping[str, float] | None = None) -> PlantParameters:
        """``thesis(**model.parameters)``, with the plant entries of ``values`` on top."""
        return thesis(**self.model.parameters, **self._split(values, _PLANT_NAMES))

    def controller_parameters(
        self, values: Mapping[str, float] | None = None
    ) -> ControllerParameters:
        """``ControllerParameters.default(**controller)``, with ``values``' controller entries."""
        return ControllerParameters.default(
            **self.controller, **self._split(values, _CONTROLLER_NAMES)
        )

    @staticmethod
    def _split(values: Mapping[str, float] | None, names: tuple[str, ...]) -> dict[str, float]:
        out = {DESIGN_ALIASES.get(k, k): float(v) for k, v in (values or {}).items()}
        return {k: v for k, v in out.items() if k in names}

    resolve_limit = staticmethod(resolve_limit)


def _parameter_file(data: dict, folder: Path) -> dict:
    """``[model] parameters = "FILE"`` (a parameter set, e.g. from ``swashlab identify``) as
    the overrides table: the file's values that differ from the default, except the study's
    design variables (the study sets those)."""
    model = data.get("model")
    if not isinstance(model, dict) or not isinstance(model.get("parameters"), str):
        return data
    variables = [v.get("name") for v in data.get("variables", []) if isinstance(v, dict)]
    exclude = tuple(DESIGN_ALIASES.get(n, n) for n in variables if isinstance(n, str))
    kind = model.get("kind") if model.get("kind") in ("2mass", "3mass") else None
    values = file_overrides(model["parameters"], folder, exclude=exclude, kind=kind)
    return {**data, "model": {**model, "parameters": values}}


def parameter_file_overrides(data: dict, folder: Path) -> dict:
    """A parsed study-like file with ``[model] parameters = "FILE"`` (relative to ``folder``)
    replaced by the file's overrides table (the study's design variables left out)."""
    return _parameter_file(data, folder)


def with_parameter_file(
    data: dict, parameters: str | Path, *, exclude: tuple[str, ...] = ()
) -> dict:
    """A parsed study-like file on the parameter set ``parameters`` (``--params FILE``,
    relative to the current folder): it replaces a ``[model] parameters = "FILE"``; an inline
    ``[model.parameters]`` table wins over its values, as do the design variables and
    ``exclude`` (e.g. a scheduling variable), which it does not set."""
    model = data.get("model") if isinstance(data.get("model"), dict) else {}
    inline = model.get("parameters") if isinstance(model.get("parameters"), dict) else {}
    out = _parameter_file({**data, "model": {**model, "parameters": str(parameters)}}, Path())
    values = {k: v for k, v in out["model"]["parameters"].items() if k not in exclude}
    out["model"]["parameters"] = {**values, **inline}
    return out


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; every problem is one :class:`StudyError` line."""
    label = str(path)
    file = Path(path)
    data, raw = read_toml(path, "study")
    data = _parameter_file(data, file.parent)
    study = Study.from_dict(data, source=label, base_dir=file.parent)
    study._file_hash = hashlib.sha256(raw).hexdigest()
    return study
