"""Gain tables: a study optimised over a grid of operating points, exported and re-evaluated.

A *scheduled study* is a study file (``docs/study-format.md``) with one more table::

    [schedule]
    variable = "bulk_modulus"                # a plant parameter the design does not vary
    values = [1.0e9, 1.2e9, 1.379e9, 1.6e9]  # the operating grid, strictly increasing
    label = "fluid temperature 90..20 °C"    # optional, for humans

:func:`run_schedule` optimises the design at every operating point with the study's IPOPT
formulation (maximise ``bandwidth_hz``), warm-started from the previous point's optimum (the
first point from the study's screened starts), re-evaluates each optimum exactly and checks
every constraint. The table record (``<results>/gain-table.json``) has one row per point: the
scheduling value, the design variables, the metrics, the constraint margins (>= 0 holds), the
feasibility and IPOPT's status, with the units of every column and its provenance.

:func:`export_table` writes it as CSV, JSON or MATLAB ``.mat``; :func:`load_table` reads any
of them (or a study's ``result.json`` as a one-row table) back; :func:`reevaluate` rebuilds every
row's design and reproduces the stored metrics; :func:`interpolate` evaluates the design linearly
interpolated between two grid points. ``docs/gain-tables.md`` is the reference.
"""

from __future__ import annotations

import copy
import csv
import difflib
import hashlib
import io
import json
import math
import re
import struct
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Annotated, Any

import numpy as np
import scipy.io
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, ValidationError, field_validator

from swashlab.design.analysis.evaluation import Design, Evaluation, evaluate
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.gaintable.record import FORMAT, FORMAT_VERSION, check_record
from swashlab.design.limits import MAX_SCHEDULE_POINTS, MAX_TABLE_BYTES
from swashlab.design.loop.controller import (
    ControllerParameters,
    ControllerStructure,
    controller_parameter_info,
)
from swashlab.design.optimise.ipopt import BandwidthProblem, IpoptResult, solve_bandwidth
from swashlab.design.progress import Progress, as_progress, events_only
from swashlab.design.records import (
    from_jsonable,
    to_jsonable,
    write_bytes_atomic,
    write_json_atomic,
)
from swashlab.design.study.run import (
    RESULT_FILE,
    StudyContext,
    exact_metric,
    ipopt_problem,
    ipopt_start_record,
    plan_fingerprint,
    provenance,
    screened_starts,
)
from swashlab.design.study.schema import (
    Study,
    StudyError,
    parameter_file_overrides,
    read_toml,
    with_parameter_file,
)
from swashlab.design.study.validation import FieldIssue, bounded
from swashlab.models.errors import BadInput, MissingFile
from swashlab.models.parameters import PlantParameters, parameter_info, thesis
from swashlab.models.reads import unread

__all__ = [
    "EXPORT_FORMATS",
    "PARTIAL_FILE",
    "REPRODUCE_RTOL",
    "TABLE_FILE",
    "Schedule",
    "ScheduledStudy",
    "export_table",
    "interpolate",
    "load_schedule",
    "load_table",
    "reevaluate",
    "resumed_rows",
    "row_design",
    "run_schedule",
    "table_from_result",
    "write_table",
]

TABLE_FILE = "gain-table.json"
PARTIAL_FILE = "gain-table.partial.json"
"""The rows done so far, rewritten atomically after every operating point, so an interrupted
``table run`` resumes at the next point (and gives the same table as an uninterrupted run)."""
EXPORT_FORMATS = ("csv", "json", "mat")
REPRODUCE_RTOL = 1e-9
"""A re-evaluated row must reproduce every stored metric to this relative difference."""

_PLANT_UNITS = {p.name: p.unit for p in parameter_info()}
_CONTROLLER_UNITS = {c["name"]: c["unit"] for c in controller_parameter_info()}
_BOOL_COLUMNS = ("stable", "feasible")
_TEXT_COLUMNS = ("status",)
# CSV header: these sections are written one '# section.key: value' line per entry.
_FLAT_SECTIONS = ("provenance", "schedule", "structure", "parameters", "controller")
_HEADER_RE = re.compile(r"#\s*([A-Za-z0-9_]+(?:\.[A-Za-z0-9_]+)?):\s?(.*)")


# --------------------------------------------------------------------------------------------
# the schedule
# --------------------------------------------------------------------------------------------


class Schedule(BaseModel):
    """``[schedule]``: the plant parameter the gains are scheduled on, and its grid."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    variable: str
    values: Annotated[
        tuple[Annotated[FiniteFloat, Field(strict=True)], ...],
        Field(strict=False, min_length=2, max_length=MAX_SCHEDULE_POINTS),
    ]
    label: str = ""

    @field_validator("variable")
    @classmethod
    def _variable(cls, value: str) -> str:
        if value not in _PLANT_UNITS:
            close = difflib.get_close_matches(value, list(_PLANT_UNITS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else " (see `swashlab model show`)"
            raise ValueError(f"unknown plant parameter {value!r}{hint}")
        return value

    @field_validator("values")
    @classmethod
    def _increasing(cls, values: tuple[float, ...]) -> tuple[float, ...]:
        for i in range(1, len(values)):
            if not values[i] > values[i - 1]:
                raise FieldIssue(
                    (i,),
                    f"must be strictly increasing: {values[i]!r} after values[{i - 1}] = "
                    f"{values[i - 1]!r}",
                )
        return values

    @property
    def unit(self) -> str:
        """The scheduling variable's unit, from the plant datasheet."""
        return _PLANT_UNITS[self.variable]

    def to_dict(self) -> dict[str, Any]:
        """The schedule as recorded in ``gain-table.json``."""
        return {
            "variable": self.variable,
            "unit": self.unit,
            "values": list(self.values),
            "label": self.label,
        }


