"""The robustness section: a robust (multi-model) record's design beside the nominal optimum.

Worst cases over the sampled parameter box, constraint violations, and a one-sentence verdict
on what robustness gains in the worst case and costs at the nominal plant.
"""

from __future__ import annotations

from collections.abc import Sequence

from swashlab.design.report.document import Doc
from swashlab.design.report.reading import fmt, record_name, yes

__all__ = ["robust_section"]


def robust_section(doc: Doc, records: Sequence[dict]) -> None:
    """Robust (multi-model) records: the robust design beside the nominal optimum."""
    robust = [r for r in records if r.get("robust")]
    if not robust:
        return
    doc.h(2, "Robustness over the parameter box")
    for r in robust:
        info = r["robust"]
        key = next(
            k[len("worst_") :]
            for k in info["robust_design"]
            if k.startswith("worst_") and not k.startswith("worst_feasible") and k != "worst_sample"
        )
        doc.h(3, record_name(r))
        ranges = ", ".join(
            f"{n} {fmt(lo, '.4g')} … {fmt(hi, '.4g')}" for n, (lo, hi) in info["ranges"].items()
        )
        doc.p(
            f"{info['samples']} plant samples (nominal, "
            f"{'the box vertices, ' if info['vertices'] else ''}Sobol points) over: {ranges}."
        )
        rows = []
        for label, entry in (
            ("robust design", info["robust_design"]),
            ("nominal optimum", info.get("nominal_optimum")),
        ):
            if not entry:
                continue
            rows.append(
                [
                    label,
                    fmt(entry["nominal_" + key]),
                    fmt(entry.get("nominal_usable_" + key)),
                    fmt(entry["worst_" + key]),
                    fmt(entry["worst_feasible_" + key])
                    if entry.get("worst_feasible_" + key) is not None
                    else "none (violates)",
                    str(entry["samples_violating_constraints"]),
                    yes(entry["all_samples_stable"]),
                ]
            )
        doc.table(
            [
                "design",
                f"nominal {key}",
                "nominal, 1 cm within the limits",
                f"worst {key}",
                "worst with every constraint",
                "samples violating",
                "all stable",
            ],
            rows,
        )
        usage_at = info.get("usage_at", "each_sample")
        doc.p(
            "Usage limits (pump share, valve opening, stroke for the 1 cm pilot sine) read "
            + (
                "at the guaranteed (worst-case) bandwidth on every sample."
                if usage_at == "guaranteed"
                else "at each sample's own bandwidth."
            )
            + " 'Nominal, 1 cm within the limits' is the highest frequency up to the nominal"
            " bandwidth at which the 1 cm sine stays within them."
        )
        for label, entry in (
            ("The robust design", info["robust_design"]),
            ("The nominal optimum", info.get("nominal_optimum")),
        ):
            if entry and entry.get("violations_by_constraint"):
                parts = [
                    f"{name} on {n} sample{'s' * (n != 1)}"
                    for name, n in entry["violations_by_constraint"].items()
                ]
                samples = entry.get("violating_samples", [])
                listed = "; ".join(
                    f"{s['sample']}: {', '.join(s['constraints'])}" for s in samples[:20]
                ) + ("; …" if len(samples) > 20 else "")
                doc.p(f"{label} violates {', '.join(parts)} (sample: constraints — {listed}).")
        if info.get("nominal_optimum"):
            doc.p(f"Verdict: {_robust_verdict(info, key)}.")


def _robust_verdict(info: dict, key: str) -> str:
    """One sentence comparing the robust design's worst case with the nominal optimum's."""
    r_, n_ = info["robust_design"], info["nominal_optimum"]
    gain = info.get("worst_case_gain")
    feasible = not r_["samples_violating_constraints"]
    parts = []
    if gain is not None and gain > 0:
        parts.append(
            f"the robust design's worst {key} beats the nominal optimum's by {fmt(gain)} Hz"
        )
    else:
        parts.append(
            f"the robust design's worst {key} is {fmt(gain)} Hz from the nominal optimum's"
            " (not better in the unconstrained worst case)"
        )
    if feasible:
        parts.append("the robust design meets every constraint on every sample")
    else:
        parts.append(
            f"the robust design still violates a constraint on "
            f"{r_['samples_violating_constraints']} samples"
        )
    if n_["samples_violating_constraints"]:
        parts.append(
            f"the nominal optimum violates a constraint on "
            f"{n_['samples_violating_constraints']} of {info['samples']}"
        )
    parts.append(
        f"robustness costs {fmt(info.get('cost_at_nominal'))} Hz of 1 cm bandwidth at the"
        " nominal plant"
    )
    return "; ".join(parts)
