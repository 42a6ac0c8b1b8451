"""The report's sections on each record: provenance, model and structure, optimiser status and
the best design (its variables, objectives and constraints, re-evaluated exactly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from swashlab.design.loop.controller import DESIGN_ALIASES, controller_parameter_info
from swashlab.design.optimise.registry import OPTIMISERS
from swashlab.design.report.claims import dominance
from swashlab.design.report.document import Doc
from swashlab.design.report.reading import (
    KIND_TEXT,
    fmt,
    metric_format,
    metric_of,
    metric_unit,
    num,
    record_name,
    record_study,
    yes,
)
from swashlab.models.parameters import parameter_info

__all__ = [
    "AT_BOUND_FRACTION",
    "at_bound",
    "best_section",
    "model_section",
    "optimizer_section",
    "provenance_section",
]

AT_BOUND_FRACTION = 0.01
"""A variable is flagged "at bound" within this fraction of its range (of the log range for a
log-scaled variable): K_ls 0.593 on 0.01 … 0.6 (log) is 0.3 % of the range from its top."""


def at_bound(value: float | None, low: float, high: float, log: bool = False) -> str:
    """``"at lower bound"``, ``"at upper bound"`` or ``""`` (see :data:`AT_BOUND_FRACTION`)."""
    if value is None or not high > low:
        return ""
    if log and low > 0 and value > 0:
        value, low, high = math.log(value), math.log(low), math.log(high)
    tolerance = AT_BOUND_FRACTION * (high - low)
    if value - low <= tolerance:
        return "at lower bound"
    if high - value <= tolerance:
        return "at upper bound"
    return ""


def _method(record: dict) -> str:
    return str(record_study(record).get("optimizer", {}).get("method", "?"))


def _parameter_units() -> dict[str, str]:
    units = {p.name: p.unit for p in parameter_info()}
    units.update({c["name"]: c["unit"] for c in controller_parameter_info()})
    return units


def provenance_section(doc: Doc, records: Sequence[dict]) -> None:
    """Versions, study file and hash, seed, date, budget and run time of each record."""
    doc.h(2, "Provenance")
    names = [record_name(r) for r in records]
    provs = [r.get("provenance") or {} for r in records]
    libraries = sorted({k for p in provs for k in (p.get("versions") or {}) if k != "swashlab"})

    def budget(r: dict) -> str:
        opt, quick = (
            record_study(r).get("optimizer", {}),
            bool((r.get("provenance") or {}).get("quick")),
        )
        spends = getattr(OPTIMISERS.get(opt.get("method", "?")), "budget", ())
        ran = ((r.get("optimizer_status") or {}).get("global_phase") or {}).get("method")
        parts = []
        if ran == "sobol screen":  # what ran instead of the file's search trials
            samples = r["optimizer_status"]["global_phase"].get("samples", "?")
            parts.append(f"Sobol screen of {samples} designs, no search trials")
        elif "trials" in spends:
            trials = opt.get("trials", "?")
            trials = min(opt.get("quick_trials", trials), trials) if quick else trials
            parts.append(f"{trials} trials")
        if "starts" in spends:
            starts = opt.get("starts", "?")
            starts = min(opt.get("quick_starts", starts), starts) if quick else starts
            parts.append(f"{starts} starts")
        label = "quick (--quick)" if quick else "full"
        return f"{label}: {', '.join(parts)}" if parts else label

    rows = [
        ["swashlab version", *[p.get("swashlab_version", "?") for p in provs]],
        ["Python", *[p.get("python", "?") for p in provs]],
        *[[lib, *[(p.get("versions") or {}).get(lib, "–") for p in provs]] for lib in libraries],
        ["study file", *[p.get("study_file", "–") for p in provs]],
        [
            "study file sha256",
            *[p.get("study_file_sha256") or "– (built from a dict)" for p in provs],
        ],
        ["seed", *[str(p.get("seed", "?")) for p in provs]],
        ["date (UTC)", *[p.get("created", "?") for p in provs]],
        ["budget", *[budget(r) for r in records]],
        ["run time [s]", *[fmt(r.get("seconds"), ".1f") for r in records]],
    ]
    doc.table(["", *names], rows)


def model_section(doc: Doc, records: Sequence[dict]) -> None:
    """Model, controller structure, plant overrides and fixed controller values per record."""
    doc.h(2, "Model and structure")
    rows = []
    for r in records:
        s = record_study(r)
        structure = s.get("structure", {})
        blocks = [
            f"SCA {structure.get('sca', 'none')}",
            f"feedback actuator {structure.get('feedback_actuator', 'none')}",
        ]
        blocks += [
            k.replace("_", " ")
            for k in (
                "stability_input",
                "rotor_velocity_feedback",
                "pressure_feedback",
                "prefilter",
            )
            if structure.get(k)
        ]
        overrides = s.get("model", {}).get("parameters") or {}
        fixed = s.get("controller") or {}
        rows.append(
            [
                record_name(r),
                KIND_TEXT.get(r.get("model", ""), str(r.get("model"))),
                r.get("structure", "?"),
                ", ".join(blocks),
                ", ".join(f"{k} = {fmt(v, 'g')}" for k, v in overrides.items())
                or "none (thesis())",
                ", ".join(f"{k} = {fmt(v, 'g')}" for k, v in fixed.items()) or "defaults",
            ]
        )
    doc.table(
        [
            "study",
            "model",
            "structure key",
            "control blocks",
            "plant overrides",
            "fixed controller values",
        ],
        rows,
    )


def optimizer_section(doc: Doc, records: Sequence[dict], history: list[str]) -> None:
    """Optuna and IPOPT status per record; ``history`` names the records in ``history.png``."""
    doc.h(2, "Optimiser status")
    for r in records:
        status = r.get("optimizer_status") or {}
        doc.h(3, f"{record_name(r)}: {_method(r)}")
        if not getattr(OPTIMISERS.get(_method(r)), "searches", True):
            doc.p(
                'No optimisation (`method = "none"`): the design at the variables\' starts '
                "(or the study's fixed design) was evaluated."
            )
        optuna = status.get("optuna")
        if optuna:
            doc.table(
                ["method", "trials complete", "feasible", "failed", "time [s]", "storage"],
                [
                    [
                        optuna.get("method", "?"),
                        optuna.get("trials_complete", "?"),
                        optuna.get("trials_feasible", "?"),
                        optuna.get("trials_failed", "?"),
                        fmt(optuna.get("seconds"), ".1f"),
                        optuna.get("storage", "–"),
                    ]
                ],
            )
            if optuna.get("trials_feasible") == 0:
                doc.p(
                    "**No Optuna trial was feasible**: the least-violating trials were passed "
                    "on, and the reported best is checked exactly below."
                )
            if "pareto" in optuna:
                front = optuna["pareto"]
                feasible = sum(bool(p.get("feasible")) for p in front)
                doc.p(
                    f"Pareto front: {len(front)} designs ({feasible} feasible) from "
                    f"{len(optuna.get('all_trials', []))} complete trials."
                )
        best_before = status.get("optuna_best")
        if best_before:
            objs = ", ".join(f"{k} = {fmt(v)}" for k, v in best_before["objectives"].items())
            doc.p(
                f"Optuna's best before IPOPT polishing: {objs} "
                f"({'feasible' if best_before.get('feasible') else 'infeasible'})."
            )
        ipopt = status.get("ipopt")
        if ipopt:
            starts = ipopt.get("starts", [])
            failed = [s for s in starts if not s.get("success")]
            doc.p(
                f"IPOPT: {len(starts)} starts, {len(failed)} failed; problem built in "
                f"{fmt(ipopt.get('build_seconds'), '.2f')} s."
            )
            doc.table(
                [
                    "start",
                    "status",
                    "success",
                    "iterations",
                    "time [s]",
                    "bandwidth [Hz]",
                    "reason",
                    "reported best",
                ],
                [
                    [
                        i + 1,
                        s.get("status", "?"),
                        yes(s.get("success")),
                        s.get("iterations", "?"),
                        fmt(s.get("seconds"), ".2f"),
                        fmt(s.get("bandwidth_hz")),
                        s.get("reason") or "–",
                        yes(_same_design(s.get("design"), (r.get("best") or {}).get("variables"))),
                    ]
                    for i, s in enumerate(starts)
                ],
            )
    if history:
        doc.image(
            "history.png",
            "Best feasible objective vs trial number (Optuna, single "
            f"objective): {', '.join(history)}.",
        )


def _same_design(a: dict | None, b: dict | None) -> bool:
    """Whether two variable mappings are the same design (to ~1e-9 relative)."""
    if not a or not b or set(a) != set(b):
        return False
    return all(
        math.isclose(num(a[k]) or 0.0, num(b[k]) or 0.0, rel_tol=1e-9, abs_tol=1e-15) for k in a
    )


def _answer(record: dict, best: dict) -> str:
    """The answer in one paragraph: the objective(s), feasibility, the thesis verdict."""
    parts = []
    robust = (record.get("robust") or {}).get("robust_design")
    for label, value in (best.get("objectives") or {}).items():
        unit = metric_unit(label) if num(value) is not None else ""
        text = f"{label} {fmt(value, metric_format(label))} {unit}".rstrip()
        if robust:
            key = next((k[len("nominal_") :] for k in robust if k.startswith("nominal_")), "")
            text = (
                f"{label} worst case {fmt(robust.get('worst_' + key))} {unit} over "
                f"{record['robust']['samples']} plant samples (the design was chosen on this); "
                f"{fmt(value)} {unit} at the nominal plant (small signal), "
                f"{fmt(robust.get('nominal_usable_' + key))} {unit} for a 1 cm sine there"
            )
        parts.append(text)
    verdict = "feasible" if best.get("feasible") else "INFEASIBLE"
    answer = f"**{'; '.join(parts) or 'the design as given'}** — {verdict}"
    failed = [c["constraint"] for c in best.get("constraints") or [] if not c.get("satisfied")]
    answer += f" (fails: {', '.join(failed)})." if failed else " (every constraint holds)."
    d = dominance(record)
    if d is None and record.get("thesis_strategies"):
        answer += (
            " The thesis strategies are listed with the key metrics; dominance is judged only"
            " for a searched design."
        )
    elif d is None:
        answer += " Not compared with the thesis strategies (none in this record)."
    else:
        answer += (
            f" Against the thesis strategies ({d['output']}: bandwidth no lower and peak no"
            f" higher): it dominates {d['dominated']} of {d['stable_rows']} stable strategies"
            + (f" ({d['unstable_rows']} unstable)" if d["unstable_rows"] else "")
            + (
                f"; not dominated: {'; '.join(d['not_dominated'])}."
                if d["not_dominated"]
                else " — all of them."
            )
        )
    return answer


def best_section(doc: Doc, records: Sequence[dict]) -> None:
    """The answer, first in the report: each record's best design, its objective and its
    constraints each against its limit, its verdict against the thesis strategies, and its
    variables with those at a bound flagged."""
    doc.h(2, "Best design")
    units = _parameter_units()
    for r in records:
        best = r.get("best")
        doc.h(3, record_name(r))
        if not best:
            doc.p("No design was reported (nothing to re-evaluate).")
            continue
        doc.p(_answer(r, best))
        doc.p(
            f"Source: {best.get('source', '?')}; re-evaluated exactly, every constraint checked."
            " The evidence (provenance, model, optimiser) follows this section."
        )
        s = record_study(r)
        declared = {DESIGN_ALIASES.get(v["name"], v["name"]): v for v in s.get("variables", [])}
        if best.get("variables"):
            rows, flagged = [], []
            for name, value in best["variables"].items():
                v = declared.get(name, {})
                written = v.get("name", name)
                label = written if written == name else f"{written} ({name})"
                bounds = (
                    (
                        f"{fmt(v['low'], 'g')} … {fmt(v['high'], 'g')}"
                        + (" (log)" if v.get("log") else "")
                    )
                    if v
                    else "–"
                )
                flag = at_bound(num(value), v["low"], v["high"], bool(v.get("log"))) if v else ""
                if flag:
                    flagged.append(f"{label} {fmt(value, '.4g')} ({flag})")
                rows.append(
                    [
                        label,
                        fmt(value, ".5g"),
                        units.get(name, "") or "–",
                        bounds,
                        flag,
                    ]
                )
            doc.table(["variable", "value", "unit", "bounds", "at bound"], rows)
            doc.p(
                (
                    f"**At a bound:** {', '.join(flagged)}: the optimum wants more room there."
                    if flagged
                    else "No variable is at a bound."
                )
                + f" (Within {AT_BOUND_FRACTION:.0%} of the range; of the log range for a log"
                " variable.)"
            )
        else:
            doc.p("No design variables.")
        objectives = {f"{o['metric']}({o['output']})": o for o in s.get("objectives", [])}
        if best.get("objectives") and not r.get("robust"):  # a robust one's: in the answer
            doc.table(
                ["objective", "direction", "value", "unit"],
                [
                    [
                        k,
                        objectives.get(k, {}).get("direction", "?"),
                        fmt(v, metric_format(k)),
                        metric_unit(k) or "–",
                    ]
                    for k, v in best["objectives"].items()
                ],
            )
        written = s.get("constraints", [])
        rows = []
        for i, c in enumerate(best.get("constraints") or []):
            metric = metric_of(c["constraint"])
            unit = metric_unit(metric)
            named = written[i].get("max") if i < len(written) else None
            low, high = num(c.get("min")), num(c.get("max"))
            if metric == "stable":
                limit = "must be stable"
            elif low is not None and high is not None:
                limit = f"{fmt(low)} … {fmt(high)}"
            elif low is not None:
                limit = f"≥ {fmt(low)}"
            else:
                limit = f"≤ {fmt(high)}"
            if isinstance(named, str):
                limit += f" ({named})"
            value = (
                ("yes" if num(c.get("value")) == 1.0 else "no")
                if metric == "stable"
                else fmt(c.get("value"), metric_format(metric))
            )
            rows.append(
                [
                    c["constraint"],
                    value,
                    limit,
                    unit or "–",
                    "yes" if c.get("satisfied") else "**NO**",
                ]
            )
        if rows:
            doc.table(["constraint", "value", "limit", "unit", "satisfied"], rows)
