"""Running a study: optimise, re-evaluate the best designs exactly, and write the lab record.

``run_study`` dispatches on ``optimizer.method``:

- ``none``: evaluate the design at the variables' starts (and the thesis strategies);
- ``optuna-tpe`` / ``optuna-nsga2``: batched Optuna search, persisted and resumable;
- ``ipopt``: multi-start IPOPT from the starts and Sobol points (:mod:`.optimize_ipopt`);
- ``optuna+ipopt``: Optuna, then IPOPT polishing the best Optuna points.

Every reported design is re-evaluated with the one-at-a-time exact path and checked against
every constraint. The record (``result.json``) carries its provenance: swashlab and library
versions, the study file's sha256, the seed, the date, the parameters, the optimiser's status.
It is written atomically (temporary file, then rename).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import platform
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, Evaluation, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.strategies import evaluate_strategies, strategies
from swashlab.design.optimise.ipopt import BandwidthProblem, solve_bandwidth
from swashlab.design.optimise.search import (
    ConstraintSpec,
    ObjectiveSpec,
    PlanChanged,
    VariableSpec,
    constraint_matrix,
    feasible_trials,
    open_storage,
    run_optuna,
)
from swashlab.design.records import write_json_atomic
from swashlab.design.study.schema import Study, StudyError, resolve_limit
from swashlab.models import PlantParameters

__all__ = [
    "StudyContext",
    "batch_key",
    "design_dict",
    "design_from_dict",
    "exact_metric",
    "ipopt_problem",
    "load_result",
    "optuna_specs",
    "plan_fingerprint",
    "provenance",
    "run_study",
    "screened_starts",
    "write_json_atomic",
]

RESULT_FILE = "result.json"
FORMULATION = "2"
"""Bumped when a metric's or constraint's meaning changes (2: robust usage at the guaranteed
bandwidth), so stored trials of the old meaning are never resumed."""
PLAN_PARTS = (
    "model",
    "structure",
    "controller",
    "variables",
    "objectives",
    "constraints",
    "robust",
)
"""The parts of a study file that define the problem (not the budget, seed or description)."""
_BATCH_CHANNEL = {
    "bandwidth_hz": "bandwidth_hz",
    "upper_bandwidth_hz": "upper_bandwidth_hz",
    "peak_db": "peak_db",
    "peak_hz": "peak_hz",
    "phase_deg_at_10hz": "phase_deg",
}
_BATCH_OTHER = {
    "phase_margin_deg": "phase_margin_deg",
    "sine_spool_opening_m": "sine.spool_opening_m",
    "sine_flow_l_per_min": "sine.flow_l_per_min",
    "sine_piston_travel_m": "sine.piston_travel_m",
    "sine_sca_travel_m": "sine.sca_travel_m",
}


def batch_key(metric: str, output: str | None) -> str | None:
    """The :class:`BatchEvaluator` array of a study metric, or None if only exact."""
    if metric in _BATCH_CHANNEL:
        return f"{output}.{_BATCH_CHANNEL[metric]}"
    return _BATCH_OTHER.get(metric)


def exact_metric(ev: Evaluation, metric: str, output: str | None) -> float:
    """A study metric from the exact evaluation (nan when the design is unstable)."""
    if metric == "stable":
        return 1.0 if ev.stable else 0.0
    if not ev.stable:
        return math.nan
    if output is not None:
        channel = ev.channels[output]
        name = "phase_deg" if metric == "phase_deg_at_10hz" else metric
        return float(getattr(channel, name))
    if metric == "phase_margin_deg":
        return ev.margins.phase_margin_deg
    if metric == "gain_margin_db":
        return ev.margins.gain_margin_db
    test, _, rest = metric.partition("_")
    usage = ev.sine_usage if test == "sine" else ev.step_usage
    if usage is None:
        return math.nan
    signal = {
        "spool_opening_m": "x_v",
        "flow_l_per_min": "Q_L",
        "piston_travel_m": "x_p",
        "sca_travel_m": "x_SCA",
    }[rest]
    value = usage.peaks.get(signal, math.nan)
    return value * 6e4 if signal == "Q_L" else value


def design_dict(design: Design) -> dict:
    """Everything needed to rebuild ``design`` (see :func:`design_from_dict`)."""
    return {
        "kind": design.kind,
        "structure": dataclasses.asdict(design.structure),
        "parameters": design.params.as_dict(),
        "controller": design.controller.as_dict(),
    }


def design_from_dict(data: dict) -> Design:
    return Design(
        data["kind"],
        PlantParameters(**data["parameters"]),
        ControllerStructure(**data["structure"]),
        ControllerParameters(**data["controller"]),
    )


CONSTRAINT_RTOL = 1e-6
"""A constraint holds within this fraction of its bound: IPOPT meets active constraints to its
tolerance (1e-8), so an optimum on the pump-share limit may read 19.7300000001 L/min."""


def _within(value: float, low: float | None, high: float | None) -> bool:
    if math.isnan(value):
        return False
    if low is not None and value < low - CONSTRAINT_RTOL * max(abs(low), 1e-12):
        return False
    return high is None or value <= high + CONSTRAINT_RTOL * max(abs(high), 1e-12)


class StudyContext:
    """The study's fixed design and its constraints resolved against the parameters.

    What a study run and a gain table (one context per operating point) build on: the plant
    and controller parameters, the structure, the variables' names, and each constraint with
    its bounds as numbers (hardware-limit names read from the parameters).
    """

    def __init__(self, study: Study) -> None:
        self.study = study
        self.params = study.plant_parameters()
        self.controller = study.controller_parameters()
        self.structure = study.structure()
        self.kind = study.model.kind
        self.variables = study.variable_names
        self.constraints = []
        for c in study.constraints:
            high = None if c.max is None else resolve_limit(c.max, self.params)
            self.constraints.append((c, c.min, high))

    def design(self, values) -> Design:
        mapping = dict(zip(self.variables, map(float, values), strict=True))
        return Design(
            self.kind,
            self.study.plant_parameters(mapping),
            self.structure,
            self.study.controller_parameters(mapping),
        )

    def check(self, ev: Evaluation) -> tuple[bool, list[dict]]:
        rows, ok = [], ev.stable
        for c, low, high in self.constraints:
            value = exact_metric(ev, c.metric, c.output)
            if c.metric == "stable":
                satisfied = ev.stable
            else:
                satisfied = _within(value, low, high)
            ok = ok and bool(satisfied)
            rows.append(
                {
                    "constraint": c.label,
                    "value": value,
                    "min": low,
                    "max": high,
                    "satisfied": bool(satisfied),
                }
            )
        return ok, rows

    def record_design(self, values, source: str, usage_frequency_hz: float | None = None) -> dict:
        """The design's exact evaluation and constraint check; the usage limits are read at
        ``usage_frequency_hz`` (default: the design's own rotor bandwidth)."""
        design = self.design(values)
        ev = evaluate(design, usage_frequency_hz=usage_frequency_hz)
        feasible, rows = self.check(ev)
        objectives = {o.label: exact_metric(ev, o.metric, o.output) for o in self.study.objectives}
        return {
            "source": source,
            "variables": dict(zip(self.variables, map(float, values), strict=True)),
            "objectives": objectives,
            "feasible": feasible,
            "constraints": rows,
            "evaluation": ev.to_dict(),
            "design": design_dict(design),
        }


def provenance(study: Study, quick: bool) -> dict:
    """Where a record came from: library versions, the study file and its hash, seed, date.

    Shared by study results and gain tables, so both carry the same reproducibility fields.
    """
    versions = {}
    for package in ("swashlab", "casadi", "optuna", "numpy", "scipy", "control"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {
        "swashlab_version": versions["swashlab"],
        "versions": versions,
        "python": platform.python_version(),
        "study_name": study.study.name,
        "study_file": study.source,
        "study_file_sha256": study.file_hash,
        "seed": study.study.seed,
        "plan": plan_fingerprint(study),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "quick": quick,
    }


def plan_fingerprint(study: Study) -> dict[str, str]:
    """A short hash of each part of the problem, and the formulation's version."""
    data = study.to_dict()
    out = {"formulation": FORMULATION}
    for part in PLAN_PARTS:
        text = json.dumps(data.get(part), sort_keys=True, default=str)
        out[part] = hashlib.sha256(text.encode()).hexdigest()[:16]
    return out


def optuna_specs(
    ctx: StudyContext,
) -> tuple[list[VariableSpec], list[ObjectiveSpec], list[ConstraintSpec]]:
    """The study's variables, objectives and constraints as batch-evaluation specs."""
    variables = [VariableSpec(v.parameter, v.low, v.high, v.log) for v in ctx.study.variables]
    objectives = []
    for o in ctx.study.objectives:
        key = batch_key(o.metric, o.output)
        if key is None:
            raise ValueError(f"objectives: {o.label} is not available to the batched search")
        objectives.append(ObjectiveSpec(key, o.direction))
    constraints = []
    for c, low, high in ctx.constraints:
        if c.metric == "stable":
            continue  # always the first column of the constraint matrix
        key = batch_key(c.metric, c.output)
        if key is None:
            raise ValueError(
                f"constraints: {c.label} is checked exactly but is not available to the batched"
                " search; remove it or use method = 'ipopt'"
            )
        constraints.append(ConstraintSpec(key, low, high))
    return variables, objectives, constraints


def ipopt_problem(ctx: StudyContext) -> BandwidthProblem:
    """The study as IPOPT's bandwidth problem: maximise ``bandwidth_hz`` subject to the peak,
    phase-margin and sine-usage constraints (others are only checked exactly afterwards).

    Raises ValueError unless the single objective is to maximise ``bandwidth_hz``.
    """
    (objective,) = ctx.study.objectives
    if objective.metric != "bandwidth_hz" or objective.direction != "maximize":
        raise ValueError("objectives: the IPOPT formulation maximises bandwidth_hz")
    peaks, pm, usage = {}, None, {}
    for c, low, high in ctx.constraints:
        if c.metric == "peak_db" and high is not None:
            peaks[c.output] = high
        elif c.metric == "phase_margin_deg" and low is not None:
            pm = low
        elif (
            c.metric in ("sine_spool_opening_m", "sine_flow_l_per_min", "sine_piston_travel_m")
            and high is not None
        ):
            usage[c.metric] = high
    low, high = ctx.study.bounds
    return BandwidthProblem(
        kind=ctx.kind,
        structure=ctx.structure,
        params=ctx.params,
        controller=ctx.controller,
        variables=ctx.variables,
        low=tuple(low),
        high=tuple(high),
        output=objective.output,
        peak_max_db=peaks,
        phase_margin_min_deg=pm,
        sine_spool_max_m=usage.get("sine_spool_opening_m"),
        sine_flow_max_l_per_min=usage.get("sine_flow_l_per_min"),
        sine_travel_max_m=usage.get("sine_piston_travel_m"),
    )


def _run_optuna(ctx: StudyContext, quick: bool, progress, evaluator=None) -> tuple[dict, list]:
    study = ctx.study
    variables, objectives, constraints = optuna_specs(ctx)
    if evaluator is None:
        evaluator = BatchEvaluator(
            ctx.kind, ctx.structure, ctx.params, ctx.controller, ctx.variables
        )
    storage = open_storage(study.study.storage, study.results_dir)
    method = study.optimizer.method
    method = "optuna-tpe" if method == "optuna+ipopt" else method
    started = time.perf_counter()
    try:
        optuna_study = run_optuna(
            evaluator,
            variables,
            objectives,
            constraints,
            storage=storage,
            study_name=study.study.name,
            method=method,
            seed=study.study.seed,
            trials=study.optimizer.trial_budget(quick),
            batch_size=study.optimizer.batch_size,
            progress=progress,
            plan=plan_fingerprint(study),
        )
    except PlanChanged as exc:
        where = study.study.storage or str(study.journal_path)
        raise StudyError(
            study.source,
            "study.name",
            f"{where} holds trials of a different problem ({', '.join(exc.changed)} changed);"
            " remove it, or give the study another name",
        ) from None
    seconds = time.perf_counter() - started
    trials = optuna_study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    feasible = feasible_trials(optuna_study)
    names = [v.name for v in variables]
    status = {
        "method": method,
        "trials_complete": len(complete),
        "trials_feasible": len(feasible),
        "trials_failed": sum(t.state.name == "FAIL" for t in trials),
        "seconds": seconds,
        "storage": study.study.storage or str(study.journal_path),
    }
    if len(objectives) == 1:
        sign = 1.0 if objectives[0].direction == "maximize" else -1.0
        ranked = sorted(feasible, key=lambda t: -sign * t.values[0])
        if not ranked:  # least violated first
            ranked = sorted(complete, key=lambda t: max(t.user_attrs["constraints"]))
        history, best = [], -math.inf
        for t in sorted(complete, key=lambda t: t.number):
            if t in feasible or all(c <= 0 for c in t.user_attrs["constraints"]):
                best = max(best, sign * t.values[0])
            history.append([t.number, sign * best if math.isfinite(best) else None])
        status["history"] = history
        candidates = [[t.params[n] for n in names] for t in ranked]
    else:
        front = [t for t in optuna_study.best_trials if t in feasible] or optuna_study.best_trials
        status["pareto"] = [
            {
                "variables": {n: t.params[n] for n in names},
                "objectives": list(t.values),
                "feasible": t in feasible,
            }
            for t in front
        ]
        status["all_trials"] = [
            {"objectives": list(t.values), "feasible": t in feasible} for t in complete
        ]
        candidates = [[t.params[n] for n in names] for t in front]
    return status, candidates


def ipopt_start_record(variables, start) -> dict:
    """One IPOPT start (an :class:`~.optimize_ipopt.IpoptStart`) as a record entry."""
    return {
        "start": dict(zip(variables, start.start, strict=True)),
        "design": dict(zip(variables, start.design, strict=True)),
        "status": start.status,
        "success": start.success,
        "iterations": start.iterations,
        "seconds": start.seconds,
        "bandwidth_hz": start.bandwidth_hz,
        "reason": start.reason,
    }


SCREEN_SAMPLES = 4096


def screened_starts(ctx: StudyContext, count: int) -> list:
    """The best of a batched Sobol screen of the box: least violated, then best objective.

    The feasible set can be a thin sliver of the box (the thesis's structure under a 1 dB rotor
    peak), which neither a few random IPOPT starts nor a short Optuna run reliably hits; a
    4096-point batched screen costs about a second.
    """
    if count <= 0:
        return []
    _, objectives, constraints = optuna_specs(ctx)
    evaluator = BatchEvaluator(ctx.kind, ctx.structure, ctx.params, ctx.controller, ctx.variables)
    low, high = ctx.study.bounds
    logs = np.array([v.log for v in ctx.study.variables])
    u = qmc.Sobol(len(low), scramble=True, seed=ctx.study.study.seed).random(SCREEN_SAMPLES)
    safe_low, safe_high = np.where(logs, low, 1.0), np.where(logs, high, 1.0)
    log_values = np.exp(np.log(safe_low) + u * (np.log(safe_high) - np.log(safe_low)))
    values = np.where(logs, log_values, low + u * (high - low))
    out = evaluator.evaluate(values)
    violation = np.clip(constraint_matrix(out, constraints), 0.0, None).sum(axis=1)
    sign = 1.0 if objectives[0].direction == "maximize" else -1.0
    objective = np.nan_to_num(sign * out[objectives[0].key], nan=-np.inf)
    order = np.lexsort((-objective, violation))
    return [list(values[i]) for i in order[:count]]


def _run_ipopt(ctx: StudyContext, quick: bool, starts: list, progress) -> tuple[dict, list]:
    """IPOPT from half the given starts (Optuna's best) and the best screened points."""
    problem = ipopt_problem(ctx)
    n_starts = ctx.study.optimizer.start_budget(quick)
    given = starts[: (n_starts + 1) // 2]
    given += screened_starts(ctx, n_starts - len(given))
    result = solve_bandwidth(
        problem,
        starts=given,
        n_random=0,
        seed=ctx.study.study.seed,
        max_iter=ctx.study.optimizer.max_iter,
    )
    status = {
        "method": "ipopt",
        "build_seconds": result.build_seconds,
        "starts": [ipopt_start_record(ctx.variables, s) for s in result.starts],
    }
    ok = sorted(
        (s for s in result.starts if s.evaluation is not None and s.evaluation.stable),
        key=lambda s: -s.bandwidth_hz if math.isfinite(s.bandwidth_hz) else math.inf,
    )
    if progress:
        progress(len(result.starts), len(result.starts), None)
    return status, [list(s.design) for s in ok]


def _pick_best(ctx: StudyContext, candidates: list, source: str, limit: int = 8) -> dict | None:
    records = [ctx.record_design(c, source) for c in candidates[:limit]]
    if not records:
        return None
    return max(records, key=lambda r: _score(ctx, r))


def _score(ctx: StudyContext, record: dict) -> tuple[bool, float]:
    """Feasible first, then the first objective in its direction."""
    if not ctx.study.objectives:
        return (record["feasible"], 0.0)
    objective = ctx.study.objectives[0]
    sign = 1.0 if objective.direction == "maximize" else -1.0
    value = record["objectives"][objective.label]
    return (record["feasible"], sign * value if math.isfinite(value) else -math.inf)


def _strategies_record(ctx: StudyContext, best: dict | None) -> list[dict]:
    rows = []
    output = "x_p" if ctx.kind == "1mass" else "x_R"
    for s, ev in evaluate_strategies(strategies(ctx.kind, ctx.params)):
        feasible, checks = ctx.check(ev)
        physical = [r for r in checks if r["constraint"].startswith(("sine_", "step_"))]
        row = {
            "strategy": s.name,
            "sca": s.sca,
            "f2_f1": s.f2_f1,
            "stable": ev.stable,
            "bandwidth_hz": ev.channels[output].bandwidth_hz if ev.stable else None,
            "upper_bandwidth_hz": ev.channels[output].upper_bandwidth_hz if ev.stable else None,
            "peak_db": ev.channels[output].peak_db if ev.stable else None,
            "peak_hz": ev.channels[output].peak_hz if ev.stable else None,
            "cylinder_bandwidth_hz": ev.channels["x_p"].bandwidth_hz if ev.stable else None,
            "phase_margin_deg": ev.margins.phase_margin_deg if ev.stable else None,
            "within_physical_limits": ev.stable and all(r["satisfied"] for r in physical),
            "meets_all_constraints": feasible,
        }
        if best is not None and best["feasible"] and ev.stable:
            b = best["evaluation"]["channels"][output]
            # a robust design promises its 1 cm bandwidth, not its small-signal one
            bw = best.get("usable_bandwidth_hz", b["bandwidth_hz"])
            no_lower = bw >= row["bandwidth_hz"]
            no_higher = b["peak_db"] <= row["peak_db"]
            strictly = bw > row["bandwidth_hz"] or b["peak_db"] < row["peak_db"]
            row["dominated_by_best"] = bool(no_lower and no_higher and strictly)
        rows.append(row)
    return rows


def _run_robust(ctx: StudyContext, quick: bool, progress) -> tuple[dict, dict, dict]:
    """Worst-case design over the [robust] sample set, and the nominal optimum beside it."""
    from swashlab.design.optimise.robust import (
        RobustEvaluator,
        exchange_ipopt,
        sample_set,
        usable_bandwidth,
        worst_case,
    )

    study = ctx.study
    box = study.robust.box(ctx.params)
    names, samples = sample_set(
        ctx.params,
        box,
        vertices=study.robust.vertices,
        samples=study.robust.samples,
        seed=study.study.seed,
    )
    _, objectives, constraints = optuna_specs(ctx)
    evaluator = BatchEvaluator(
        ctx.kind, ctx.structure, ctx.params, ctx.controller, (*ctx.variables, *names)
    )
    robust = RobustEvaluator(
        evaluator, len(ctx.variables), samples, objectives, constraints, study.robust.usage_at
    )
    status: dict[str, Any] = {}
    status["optuna"], candidates = _run_optuna(ctx, quick, progress, evaluator=robust)
    key = objectives[0].key
    robust_design = list(candidates[0])
    if study.optimizer.method == "optuna+ipopt":
        problem = ipopt_problem(ctx)
        exchange = exchange_ipopt(
            problem,
            robust,
            names,
            robust_design,
            constraints,
            key,
            max_iter=study.optimizer.max_iter,
        )
        status["ipopt_exchange"] = exchange
        polished = exchange["design"]
        if (
            worst_case(robust, polished, key)["value"]
            > worst_case(robust, robust_design, key)["value"]
        ):
            robust_design = polished
        nominal_status, nominal = _run_ipopt(ctx, quick, candidates, None)
        status["ipopt_nominal"] = nominal_status
    else:
        nominal = []
    nominal_best = _pick_best(ctx, nominal, "nominal optimum") if nominal else None
    guaranteed = study.robust.usage_at == "guaranteed"
    best = ctx.record_design(
        robust_design,
        "robust optimum" + (", usage at the guaranteed bandwidth" if guaranteed else ""),
        worst_case(robust, robust_design, key)["value"] if guaranteed else None,
    )

    def summary(design):
        full = robust.per_sample(np.asarray(design, float)[None, :])
        stable = full["stable"][0]
        violation = np.where(stable, 0.0, 1e3)
        for c in constraints:
            violation = np.maximum(violation, np.where(stable, c.violation(full[c.key][0]), 1e3))
        worst = worst_case(robust, design, key)
        violating = int((violation > CONSTRAINT_RTOL).sum())
        return {
            "variables": dict(zip(ctx.variables, map(float, design), strict=True)),
            "nominal_" + key: worst["nominal"],
            # what a 1 cm pilot sine gets at the nominal plant within the usage limits
            "nominal_usable_" + key: usable_bandwidth(robust, design, 0, constraints)
            if key.endswith("bandwidth_hz")
            else worst["nominal"],
            "worst_" + key: worst["value"],
            "worst_sample": dict(zip(names, map(float, samples[worst["sample"]]), strict=True)),
            "all_samples_stable": worst["all_stable"],
            "samples_violating_constraints": violating,
            # the robust objective proper: the worst case with every constraint holding
            "worst_feasible_" + key: worst["value"] if violating == 0 else None,
        }

    robust_record = {
        "ranges": {n: list(v) for n, v in box.items()},
        "samples": int(samples.shape[0]),
        "vertices": study.robust.vertices,
        "usage_at": study.robust.usage_at,
        "robust_design": summary(robust_design),
        "nominal_optimum": summary(list(nominal_best["variables"].values()))
        if nominal_best
        else None,
    }
    if guaranteed:
        best["usable_bandwidth_hz"] = robust_record["robust_design"]["nominal_usable_" + key]
    # a robust design is feasible when every constraint holds on every sample, not at nominal
    best["feasible_at_nominal"] = best["feasible"]
    violating = robust_record["robust_design"]["samples_violating_constraints"]
    best["feasible"] = bool(best["feasible"] and violating == 0)
    if violating:
        best["source"] += f"; violates a constraint on {violating} of {samples.shape[0]} samples"
    if nominal_best:
        r, n = robust_record["robust_design"], robust_record["nominal_optimum"]
        robust_record["worst_case_gain"] = r["worst_" + key] - n["worst_" + key]
        robust_record["cost_at_nominal"] = n["nominal_usable_" + key] - r["nominal_usable_" + key]
    return status, best, robust_record


def run_study(
    study: Study,
    *,
    quick: bool = False,
    progress: Callable[[int, int, Any], None] | None = None,
) -> dict:
    """Run ``study`` (resuming its Optuna storage), write and return its record."""
    ctx = StudyContext(study)
    method = study.optimizer.method
    status: dict[str, Any] = {}
    best = None
    started = time.perf_counter()
    if method == "none":
        best = ctx.record_design(study.initial, "start values") if ctx.variables else None
        if best is None:
            best = ctx.record_design([], "the study's fixed design")
    elif study.robust is not None:
        status, best, robust_record = _run_robust(ctx, quick, progress)
    elif method in ("optuna-tpe", "optuna-nsga2", "optuna+ipopt"):
        status["optuna"], candidates = _run_optuna(ctx, quick, progress)
        best = _pick_best(ctx, candidates, "optuna")
        if method == "optuna+ipopt":
            seeds = candidates if status["optuna"]["trials_feasible"] else []
            status["ipopt"], polished = _run_ipopt(ctx, quick, seeds, None)
            polished_best = _pick_best(ctx, polished, "ipopt polish")
            status["optuna_best"] = best
            if polished_best is not None:
                best = max([best, polished_best], key=lambda r: _score(ctx, r))
    elif method == "ipopt":
        status["ipopt"], candidates = _run_ipopt(ctx, quick, [list(study.initial)], progress)
        best = _pick_best(ctx, candidates, "ipopt")
    record = {
        "provenance": provenance(study, quick),
        "study": study.to_dict(),
        "model": ctx.kind,
        "structure": ctx.structure.key,
        "parameters": ctx.params.as_dict(),
        "controller": ctx.controller.as_dict(),
        "optimizer_status": status,
        "best": best,
    }
    if study.robust is not None:
        record["robust"] = robust_record
    if study.compare.thesis_strategies:
        optimised = best if method != "none" else None
        record["thesis_strategies"] = _strategies_record(ctx, optimised)
    record["seconds"] = time.perf_counter() - started
    write_json_atomic(study.results_dir / RESULT_FILE, record)
    return record


def load_result(results_dir: Path) -> dict:
    path = results_dir / RESULT_FILE
    if not path.exists():
        raise ValueError(f"{path}: no result yet; run `swashlab study run` first")
    return json.loads(path.read_text(encoding="utf-8"))
