"""Running a study: optimise, re-evaluate the best designs exactly, and write the lab record.

``run_study`` poses the study as an optimiser's :class:`~swashlab.design.optimise.base.Problem`
and runs the back end its ``optimizer.method`` names in
:data:`~swashlab.design.optimise.registry.OPTIMISERS` (``none`` evaluates the start values).

Every reported design is re-evaluated with the one-at-a-time exact path and checked against
every constraint. The record (``result.json``) carries its provenance: swashlab and library
versions, the study file's sha256, the seed, the date, the parameters, the optimiser's status.
It is written atomically (temporary file, then rename).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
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

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, Evaluation, evaluate, evaluate_strategies
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.forking import Pending, fork_map, start
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.strategies import strategies
from swashlab.design.optimise.base import (
    Budget,
    ConstraintSpec,
    ObjectiveSpec,
    OptimiserResult,
    Problem,
    Progress,
    Store,
    VariableSpec,
)
from swashlab.design.optimise.ipopt import BandwidthProblem
from swashlab.design.optimise.ipopt import start_record as ipopt_start_record
from swashlab.design.optimise.registry import OPTIMISERS, Entry, optimiser
from swashlab.design.progress import as_progress, events_only
from swashlab.design.records import write_json_atomic
from swashlab.design.study.schema import Study, resolve_limit
from swashlab.models import PlantParameters
from swashlab.models.errors import BadInput, FileError, FilePlanChanged, MissingFile
from swashlab.models.plants import rotor_output

__all__ = [
    "CONSTRAINT_RTOL",
    "RESULT_FILE",
    "StudyContext",
    "batch_key",
    "design_dict",
    "design_from_dict",
    "exact_metric",
    "ipopt_problem",
    "ipopt_start_record",
    "load_result",
    "open_store",
    "optuna_specs",
    "plan_fingerprint",
    "provenance",
    "run_study",
    "screened_starts",
    "study_problem",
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


def batch_key(metric: str, output: str | None) -> str | None:
    """The :class:`BatchEvaluator` array of a study metric, or None if only exact."""
    return REGISTRY.batch_key(metric, output)


def exact_metric(ev: Evaluation, metric: str, output: str | None) -> float:
    """A study metric from the exact evaluation (nan when the design is unstable)."""
    return REGISTRY.exact_value(ev, metric, output)


def design_dict(design: Design) -> dict:
    """Everything needed to rebuild ``design`` (see :func:`design_from_dict`)."""
    return {
        "kind": design.kind,
        "structure": dataclasses.asdict(design.structure),
        "parameters": design.params.as_dict(),
        "controller": design.controller.as_dict(),
    }


def design_from_dict(data: dict) -> Design:
    """The :class:`Design` a record stores (the inverse of :func:`design_dict`)."""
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
        """The design at the variables' ``values`` (in :attr:`variables` order)."""
        mapping = dict(zip(self.variables, map(float, values), strict=True))
        return Design(
            self.kind,
            self.study.plant_parameters(mapping),
            self.structure,
            self.study.controller_parameters(mapping),
        )

    def check(self, ev: Evaluation) -> tuple[bool, list[dict]]:
        """Whether ``ev`` meets every constraint, and one row per constraint for the record."""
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
            raise BadInput(f"objectives: {o.label} is not available to the batched search")
        objectives.append(ObjectiveSpec(key, o.direction))
    constraints = []
    for c, low, high in ctx.constraints:
        if c.metric == "stable":
            continue  # always the first column of the constraint matrix
        key = batch_key(c.metric, c.output)
        if key is None:
            raise BadInput(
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
        raise BadInput("objectives: the IPOPT formulation maximises bandwidth_hz")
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


def study_problem(
    ctx: StudyContext,
    evaluator=None,
    *,
    smooth: bool = False,
    sample_names: tuple[str, ...] = (),
) -> Problem:
    """The study as an optimiser's problem, evaluated by ``evaluator`` (default: the batched
    evaluator of the nominal plant); ``smooth`` adds IPOPT's form (:func:`ipopt_problem`)."""
    variables, objectives, constraints = optuna_specs(ctx)
    if evaluator is None:  # the optimisers read the objective and constraint keys alone
        needs = [*(o.key for o in objectives), *(c.key for c in constraints)]
        evaluator = BatchEvaluator(
            ctx.kind,
            ctx.structure,
            ctx.params,
            ctx.controller,
            ctx.variables,
            load=_load(ctx),
            needs=needs,
        )
    return Problem(
        tuple(variables),
        tuple(objectives),
        tuple(constraints),
        evaluator,
        smooth=ipopt_problem(ctx) if smooth else None,
        sample_names=tuple(sample_names),
    )


def _load(ctx: StudyContext) -> bool:
    """Whether the study names a load metric (the batched evaluator then computes them)."""
    named = [o.metric for o in ctx.study.objectives] + [c.metric for c, _, _ in ctx.constraints]
    return any(REGISTRY[m].source == "load" for m in named)


def _budget(study: Study, quick: bool) -> Budget:
    o = study.optimizer
    return Budget(
        o.trial_budget(quick), o.batch_size, o.start_budget(quick), o.max_iter, quick=quick
    )


def _optimise(
    ctx: StudyContext,
    entry: Entry,
    problem: Problem,
    quick: bool,
    progress: Progress | None,
    shared=None,
) -> OptimiserResult:
    """Run the registered back end, in the study's Optuna storage when it keeps one.

    ``shared`` (a :class:`~swashlab.design.optimise.tasks.Shared`: one of several workers): the
    back end with its polish shared (:func:`~swashlab.design.optimise.tasks.shared_optimiser`)
    on the worker's store, and the record claim taken before the exact re-check (its lease is
    the caller's to release, after the record)."""
    from swashlab.design.optimise.search import PlanChanged  # here: Optuna, not for a report

    study = ctx.study
    store = lease = None
    if shared is not None:
        from swashlab.design.optimise.tasks import digest, shared_optimiser

        store, back_end = shared.store, shared_optimiser(entry.name, shared)
    else:
        if entry.resumable:
            store, lease = open_store(study)
        back_end = optimiser(entry.name)
    where = store.where if store else ""
    try:
        result = back_end.run(
            problem, _budget(study, quick), seed=study.study.seed, store=store, progress=progress
        )
        if shared is not None:  # a search without a shared polish: claimed here
            shared.claim_record(digest("record", store.plan, result.candidates))
        return result
    except PlanChanged as exc:
        raise FilePlanChanged(
            study.source,
            "study.name",
            f"{where} holds trials of a different problem ({', '.join(exc.changed)} changed);"
            " remove it, or give the study another name",
        ) from None
    finally:
        if lease is not None:
            lease.release()


def open_store(study: Study, slot: int = 0) -> tuple[Store, Any]:
    """The study's Optuna storage as a :class:`Store`, with this worker's lease on ``slot`` (or
    the first free slot after it); a storage URL that cannot be used is one line naming the
    study file and ``study.storage``, before anything is written."""
    from swashlab.design.optimise.storage import Lease, StorageError, StorageSpec, open_storage

    spec = StorageSpec(study.study.storage, study.journal_path)
    try:
        storage = open_storage(spec)
        lease = Lease(spec, study.study.name, slot)
    except StorageError as exc:
        raise FileError(study.source, "study.storage", exc.problem) from None
    return Store(storage, study.study.name, plan_fingerprint(study), spec.where, lease), lease


def screened_starts(ctx: StudyContext, count: int) -> list:
    """The best ``count`` points of a batched Sobol screen of the study's box, least violated
    first (:func:`~swashlab.design.optimise.search.screen`)."""
    from swashlab.design.optimise.search import screen

    if count <= 0:
        return []
    return screen(study_problem(ctx), count, ctx.study.study.seed)


def _pick_best(
    ctx: StudyContext, candidates: list, source: str, limit: int = 8, keep: list | None = None
) -> dict | None:
    # independent exact evaluations: in forked children beside this process (same records)
    records = fork_map(functools.partial(ctx.record_design, source=source), candidates[:limit])
    if keep is not None:
        keep.extend(records)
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


def _strategy_evaluations(ctx: StudyContext) -> list[Evaluation]:
    """The exact evaluation of each thesis strategy of the study's plant, in table order."""
    return [ev for _, ev in evaluate_strategies(strategies(ctx.kind, ctx.params))]


def _strategies_record(
    ctx: StudyContext, best: dict | None, evaluations: Pending | None = None
) -> list[dict]:
    """One row per thesis strategy; ``evaluations``: :func:`_strategy_evaluations` started in
    a forked child when the run began (None: evaluated here)."""
    rows = []
    output = rotor_output(ctx.kind)
    items = strategies(ctx.kind, ctx.params)
    evs = None
    if evaluations is not None:
        try:
            evs = evaluations.result()
        except Exception:  # the child failed: evaluate here, where an error is the real one
            evs = None
    if evs is None:
        evs = _strategy_evaluations(ctx)
    for s, ev in zip(items, evs, strict=True):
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
            "evaluation": ev.to_dict(),  # the report reads it instead of re-evaluating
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


def _run_robust(
    ctx: StudyContext, entry: Entry, quick: bool, progress, shared=None
) -> tuple[dict, dict, dict]:
    """Worst-case design over the [robust] sample set, and (with a gradient back end) the
    nominal IPOPT optimum beside it."""
    from swashlab.design.optimise.robust import (
        RobustEvaluator,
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
        ctx.kind,
        ctx.structure,
        ctx.params,
        ctx.controller,
        (*ctx.variables, *names),
        load=_load(ctx),
    )
    robust = RobustEvaluator(
        evaluator, len(ctx.variables), samples, objectives, constraints, study.robust.usage_at
    )
    problem = study_problem(ctx, robust, smooth=entry.gradient, sample_names=tuple(names))
    events = events_only(progress)
    events.note(
        f"robust: the worst case over {samples.shape[0]} plant samples (nominal"
        + (", the box's vertices" if study.robust.vertices else "")
        + f", {study.robust.samples} Sobol points)"
    )
    result = _optimise(ctx, entry, problem, quick, progress, shared)
    status: dict[str, Any] = dict(result.record)
    key = objectives[0].key
    robust_design = list(result.candidates[-1].designs[0])  # the back end's pick
    nominal: tuple = ()
    if entry.gradient:
        searched = result.candidates[0].designs
        events.note("robust: the nominal optimum beside it (IPOPT on the nominal plant)")
        nominal_run = optimiser("ipopt").run(
            study_problem(ctx, smooth=True).with_starts(searched),
            _budget(study, quick),
            seed=study.study.seed,
            progress=events,
        )
        status["ipopt_nominal"] = nominal_run.record["ipopt"]
        nominal = nominal_run.candidates[0].designs
    events.note("robust: re-evaluating the designs exactly, and on every sample")
    nominal_best = _pick_best(ctx, nominal, "nominal optimum") if nominal else None
    guaranteed = study.robust.usage_at == "guaranteed"
    best = ctx.record_design(
        robust_design,
        "robust optimum" + (", usage at the guaranteed bandwidth" if guaranteed else ""),
        worst_case(robust, robust_design, key)["value"] if guaranteed else None,
    )

    labels = [c.label for c, _, _ in ctx.constraints if c.metric != "stable"]

    def summary(design):
        full = robust.per_sample(np.asarray(design, float)[None, :])
        stable = full["stable"][0]
        violation = np.where(stable, 0.0, 1e3)
        broken = {"stable": ~stable}  # which constraint each sample violates (issue 14)
        for label, c in zip(labels, constraints, strict=True):
            v = c.violation(full[c.key][0])
            violation = np.maximum(violation, np.where(stable, v, 1e3))
            broken[label] = stable & (v > CONSTRAINT_RTOL)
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
            "violations_by_constraint": {
                label: int(mask.sum()) for label, mask in broken.items() if mask.any()
            },
            "violating_samples": [
                {"sample": i, "constraints": [label for label, m in broken.items() if m[i]]}
                for i in np.flatnonzero(violation > CONSTRAINT_RTOL).tolist()
            ],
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
    progress: Progress | Callable[[int, int, Any], None] | None = None,
    accept: Callable[..., dict] | None = None,
    shared=None,
) -> dict:
    """Run ``study`` (resuming its Optuna storage), write and return its record.

    ``shared`` (a :class:`~swashlab.design.optimise.tasks.Shared`): this process is one of the
    study's workers (:mod:`swashlab.design.study.workers`): the polish is shared, and only the
    holder of the record claim re-checks and writes the record; the others raise
    :class:`~swashlab.design.optimise.tasks.RecordWritten`.

    ``accept`` checks a candidate of a study with ``[acceptance]`` on the nonlinear rig
    (:func:`swashlab.design.verify.nonlinear.accept_design`, which ``swashlab study run``
    passes; it lives in a layer above this one); without it the record says the acceptance
    was not evaluated.

    ``progress`` (:mod:`swashlab.design.progress`; None: silent) hears every phase: the search's
    batches, IPOPT's starts and iterations, the exchange rounds, the exact checks."""
    progress = as_progress(progress)
    ctx = StudyContext(study)
    entry = OPTIMISERS[study.optimizer.method]
    status: dict[str, Any] = {}
    started = time.perf_counter()
    # the thesis strategies do not depend on the optimum: evaluated on the other core meanwhile
    # (not by a shared run's workers: only the one holding the record claim writes the record)
    pending = None
    if study.compare.thesis_strategies and shared is None:
        pending = start(_strategy_evaluations, ctx)
    try:
        return _run_study(
            study, ctx, entry, status, started, quick, progress, accept, shared, pending
        )
    finally:
        if pending is not None:
            pending.cancel()