def _schedule_error(source: str, error: Mapping[str, Any]) -> StudyError:
    loc, kind, value = tuple(error["loc"]), error["type"], error.get("input")
    ctx = error.get("ctx") or {}
    text = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    if kind == "value_error":
        exc = ctx.get("error")
        loc, message = (loc + exc.loc if isinstance(exc, FieldIssue) else loc), str(exc)
    elif kind == "extra_forbidden":
        message = f"unknown key; expected one of {', '.join(Schedule.model_fields)}"
    elif kind == "missing":
        message = "missing"
    elif kind == "too_long":
        message = f"at most {ctx['max_length']} operating points, got {ctx['actual_length']}"
    elif kind == "too_short":
        message = f"needs at least {ctx.get('min_length', 2)} operating points, got {text}"
    elif kind in ("float_type", "finite_number", "float_parsing"):
        message = f"must be a finite number, got {text}"
    elif kind == "string_type":
        message = f"must be a string, got {text}"
    elif kind in ("tuple_type", "list_type"):
        message = f"must be an array of numbers, got {text}"
    else:
        message = str(error["msg"])
    where = "schedule" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc)
    return StudyError(source, where, message)


def _parameter_problem(exc: ValueError) -> tuple[str, str]:
    match = re.fullmatch(r"parameter (\S+): (.*)", str(exc), flags=re.S)
    return (match[1], match[2]) if match else ("", str(exc))


def _point_study(
    data: Mapping[str, Any],
    variable: str | None,
    value: float | None,
    source: str,
    base_dir: Path | None = None,
) -> Study:
    """The study (TOML-shaped ``data``) at one operating point: ``variable = value`` fixed."""
    point = copy.deepcopy(dict(data))
    if variable is not None:
        model = point.setdefault("model", {})
        model["parameters"] = {**model.get("parameters", {}), variable: float(value)}
    return Study.from_dict(point, source=source, base_dir=base_dir)


@dataclass(frozen=True)
class ScheduledStudy:
    """A validated study and its :class:`Schedule`."""

    study: Study
    schedule: Schedule

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], source: str = "<dict>", *, base_dir: Path | None = None
    ) -> ScheduledStudy:
        """Validate a parsed scheduled study; errors are one-line :class:`StudyError`s."""
        if not isinstance(data, Mapping):
            raise StudyError(source, "", "a study must be a table")
        rest = dict(data)
        if "schedule" not in rest:
            raise StudyError(source, "schedule", "missing (the [schedule] table is required)")
        raw = rest.pop("schedule")
        if not isinstance(raw, Mapping):
            raise StudyError(source, "schedule", "must be a table ([schedule])")
        try:
            schedule = Schedule.model_validate(dict(raw))
        except ValidationError as exc:
            raise _schedule_error(source, exc.errors()[0]) from None
        study = Study.from_dict(rest, source=source, base_dir=base_dir)
        _check(study, schedule, source)
        return cls(study, schedule)

    def point(self, value: float) -> Study:
        """The study at one operating point (the scheduling variable fixed to ``value``)."""
        return _point_study(
            self.study.to_dict(),
            self.schedule.variable,
            value,
            self.study.source,
            self.study._base_dir,
        )

    @property
    def table_path(self) -> Path:
        """``<results>/gain-table.json``."""
        return self.study.results_dir / TABLE_FILE


def _check(study: Study, schedule: Schedule, source: str) -> None:
    """What the schedule must agree with: the objective, the design variables, each value."""
    objectives = study.objectives
    if len(objectives) != 1 or (objectives[0].metric, objectives[0].direction) != (
        "bandwidth_hz",
        "maximize",
    ):
        got = ", ".join(f"{o.direction} {o.label}" for o in objectives) or "none"
        raise StudyError(
            source,
            "objectives",
            f"a gain schedule uses the IPOPT formulation, which maximises one bandwidth_hz; "
            f"got {got}",
        )
    if not study.variables:
        raise StudyError(source, "variables", "missing; a gain schedule needs [[variables]]")
    variable = schedule.variable
    if variable in study.variable_names:
        i = study.variable_names.index(variable)
        raise StudyError(
            source,
            "schedule.variable",
            f"{variable} is a design variable (variables[{i}]); schedule a plant parameter the "
            "design does not vary",
        )
    if variable in study.model.parameters:
        raise StudyError(
            source,
            "schedule.variable",
            f"{variable} is also set in [model.parameters]; fix it or schedule it, not both",
        )
    problem = unread(study.model.kind, [variable])
    if problem is not None:
        raise StudyError(source, "schedule.variable", f"{variable}: {problem[1]}")
    data = study.to_dict()
    for i, value in enumerate(schedule.values):
        where = f"schedule.values[{i}]"
        try:
            thesis(**{**study.model.parameters, variable: value})
        except ValueError as exc:
            name, problem = _parameter_problem(exc)
            raise StudyError(source, where, f"{name or variable} {problem}") from None
        try:
            _point_study(data, variable, value, source)
        except StudyError as exc:
            problem = f"{variable} = {value!r}: {exc.field}: {exc.problem}"
            raise StudyError(source, where, problem) from None


