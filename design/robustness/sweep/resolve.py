"""What a sweep file's ``[design]`` and ``[ranges]`` resolve to, and the checks on them.

The design comes from a study's result, a gain-table row or inline values, then ``--set``
overrides; ranges become absolute ``(low, high)`` ends that must leave the design valid, and
every swept parameter and constraint must be one a sweep can vary and evaluate.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.loop.controller import DESIGN_ALIASES, ControllerParameters
from swashlab.design.robustness.sweep.schema import (
    CONTROLLER,
    PLANT,
    DesignTable,
    SweepFile,
    canonical,
)
from swashlab.design.study.schema import METRICS, Constraint, Structure, StudyError, load_study
from swashlab.design.study.validation import PARAMETER_NEEDS, parameter_message
from swashlab.models.errors import MissingFile
from swashlab.models.parameters import thesis
from swashlab.models.reads import unread

__all__ = [
    "apply_overrides",
    "check_sweepable",
    "check_used",
    "parameter_value",
    "resolve_design",
    "resolve_ranges",
]


def parameter_value(design: Design, name: str) -> float:
    """The design's value of plant or controller parameter ``name`` (a canonical name)."""
    if name in PLANT:
        return float(getattr(design.params, name))
    return float(getattr(design.controller, name))


def _on_file(
    design: Design, parameters: str | None, base: Path, own: Sequence[str], origin: dict
) -> tuple[Design, dict[str, Any]]:
    """``design`` on the parameter set ``parameters`` (a file relative to ``base``): the
    values it sets that the design's model reads, except the design's ``own`` values."""
    if parameters is None:
        return design, origin
    from swashlab.models.parameter_files import file_overrides

    exclude = tuple(canonical(n) for n in own)
    values = file_overrides(parameters, base, exclude=exclude, kind=design.kind)
    file = Path(parameters) if Path(parameters).is_absolute() else base / parameters
    origin = {**origin, "parameters_file": str(file), "parameters_from_file": values}
    return dataclasses.replace(design, params=design.params.replace(**values)), origin