def _run_study(
    study: Study,
    ctx: StudyContext,
    entry: Entry,
    status: dict[str, Any],
    started: float,
    quick: bool,
    progress: Progress,
    accept: Callable[..., dict] | None,
    shared,
    pending: Pending | None,
) -> dict:
    """The body of :func:`run_study`; ``pending``: the thesis strategies' evaluations."""
    events = events_only(progress)
    if entry.searches and study.robust is not None:
        status, best, robust_record = _run_robust(ctx, entry, quick, progress, shared)
    else:
        if entry.searches:
            problem = study_problem(ctx, smooth=entry.gradient)
        else:  # the start values as given: no batched metrics needed
            variables = [VariableSpec(v.parameter, v.low, v.high, v.log) for v in study.variables]
            problem = Problem(tuple(variables), (), (), None)
        result = _optimise(
            ctx, entry, problem.with_starts([study.initial]), quick, progress, shared
        )
        status.update(result.record)
        events.note("re-evaluating the best candidates exactly")
        records: list[dict] = []
        picks = [_pick_best(ctx, c.designs, c.source, keep=records) for c in result.candidates]
        if len(picks) > 1:
            status[f"{result.candidates[0].source}_best"] = picks[0]  # beside the polished
        found = [p for p in picks if p is not None]
        best = max(found, key=lambda r: _score(ctx, r)) if found else None
        if study.acceptance is not None:
            events.note("checking the best candidates on the nonlinear rig ([acceptance])")
            best, acceptance_record = _accept(ctx, records, best, accept)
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
    if study.acceptance is not None:
        record["acceptance"] = acceptance_record
    if study.compare.thesis_strategies:
        events.note("evaluating the thesis strategies beside it")
        optimised = best if entry.searches else None
        record["thesis_strategies"] = _strategies_record(ctx, optimised, pending)
    record["seconds"] = time.perf_counter() - started
    write_json_atomic(study.results_dir / RESULT_FILE, record)
    if shared is not None:
        shared.written(str(study.results_dir / RESULT_FILE))
    return record