def load_schedule(path: str | Path, parameters: str | Path | None = None) -> ScheduledStudy:
    """Read and validate a scheduled study file; every problem is one :class:`StudyError`.

    ``parameters`` (``table run --params FILE``) is a parameter set under the study: it
    replaces the file's ``[model] parameters = "FILE"``; the study's inline
    ``[model.parameters]``, design variables and scheduling variable win over it."""
    label, file = str(path), Path(path)
    data, raw = read_toml(path, "study")
    schedule = data.get("schedule")
    variable = schedule.get("variable") if isinstance(schedule, dict) else None
    exclude = (variable,) if isinstance(variable, str) else ()  # set per point
    if parameters is not None:
        data = with_parameter_file(data, parameters, exclude=exclude)
    elif isinstance(data.get("model"), dict) and isinstance(data["model"].get("parameters"), str):
        data = parameter_file_overrides(data, file.parent)  # [model] parameters = "FILE"
        for name in exclude:
            data["model"]["parameters"].pop(name, None)
    scheduled = ScheduledStudy.from_dict(data, source=label, base_dir=file.parent)
    digest = hashlib.sha256(raw)
    if parameters is not None:  # another plant: not the plain file's results
        digest.update(b"parameters:" + hashlib.sha256(Path(parameters).read_bytes()).digest())
    scheduled.study._file_hash = digest.hexdigest()
    return scheduled


# --------------------------------------------------------------------------------------------
# table layout
# --------------------------------------------------------------------------------------------


def _safe(text: str) -> str:
    """A MATLAB-safe column name: letters, digits and '_'."""
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", text)).strip("_")


def _layout(
    study: Study,
    schedule: dict[str, Any] | None,
    parameters: Mapping[str, float],
    controller: Mapping[str, float],
) -> dict[str, Any]:
    """Everything of a table but its rows: the design it describes and its columns' units."""
    variables = []
    for v in study.variables:
        target = v.target
        unit = (_PLANT_UNITS if target == "plant" else _CONTROLLER_UNITS)[v.parameter]
        variables.append(
            {
                "column": v.name,
                "parameter": v.parameter,
                "target": target,
                "unit": unit,
                "low": v.low,
                "high": v.high,
                "log": v.log,
            }
        )
    metrics = REGISTRY.table_metrics()  # every table's; constraint metrics not there are added
    known = {(m["metric"], m["output"]) for m in metrics}
    constraints, taken = [], set()
    for c in study.constraints:
        if c.metric != "stable" and (c.metric, c.output) not in known:
            column = REGISTRY.column(c.metric, c.output)
            metrics.append({"column": column, "metric": c.metric, "output": c.output})
            known.add((c.metric, c.output))
        column, n = f"margin_{_safe(c.label)}", 2
        while column in taken:
            column, n = f"margin_{_safe(c.label)}_{n}", n + 1
        taken.add(column)
        constraints.append(
            {
                "column": column,
                "constraint": c.label,
                "metric": c.metric,
                "output": c.output,
                "min": c.min,
                "max": c.max,
                "unit": REGISTRY["max_real_pole" if c.metric == "stable" else c.metric].unit,
            }
        )
    units: dict[str, str] = {}
    if schedule is not None:
        units[schedule["variable"]] = schedule["unit"]
    units.update({v["column"]: v["unit"] for v in variables})
    units["stable"] = "-"
    units.update({m["column"]: REGISTRY[m["metric"]].unit for m in metrics})
    units.update({c["column"]: c["unit"] for c in constraints})
    units.update({"feasible": "-", "status": "-"})
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "schedule": schedule,
        "model": study.model.kind,
        "structure": study.structure_table.model_dump(),
        "parameters": dict(parameters),
        "controller": dict(controller),
        "study": study.to_dict(),
        "variables": variables,
        "metrics": metrics,
        "constraints": constraints,
        "columns": list(units),
        "units": units,
    }


def _record(table: Mapping[str, Any], provenance: dict, rows: list[dict]) -> dict:
    """The table record, provenance first and the (long) study plan last."""
    head = {"format": FORMAT, "format_version": FORMAT_VERSION, "provenance": provenance}
    rest = {k: v for k, v in table.items() if k not in head and k != "study"}
    return {**head, **rest, "rows": rows, "study": table["study"]}