def resolve_design(
    table: DesignTable, source: str, base: Path, parameters: str | None = None
) -> tuple[Design, dict[str, Any], tuple[Constraint, ...] | None]:
    """The design, where it came from, and its study's constraints (None for inline).

    ``parameters`` (``[model] parameters``, a file relative to ``base``) sets the plant under
    the design: its values replace the design's, except the design's own variables (a study's
    or table's design variables, the inline values)."""
    from swashlab.design.study.run import design_from_dict, load_result

    if table.table is not None:
        from swashlab.design.gaintable.table import load_table, row_design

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
        own = [v["parameter"] for v in loaded["variables"]]
        if loaded.get("schedule"):
            own.append(loaded["schedule"]["variable"])
        design, origin = _on_file(design, parameters, base, own, origin)
        return (
            design,
            origin,
            tuple(Constraint.model_validate(c) for c in loaded["study"].get("constraints", [])),
        )
    if table.study is not None:
        path = base / table.study
        if not path.is_file():
            raise MissingFile(source, "design.study", f"no such study file {str(path)!r}")
        study = load_study(path)
        try:
            record = load_result(study.results_dir)
        except ValueError:  # none yet (NotFound), or not JSON
            raise MissingFile(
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
        design, origin = _on_file(design, parameters, base, study.variable_names, origin)
        return design, origin, tuple(study.constraints)
    structure = (table.structure or Structure()).build()
    values = {canonical(k): float(v) for k, v in table.values.items()}
    for name in values:
        need = PARAMETER_NEEDS.get(name)
        if need is not None and not need[0](structure):
            alias = next(k for k in table.values if canonical(k) == name)
            raise StudyError(source, f"design.values.{alias}", f"needs {need[1]}")
    plant = {k: v for k, v in values.items() if k in PLANT}
    controller = {k: v for k, v in values.items() if k in CONTROLLER}
    problem = unread(table.kind, plant)  # type: ignore[arg-type]
    if problem is not None:
        alias = next(k for k in table.values if canonical(k) == problem[0])
        raise StudyError(source, f"design.values.{alias}", problem[1])
    from_file: dict[str, float] = {}
    if parameters is not None:
        from swashlab.models.parameter_files import file_overrides

        from_file = file_overrides(parameters, base, exclude=tuple(plant), kind=table.kind)
    try:
        params = thesis(**{**from_file, **plant})
        gains = ControllerParameters.default(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        alias = next((k for k in table.values if canonical(k) == name), name)
        raise StudyError(source, f"design.values.{alias}" if alias else "design", problem) from None
    design = Design(table.kind, params, structure, gains)  # type: ignore[arg-type]
    origin: dict[str, Any] = {"from": "inline"}
    if parameters is not None:
        file = Path(parameters) if Path(parameters).is_absolute() else base / parameters
        origin = {**origin, "parameters_file": str(file), "parameters_from_file": from_file}
    return design, origin, None


def apply_overrides(design: Design, overrides: Mapping[str, float], source: str) -> Design:
    """``design`` with the given plant/controller values changed (``--set NAME=VALUE``)."""
    plant: dict[str, float] = {}
    controller: dict[str, float] = {}
    for written, value in overrides.items():
        where = f"--set {written}"
        name = canonical(written)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise StudyError(source, where, f"must be a finite number, got {value!r}")
        if name in PLANT:
            plant[name] = float(value)
        elif name in CONTROLLER:
            controller[name] = float(value)
        else:
            close = difflib.get_close_matches(name, [*PLANT, *CONTROLLER, *DESIGN_ALIASES], 1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise StudyError(source, where, f"unknown parameter {written!r}{hint}")
        need = PARAMETER_NEEDS.get(name)
        if need is not None and not need[0](design.structure):
            raise StudyError(source, where, f"needs {need[1]}")
    problem = unread(design.kind, plant)
    if problem is not None:
        written = next(k for k in overrides if canonical(k) == problem[0])
        raise StudyError(source, f"--set {written}", problem[1])
    try:
        params = design.params.replace(**plant)
        gains = design.controller.replace(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        written = next((k for k in overrides if canonical(k) == name), name)
        raise StudyError(source, f"--set {written}", problem) from None
    return dataclasses.replace(design, params=params, controller=gains)


def resolve_ranges(plan: SweepFile, design: Design, source: str) -> dict[str, tuple[float, float]]:
    """The ``[low, high]`` of each swept parameter (``pct`` ranges about the design's value)."""
    out: dict[str, tuple[float, float]] = {}
    for written, spec in plan.ranges.items():
        name = canonical(written)
        where = f"ranges.{written}"
        problem = unread(design.kind, [name] if name in PLANT else [])
        if problem is not None:
            raise StudyError(source, where, problem[1])
        nominal = parameter_value(design, name)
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
    plant = {k: v for k, v in values.items() if k in PLANT}
    controller = {k: v for k, v in values.items() if k in CONTROLLER}
    try:
        if plant:
            design.params.replace(**plant)
        if controller:
            design.controller.replace(**controller)
    except ValueError as exc:
        name, problem = parameter_message(exc)
        return f"{name} {problem}" if name else problem
    return ""


def check_sweepable(
    constraints: Sequence[Constraint], design: Design, source: str, field: str
) -> None:
    """Reject constraints the sweep engines cannot evaluate, naming the file and field."""
    for i, c in enumerate(constraints):
        where = f"{field}[{i}].metric" if field == "constraints" else field
        if c.metric != "stable" and REGISTRY.sweep_key(c.metric, c.output) is None:
            raise StudyError(
                source,
                where,
                f"{c.label} is not available in a sweep (batched metrics only: "
                f"{', '.join(m for m in METRICS if REGISTRY.sweep_key(m, 'x_R'))})"
                + ("; give [[constraints]] in the sweep file" if field != "constraints" else ""),
            )
        if c.metric == "sine_sca_travel_m" and not design.structure.has_sca_actuator:
            raise StudyError(source, where, "sine_sca_travel_m needs an SCA in the structure")


def check_used(
    design: Design, ranges: Mapping[str, tuple[float, float]], plan: SweepFile, source: str
) -> None:
    """Every swept parameter must change the design's closed loop."""
    import casadi as ca

    from swashlab.design.loop.architecture import controlled_linear_model

    model = controlled_linear_model(design.kind, design.structure)
    broken = controlled_linear_model(design.kind, design.structure, break_at_valve=True)
    names = model.parameter_names
    p = ca.SX.sym("p", len(names))
    expr = ca.vertcat(*[ca.vec(m) for m in (*model.abcd(p), *broken.abcd(p))])
    written = {canonical(k): k for k in plan.ranges}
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