def _accept(
    ctx: StudyContext, records: list[dict], best: dict | None, accept: Callable[..., dict] | None
) -> tuple[dict | None, dict]:
    """The best linear candidate that passes ``[acceptance]`` on the nonlinear rig.

    Feasible candidates are tried best first (distinct designs, at most ``candidates``) until
    one passes; each tried one is recorded with every criterion's value and why it passed or
    failed. When none passes, the linear best stays the best but is no longer feasible.
    """
    spec = ctx.study.acceptance
    criteria = spec.model_dump(exclude_none=True)
    if accept is None:
        return best, {"criteria": criteria, "evaluated": False, "candidates": []}
    ranked, seen = [], set()
    for r in sorted(records, key=lambda r: _score(ctx, r), reverse=True):
        key = tuple(r["variables"].values())
        if r["feasible"] and key not in seen:
            seen.add(key)
            ranked.append(r)
    rows, chosen = [], None
    supply = spec.collective_supply_pressure_min_mpa
    for r in ranked[: spec.candidates]:
        result = accept(
            design_from_dict(r["design"]),
            amplitude_m=spec.amplitude_m,
            bandwidth_ratio_min=spec.bandwidth_ratio_min,
            supply_pressure_min_pa=None if supply is None else supply * 1e6,
        )
        rejected = [c["why"] for c in result["checks"] if not c["passed"]]
        rows.append(
            {
                "source": r["source"],
                "variables": r["variables"],
                "objectives": r["objectives"],
                "accepted": bool(result["passed"]),
                "rejected_because": rejected,
                "checks": result["checks"],
            }
        )
        if result["passed"]:
            chosen = r
            break
    out = {"criteria": criteria, "evaluated": True, "candidates": rows}
    out["accepted"] = len(rows) - 1 if chosen is not None else None
    if chosen is not None:
        chosen = {**chosen, "acceptance": rows[-1]}
        if len(rows) > 1:
            chosen["source"] += f"; best of {len(rows)} candidates to pass [acceptance]"
        return chosen, out
    if best is not None and ranked:
        best = {**best, "feasible_linear": best["feasible"], "feasible": False}
        best["source"] += "; no candidate passes [acceptance]"
    return best, out


def load_result(results_dir: Path) -> dict:
    """The ``result.json`` of a results folder; missing or malformed is the user's error."""
    path = results_dir / RESULT_FILE
    if not path.exists():
        raise MissingFile(str(path), "", "no result yet; run `swashlab study run` first")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FileError(str(path), "", f"not JSON ({exc.msg}, line {exc.lineno})") from None