def _design_at(table: Mapping[str, Any], value: float | None, values: Sequence[float]) -> Design:
    """A row's design: the base parameters with the scheduling and design variables set."""
    plant: dict[str, float] = {}
    controller: dict[str, float] = {}
    if table["schedule"] is not None:
        plant[table["schedule"]["variable"]] = float(value)
    for spec, v in zip(table["variables"], values, strict=True):
        (plant if spec["target"] == "plant" else controller)[spec["parameter"]] = float(v)
    return Design(
        table["model"],
        PlantParameters(**table["parameters"]).replace(**plant),
        ControllerStructure(**table["structure"]),
        ControllerParameters(**table["controller"]).replace(**controller),
    )


def row_design(table: Mapping[str, Any], index: int) -> Design:
    """The design of row ``index`` of a loaded table (see :func:`load_table`)."""
    rows = table["rows"]
    if not -len(rows) <= index < len(rows):
        raise BadInput(f"row {index}: the table has {len(rows)} rows")
    row = rows[index]
    schedule = table["schedule"]
    value = row[schedule["variable"]] if schedule is not None else None
    return _design_at(table, value, [row[v["column"]] for v in table["variables"]])


def _context_at(table: Mapping[str, Any], value: float | None) -> StudyContext:
    """The study's constraints resolved at one operating point (hardware limits included)."""
    schedule = table["schedule"]
    variable = schedule["variable"] if schedule is not None else None
    return StudyContext(_point_study(table["study"], variable, value, "<table>"))


def _margin(ev: Evaluation, check: Mapping[str, Any]) -> float:
    """Signed distance to the bound, >= 0 when it holds; ``stable``: the slowest decay rate."""
    if check["constraint"] == "stable":
        return -ev.max_real_pole if ev.stable else min(-ev.max_real_pole, 0.0)
    value = check["value"]
    if math.isnan(value):
        return math.nan
    margins = []
    if check["min"] is not None:
        margins.append(value - check["min"])
    if check["max"] is not None:
        margins.append(check["max"] - value)
    return min(margins)


def _row(
    table: Mapping[str, Any],
    value: float | None,
    values: Sequence[float],
    ev: Evaluation,
    checks: list[dict],
    feasible: bool,
    status: str,
) -> dict[str, Any]:
    row: dict[str, Any] = {}
    if table["schedule"] is not None:
        row[table["schedule"]["variable"]] = float(value)
    for spec, v in zip(table["variables"], values, strict=True):
        row[spec["column"]] = float(v)
    row["stable"] = bool(ev.stable)
    for m in table["metrics"]:
        row[m["column"]] = float(exact_metric(ev, m["metric"], m["output"]))
    for spec, check in zip(table["constraints"], checks, strict=True):
        row[spec["column"]] = float(_margin(ev, check))
    row["feasible"] = bool(feasible)
    row["status"] = status
    return row


# --------------------------------------------------------------------------------------------
# running a schedule
# --------------------------------------------------------------------------------------------


TIE_RTOL = 1e-6
"""Optima whose bandwidths agree to this fraction are ties; the one nearest the previous
point's design wins, so the gains vary smoothly along the schedule."""


@dataclass(frozen=True)
class _Point:
    index: int
    values: tuple[float, ...]
    evaluation: Evaluation
    checks: list[dict]
    feasible: bool
    success: bool
    status: str
    objective: float

    @property
    def score(self) -> tuple[bool, bool, float]:
        objective = self.objective if math.isfinite(self.objective) else -math.inf
        return (self.feasible, self.evaluation.stable, objective)


def _end_points(
    table: Mapping[str, Any],
    ctx: StudyContext,
    problem: BandwidthProblem,
    value: float,
    result: IpoptResult,
    offset: int = 0,
) -> list[_Point]:
    """Every start's end point, evaluated exactly and checked against every constraint.

    ``solve_bandwidth`` already ran :func:`evaluate` on its end points; that evaluation is
    reused when its design is the row's design (it is: the same parameters, replaced).
    """
    points = []
    for i, start in enumerate(result.starts):
        design = _design_at(table, value, start.design)
        ev = start.evaluation
        if ev is None or design != _problem_design(problem, start.design):
            ev = evaluate(design)
        feasible, checks = ctx.check(ev)
        objective = exact_metric(ev, "bandwidth_hz", problem.output)
        points.append(
            _Point(
                offset + i,
                start.design,
                ev,
                checks,
                feasible,
                start.success,
                start.status,
                objective,
            )
        )
    return points


def _unit_box(table: Mapping[str, Any], values: Sequence[float]) -> np.ndarray:
    """Design values scaled to [0, 1] per variable (log-scaled for log variables)."""
    out = []
    for spec, v in zip(table["variables"], values, strict=True):
        lo, hi = spec["low"], spec["high"]
        if spec["log"]:
            v, lo, hi = math.log(max(v, lo)), math.log(lo), math.log(hi)
        out.append((v - lo) / (hi - lo))
    return np.array(out)


def _choose(
    table: Mapping[str, Any], points: list[_Point], previous: Sequence[float] | None
) -> _Point:
    """Feasible first, then the bandwidth; ties go to the design nearest ``previous``."""
    best = max(points, key=lambda p: p.score)
    if previous is None or not best.feasible:
        return best
    floor = best.objective - TIE_RTOL * abs(best.objective)
    ties = [p for p in points if p.feasible and p.objective >= floor]
    here = _unit_box(table, previous)
    return min(ties, key=lambda p: float(np.linalg.norm(_unit_box(table, p.values) - here)))


def _problem_design(problem: BandwidthProblem, values: Sequence[float]) -> Design:
    """The design ``solve_bandwidth`` evaluated at ``values`` (``BandwidthProblem.design``)."""
    plant, controller = {}, {}
    for name, value in zip(problem.variables, values, strict=True):
        (plant if name in _PLANT_UNITS else controller)[name] = float(value)
    return Design(
        problem.kind,
        problem.params.replace(**plant),
        problem.structure,
        problem.controller.replace(**controller),
    )


def _starts_status(ctx: StudyContext, result: IpoptResult, kind: str) -> list[dict]:
    return [{"kind": kind, **ipopt_start_record(ctx.variables, s)} for s in result.starts]


def run_schedule(
    file: str | Path | ScheduledStudy,
    *,
    quick: bool = False,
    progress: Progress | Callable[[int, int, dict], None] | None = None,
    write: bool = True,
) -> dict:
    """Optimise the study at every operating point; write and return the gain-table record.

    The first point starts IPOPT from the study's screened starts (``optimizer.starts``, or
    ``quick_starts`` with ``quick``); every later point from the previous point's optimum in
    IPOPT's warm-start mode (a small initial barrier keeps the active set), and from the
    screened starts too when that warm start fails or ends infeasible. Each row is the best end
    point: feasible first, then the bandwidth (ties: nearest the previous design).
    ``progress`` (:mod:`swashlab.design.progress`, or ``f(done, total, row)`` after each point)
    hears each point and its IPOPT starts.
    """
    progress = as_progress(progress)
    events = events_only(progress)
    scheduled = file if isinstance(file, ScheduledStudy) else load_schedule(file)
    study, schedule = scheduled.study, scheduled.schedule
    started = time.perf_counter()
    base = StudyContext(study)
    table = _layout(study, schedule.to_dict(), base.params.as_dict(), base.controller.as_dict())
    budget = study.optimizer.start_budget(quick)
    solve = {
        "n_random": 0,
        "seed": study.study.seed,
        "max_iter": study.optimizer.max_iter,
    }
    partial = scheduled.table_path.with_name(PARTIAL_FILE)
    plan = {
        "plan": plan_fingerprint(study),
        "schedule": schedule.to_dict(),
        "quick": quick,
        "starts": budget,
        "max_iter": study.optimizer.max_iter,
    }
    rows, status = resumed_rows(partial, plan) if write else ([], [])
    resumed = len(rows)
    previous = [rows[-1][v["column"]] for v in table["variables"]] if rows else None
    progress.phase("gain table", len(schedule.values), "points")
    if resumed:
        events.note(f"gain table: resumed after {resumed} points")
    for i, value in enumerate(schedule.values):
        if i < resumed:
            continue
        events.note(f"point {i + 1}/{len(schedule.values)}: {schedule.variable} = {value:.6g}")
        solve["progress"] = events
        ctx = StudyContext(scheduled.point(value))
        problem = ipopt_problem(ctx)
        kind = "screened" if previous is None else "warm"
        starts = screened_starts(ctx, budget) if previous is None else [previous]
        result = solve_bandwidth(problem, starts=starts, warm_start=previous is not None, **solve)
        points = _end_points(table, ctx, problem, value, result)
        tried = _starts_status(ctx, result, kind)
        if previous is not None and not (points[0].success and points[0].feasible):
            retry = solve_bandwidth(problem, starts=screened_starts(ctx, budget), **solve)
            points += _end_points(table, ctx, problem, value, retry, offset=len(points))
            tried += _starts_status(ctx, retry, "screened (after the warm start)")
        point = _choose(table, points, previous)
        row = _row(
            table, value, point.values, point.evaluation, point.checks, point.feasible, point.status
        )
        rows.append(row)
        status.append({"value": value, "chosen": point.index, "starts": tried})
        previous = list(point.values)
        if write:
            write_json_atomic(partial, {**plan, "rows": rows, "status": status})
        events.note(
            f"point {i + 1}/{len(schedule.values)}: {schedule.variable} = {value:.6g}: "
            f"{row['status']}, {'feasible' if row['feasible'] else 'INFEASIBLE'}"
        )
        progress.step(i + 1, row)
    origin = provenance(study, quick)
    origin.update(
        {
            "source": "gain schedule",
            "optimizer": "ipopt",
            "starts": budget,
            "max_iter": study.optimizer.max_iter,
            "optimizer_status": [r["status"] for r in rows],
            "all_feasible": all(r["feasible"] for r in rows),
        }
    )
    record = _record(table, origin, rows)
    record["optimizer_status"] = status
    record["seconds"] = time.perf_counter() - started
    record["resumed_points"] = resumed
    if write:
        write_table(scheduled.table_path, record)
        partial.unlink(missing_ok=True)
    return record


def resumed_rows(partial: Path, plan: Mapping[str, Any]) -> tuple[list[dict], list[dict]]:
    """The rows and statuses of an interrupted run of the same plan, else none."""
    try:
        data = json.loads(partial.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return [], []
    if not isinstance(data, dict) or any(data.get(k) != v for k, v in to_jsonable(plan).items()):
        return [], []  # another plan's rows: start over (the file is rewritten below)
    return from_jsonable(list(data.get("rows", []))), from_jsonable(list(data.get("status", [])))


# --------------------------------------------------------------------------------------------
# a study result as a one-row table
# --------------------------------------------------------------------------------------------


def table_from_result(record: Mapping[str, Any], source: str = "<result>") -> dict:
    """A study's ``result.json`` as a one-row table of its best design (re-evaluated exactly)."""
    best = record.get("best")
    if not best:
        raise BadInput(f"{source}: the study result has no best design")
    study = Study.from_dict(record["study"], source=source)
    table = _layout(study, None, record["parameters"], record["controller"])
    values = [float(best["variables"][v.parameter]) for v in study.variables]
    ev = evaluate(_design_at(table, None, values))
    feasible, checks = StudyContext(study).check(ev)
    status = best.get("source", "")
    for start in record.get("optimizer_status", {}).get("ipopt", {}).get("starts", []):
        if [float(start["design"][v.parameter]) for v in study.variables] == values:
            status = start["status"]
            break
    origin = {
        **record["provenance"],
        "source": "study result",
        "result_file": source,
        "optimizer": study.optimizer.method,
        "optimizer_status": [status],
        "all_feasible": feasible,
    }
    return _record(table, origin, [_row(table, None, values, ev, checks, feasible, status)])


# --------------------------------------------------------------------------------------------
# writing: JSON, CSV, MAT, atomically
# --------------------------------------------------------------------------------------------


def _write_json(table: Mapping[str, Any], handle: IO[bytes]) -> None:
    handle.write(json.dumps(to_jsonable(dict(table)), indent=2).encode("utf-8") + b"\n")


def _cell(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def _header(table: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """``(key, value)`` lines of the CSV header: every entry of the record but the rows."""
    lines: list[tuple[str, Any]] = []
    for key, value in table.items():
        if key in ("rows", "columns", "units", "optimizer_status", "seconds"):
            continue
        if key in _FLAT_SECTIONS and isinstance(value, Mapping):
            lines += [(f"{key}.{k}", v) for k, v in value.items()]
        else:
            lines.append((key, value))
    return lines


def _write_csv(table: Mapping[str, Any], handle: IO[bytes]) -> None:
    text = io.TextIOWrapper(handle, encoding="utf-8", newline="")
    text.write(
        "# swashlab gain table -- header lines are '# key: JSON value'; then the column names,"
        " their units, and one row per operating point\n"
    )
    for key, value in _header(table):
        text.write(f"# {key}: {json.dumps(to_jsonable(value), ensure_ascii=False)}\n")
    writer = csv.writer(text, lineterminator="\n")
    columns = table["columns"]
    writer.writerow(columns)
    writer.writerow([table["units"][c] for c in columns])
    for row in table["rows"]:
        writer.writerow([_cell(row[c]) for c in columns])
    text.flush()
    text.detach()


def _mat_value(value: Any) -> Any:
    """A MATLAB-friendly value: structs for dicts, '' for None, cell arrays for string lists."""
    if value is None:
        return ""
    if isinstance(value, Mapping):
        return {str(k): _mat_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        if value and all(isinstance(v, str) for v in value):
            return np.array(value, dtype=object)
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return np.array(value, dtype=float)
        return np.array([_mat_value(v) for v in value], dtype=object)
    if isinstance(value, bool):
        return float(value)
    return value


def _write_mat(table: Mapping[str, Any], handle: IO[bytes]) -> None:
    columns, rows = table["columns"], table["rows"]
    data: dict[str, Any] = {}
    for c in columns:
        if c in _TEXT_COLUMNS:
            data[c] = np.array([str(r[c]) for r in rows], dtype=object)
        else:
            data[c] = np.array([float(r[c]) for r in rows], dtype=float)
    meta = {k: v for k, v in table.items() if k not in ("rows", "optimizer_status")}
    mdict: dict[str, Any] = {
        "gain_table": data,
        "units": dict(table["units"]),
        "provenance": _mat_value(table["provenance"]),
        "parameters": dict(table["parameters"]),
        "controller": dict(table["controller"]),
        "structure": dict(table["structure"]),
        "record_json": json.dumps(to_jsonable(meta)),
    }
    if table["schedule"] is not None:
        mdict["schedule"] = _mat_value(table["schedule"])
    savemat(handle, mdict, long_field_names=True, oned_as="column", do_compression=True)


savemat = scipy.io.savemat  # module attribute, so tests can make the writer fail

_WRITERS: dict[str, Callable[[Mapping[str, Any], IO[bytes]], None]] = {
    "csv": _write_csv,
    "json": _write_json,
    "mat": _write_mat,
}


def write_table(path: str | Path, table: Mapping[str, Any], fmt: str | None = None) -> Path:
    """Write ``table`` atomically as ``fmt`` (default: from the suffix; ``.json`` otherwise)."""
    path = Path(path)
    fmt = fmt or path.suffix.lstrip(".").lower() or "json"
    if fmt not in _WRITERS:
        raise BadInput(f"--format: unknown {fmt!r}; expected one of {', '.join(_WRITERS)}")
    write_bytes_atomic(path, lambda handle: _WRITERS[fmt](table, handle), sync=True)
    return path


def export_table(source: str | Path, fmt: str, out: str | Path | None = None) -> Path:
    """Read a gain table or study result and write it as ``fmt`` (csv, json, mat)."""
    if fmt not in EXPORT_FORMATS:
        raise BadInput(f"--format: unknown {fmt!r}; expected one of {', '.join(EXPORT_FORMATS)}")
    path = _resolve(Path(source))
    table = load_table(path)
    if out is None:
        stem = "gain-table" if table["schedule"] is not None else "best-design"
        out = path.parent / f"{stem}.{fmt}"
    return write_table(out, table, fmt)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


def _resolve(path: Path) -> Path:
    if path.is_dir():
        for name in (TABLE_FILE, RESULT_FILE):
            if (path / name).exists():
                return path / name
        raise MissingFile(str(path), "", f"no {TABLE_FILE} or {RESULT_FILE} in this folder")
    if not path.exists():
        raise MissingFile(str(path), "", "no such file")
    return path


def _typed(column: str, value: Any) -> Any:
    if column in _TEXT_COLUMNS:
        return str(value)
    if column in _BOOL_COLUMNS:
        if isinstance(value, str):
            return value.strip().lower() in ("1", "1.0", "true")
        return bool(value)
    return float(value)


def _checked(table: dict, path: Path) -> dict:
    """Rows typed per column, and the keys every table has (then :func:`check_record`)."""
    if not isinstance(table, Mapping):
        check_record(table, str(path))
    missing = [
        k
        for k in ("schedule", "model", "structure", "parameters", "controller", "study", "rows")
        if k not in table
    ]
    if table.get("format") != FORMAT or missing:
        what = f"missing {', '.join(missing)}" if missing else f"format {table.get('format')!r}"
        raise BadInput(f"{path}: not a swashlab gain table ({what})")
    check_record(table, str(path))
    columns = table["columns"]
    rows = []
    for i, row in enumerate(table["rows"]):
        absent = [c for c in columns if c not in row]
        if absent:
            raise BadInput(f"{path}: row {i}: missing column {absent[0]}")
        try:
            rows.append({c: _typed(c, row[c]) for c in columns})
        except (TypeError, ValueError) as exc:
            raise BadInput(f"{path}: row {i}: {exc}") from None
    table["rows"] = rows
    return table


def _read_json(path: Path) -> dict:
    data = json.loads(path.read_text(encoding="utf-8"))
    if isinstance(data, dict) and data.get("format") != FORMAT and "best" in data:
        return table_from_result(data, source=str(path))
    return _checked(data, path)


def _read_csv(path: Path) -> dict:
    table: dict[str, Any] = {}
    body = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            match = _HEADER_RE.fullmatch(line)
            if match:
                key, value = match[1], json.loads(match[2])
                section, _, sub = key.partition(".")
                if sub:
                    table.setdefault(section, {})[sub] = value
                else:
                    table[key] = value
        elif line.strip():
            body.append(line)
    rows = list(csv.reader(body))
    if len(rows) < 2:
        raise BadInput(f"{path}: not a swashlab gain table (no column names and units rows)")
    columns, units = rows[0], rows[1]
    if len(units) != len(columns):
        raise BadInput(f"{path}: the units row has {len(units)} cells for {len(columns)} columns")
    table["columns"], table["units"] = columns, dict(zip(columns, units, strict=True))
    data = []
    for i, cells in enumerate(rows[2:]):
        if len(cells) != len(columns):
            raise BadInput(f"{path}: row {i}: {len(cells)} cells for {len(columns)} columns")
        data.append(dict(zip(columns, cells, strict=True)))
    table["rows"] = data
    return _checked(table, path)


def _read_mat(path: Path) -> dict:
    data = scipy.io.loadmat(path, simplify_cells=True)
    if "record_json" not in data or "gain_table" not in data:
        raise BadInput(f"{path}: not a swashlab gain table (no record_json / gain_table)")
    table = json.loads(str(data["record_json"]))
    vectors = data["gain_table"]
    columns = table.get("columns", [])
    n = len(np.atleast_1d(vectors[columns[0]])) if columns else 0
    rows = []
    for i in range(n):
        row = {}
        for c in columns:
            cells = vectors[c]
            cells = [cells] if isinstance(cells, str) else list(np.atleast_1d(cells))
            row[c] = cells[i] if c in _TEXT_COLUMNS else float(cells[i])
        rows.append(row)
    table["rows"] = rows
    return _checked(table, path)


def load_table(path: str | Path) -> dict:
    """A gain table from JSON, CSV or MAT (or a folder's ``gain-table.json``); a study's
    ``result.json`` becomes a one-row table of its best design."""
    path = _resolve(Path(path))
    suffix = path.suffix.lower()
    readers = {".json": _read_json, ".csv": _read_csv, ".mat": _read_mat}
    if suffix not in readers:
        raise BadInput(f"{path}: unknown table format {suffix!r}; expected .csv, .json or .mat")
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise BadInput(f"{path}: {size} bytes; a gain table may be at most {MAX_TABLE_BYTES}")
    try:
        return readers[suffix](path)
    except BadInput:
        raise
    except _PARSER_ERRORS as exc:  # what the file's parsers raise on a broken file
        problem = bounded(f"{type(exc).__name__}: {exc}")
        raise BadInput(f"{path}: not a swashlab gain table ({problem})") from None
    except RecursionError:
        raise BadInput(f"{path}: not a swashlab gain table (nested too deep)") from None


_PARSER_ERRORS = (
    ValueError,
    KeyError,
    TypeError,
    IndexError,
    AttributeError,
    OverflowError,
    EOFError,
    OSError,
    struct.error,
    zlib.error,
    scipy.io.matlab.MatReadError,
)


# --------------------------------------------------------------------------------------------
# re-evaluating and interpolating
# --------------------------------------------------------------------------------------------


def _relative(a: float, b: float) -> float:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def _evaluate_row(table: Mapping[str, Any], value: float | None, values: Sequence[float]):
    ev = evaluate(_design_at(table, value, values))
    ctx = _context_at(table, value)
    feasible, checks = ctx.check(ev)
    return ev, feasible, checks


def reevaluate(table: Mapping[str, Any]) -> dict:
    """Rebuild and evaluate every row's design; the largest relative difference to its metrics."""
    schedule = table["schedule"]
    report_rows = []
    for row in table["rows"]:
        value = row[schedule["variable"]] if schedule is not None else None
        values = [row[v["column"]] for v in table["variables"]]
        ev, feasible, _ = _evaluate_row(table, value, values)
        worst, column = 0.0 if ev.stable == row["stable"] else math.inf, "stable"
        for m in table["metrics"]:
            diff = _relative(row[m["column"]], exact_metric(ev, m["metric"], m["output"]))
            if diff > worst:
                worst, column = diff, m["column"]
        report_rows.append(
            {
                "value": value,
                "stable": ev.stable,
                "feasible": feasible,
                "stored_feasible": row["feasible"],
                "max_relative_difference": worst,
                "worst_column": column if worst > 0 else None,
            }
        )
    worst = max((r["max_relative_difference"] for r in report_rows), default=0.0)
    return {
        "variable": schedule["variable"] if schedule is not None else None,
        "rows": report_rows,
        "max_relative_difference": worst,
        "tolerance": REPRODUCE_RTOL,
        "reproduced": worst <= REPRODUCE_RTOL,
    }


def interpolate(table: Mapping[str, Any], at: float) -> dict:
    """Evaluate the design linearly interpolated (per design variable) at ``variable = at``."""
    schedule = table["schedule"]
    if schedule is None:
        raise BadInput("--at: the table is not scheduled (one design); nothing to interpolate")
    variable = schedule["variable"]
    grid = [row[variable] for row in table["rows"]]
    if not math.isfinite(at) or not grid[0] <= at <= grid[-1]:
        raise BadInput(
            f"--at {at!r}: outside the table's {variable} grid [{grid[0]!r}, {grid[-1]!r}] "
            "(the table does not extrapolate)"
        )
    i = min(int(np.searchsorted(grid, at, side="right")) - 1, len(grid) - 2)
    lo, hi = table["rows"][i], table["rows"][i + 1]
    weight = (at - grid[i]) / (grid[i + 1] - grid[i])
    columns = [v["column"] for v in table["variables"]]
    values = [lo[c] + weight * (hi[c] - lo[c]) for c in columns]
    try:
        ev, feasible, checks = _evaluate_row(table, at, values)
    except (ValueError, StudyError) as exc:
        raise BadInput(f"--at {at!r}: {exc}") from None
    for check in checks:
        check["margin"] = _margin(ev, check)
    return {
        "variable": variable,
        "unit": schedule["unit"],
        "at": at,
        "between": [grid[i], grid[i + 1]],
        "weight": weight,
        "neighbours_feasible": [lo["feasible"], hi["feasible"]],
        "design": dict(zip(columns, values, strict=True)),
        "units": {c: table["units"][c] for c in columns},
        "stable": ev.stable,
        "max_real_pole": ev.max_real_pole,
        "feasible": feasible,
        "metrics": {
            m["column"]: exact_metric(ev, m["metric"], m["output"]) for m in table["metrics"]
        },
        "constraints": checks,
    }
