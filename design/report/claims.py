"""The thesis's claims (section 4.4.3) checked against a record's thesis-strategy rows.

Every verdict is derived from the numbers (:func:`thesis_claims`); :func:`claims_section`
writes them into the report, with how many strategies each best design dominates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from swashlab.design.report.document import Doc
from swashlab.design.report.reading import (
    KIND_TEXT,
    finite,
    fmt,
    num,
    record_name,
    rotor_output,
    strategy_label,
)

__all__ = ["THESIS_CLAIMS", "claims_section", "dominance", "thesis_claims"]


THESIS_CLAIMS = {
    "peak_from_hz": 2.5,  # thesis 4.4.3: the uncontrolled rotor resonance, "about 2.5 Hz"
    "peak_to_hz": 6.0,  # ... lifted by the f2/f1 strategies to "about 6 Hz"
    "about": 0.10,  # "about" read as within 10 %: a lift to >= 5.4 Hz reproduces the claim
    "range_beyond_hz": 15.0,  # ... and the -3 dB range widened beyond 15 Hz
}
"""What the thesis (section 4.4.3) claims for the f2/f1 strategies, and the tolerance used."""


def _uncontrolled_index(rows: Sequence[dict]) -> int:
    for i, row in enumerate(rows):
        if num(row.get("f2_f1")) == 0.0 and row.get("sca") == "none":
            return i
    return 0


def thesis_claims(rows: Sequence[dict]) -> dict[str, Any]:
    """Check the thesis's section-4.4.3 claims against thesis-strategy rows (rotor output).

    Returns the numbers and a verdict per claim (True = reproduced, False = not reproduced,
    None = can't be checked): ``resonance_lifted`` (a stable strategy's rotor peak at about
    6 Hz or higher), ``lower_peak`` (a stable strategy with a lower rotor peak than the
    uncontrolled FCA) and ``range_beyond_15hz`` (a stable strategy whose −3 dB range reaches
    beyond 15 Hz). The uncontrolled FCA is the row with f2/f1 = 0 and no SCA.
    """
    rows = list(rows)
    if not rows:
        return {
            "strategies": 0,
            "verdicts": dict.fromkeys(("resonance_lifted", "lower_peak", "range_beyond_15hz")),
        }
    base_i = _uncontrolled_index(rows)
    base = rows[base_i]
    others = [r for i, r in enumerate(rows) if i != base_i]
    stable = [r for r in others if r.get("stable") and num(r.get("peak_hz")) is not None]
    unstable = [r for r in rows if not r.get("stable")]

    def pick(key: str, best: Any) -> dict | None:
        values = [r for r in stable if finite(r.get(key)) is not None]
        return best(values, key=lambda r: finite(r[key])) if values else None

    def brief(row: dict | None) -> dict | None:
        if row is None:
            return None
        return {
            "strategy": row["strategy"],
            "sca": row.get("sca"),
            "f2_f1": num(row["f2_f1"]),
            "label": strategy_label(row),
            "peak_hz": num(row.get("peak_hz")),
            "peak_db": num(row.get("peak_db")),
            "bandwidth_hz": num(row.get("bandwidth_hz")),
            "upper_bandwidth_hz": num(row.get("upper_bandwidth_hz")),
            "within_physical_limits": row.get("within_physical_limits"),
        }

    highest, lowest, widest = (
        pick("peak_hz", max),
        pick("peak_db", min),
        pick("upper_bandwidth_hz", max),
    )
    base_ok = bool(base.get("stable")) and num(base.get("peak_db")) is not None
    base_peak = num(base.get("peak_db")) if base_ok else None
    lower = [
        r
        for r in stable
        if base_peak is not None
        and num(r.get("peak_db")) is not None
        and num(r["peak_db"]) < base_peak
    ]
    threshold = THESIS_CLAIMS["peak_to_hz"] * (1.0 - THESIS_CLAIMS["about"])
    peak_from = THESIS_CLAIMS["peak_from_hz"]
    base_hz = num(base.get("peak_hz")) if base_ok else None
    return {
        "thesis": dict(THESIS_CLAIMS),
        "lift_threshold_hz": threshold,
        "strategies": len(rows),
        "stable": len(rows) - len(unstable),
        "stable_strategies": len(stable),
        "uncontrolled": brief(base),
        "uncontrolled_peak_near_thesis": None
        if base_hz is None
        else bool(abs(base_hz - peak_from) <= THESIS_CLAIMS["about"] * peak_from),
        "unstable": [strategy_label(r) for r in unstable],
        "highest_peak": brief(highest),
        "lowest_peak": brief(lowest),
        "lower_peak_than_uncontrolled": [brief(r) for r in lower],
        "largest_range": brief(widest),
        "verdicts": {
            "resonance_lifted": None
            if highest is None
            else bool(num(highest["peak_hz"]) >= threshold),
            "lower_peak": None if base_peak is None or not stable else bool(lower),
            "range_beyond_15hz": None
            if widest is None
            else bool(num(widest["upper_bandwidth_hz"]) > THESIS_CLAIMS["range_beyond_hz"]),
        },
    }


def dominance(record: dict) -> dict[str, Any] | None:
    """How many thesis strategies the record's best design dominates (``dominated_by_best``)."""
    rows = record.get("thesis_strategies") or []
    compared = [r for r in rows if "dominated_by_best" in r]
    if not compared:
        return None
    out = rotor_output(record)
    ch = (record.get("best") or {}).get("evaluation", {}).get("channels", {}).get(out, {})
    stable = [r for r in rows if r.get("stable")]
    within = [r for r in stable if r.get("within_physical_limits")]
    missing = [r for r in stable if "dominated_by_best" not in r]
    return {
        "record": record_name(record),
        "output": out,
        "best_bandwidth_hz": num(ch.get("bandwidth_hz")),
        "best_peak_db": num(ch.get("peak_db")),
        "rows": len(rows),
        "stable_rows": len(stable),
        "unstable_rows": len(rows) - len(stable),
        "dominated": sum(bool(r.get("dominated_by_best")) for r in stable),
        "within_limits_rows": len(within),
        "dominated_within_limits": sum(bool(r.get("dominated_by_best")) for r in within),
        "not_dominated": [strategy_label(r) for r in stable if not r.get("dominated_by_best")],
        "dominates_all": bool(stable)
        and not missing
        and all(r.get("dominated_by_best") for r in stable),
        "dominates_all_within_limits": None
        if not within
        else all(bool(r.get("dominated_by_best")) for r in within),
    }


def _verdict(value: bool | None) -> str:
    return {True: "reproduced", False: "not reproduced", None: "cannot be checked"}[value]


def claims_section(doc: Doc, records: Sequence[dict], reference: dict) -> dict[str, Any]:
    """The claims checked on ``reference``'s strategy rows, and each best design's dominance.

    Returns ``{"claims": ..., "dominance": [...]}`` for ``summary.json``.
    """
    doc.h(2, "What the thesis claims and what this model says")
    t = THESIS_CLAIMS
    doc.p(
        f"The thesis (section 4.4.3) claims that the f2/f1 strategies lift the rotor "
        f"resonance from about {t['peak_from_hz']:g} Hz to about {t['peak_to_hz']:g} Hz with "
        f"a lower peak, and widen the −3 dB range beyond {t['range_beyond_hz']:g} Hz."
    )
    rows = reference.get("thesis_strategies") or []
    if not rows:
        doc.p(
            "No record compares the thesis strategies (`compare.thesis_strategies = true`), "
            "so the claims are not checked here."
        )
        return {"claims": None, "dominance": []}
    c = thesis_claims(rows)
    out = rotor_output(reference)
    base, v = c["uncontrolled"], c["verdicts"]
    doc.p(
        f"This model ({record_name(reference)}: {KIND_TEXT.get(reference['model'], '')}, output "
        f"{out}) has {c['strategies']} strategy rows, {c['stable']} of them stable. "
        f'"About {t["peak_to_hz"]:g} Hz" is read as at least {c["lift_threshold_hz"]:.3g} Hz '
        f"({t['about']:.0%} below). The uncontrolled FCA has its rotor peak of "
        f"{fmt(base['peak_db'])} dB at {fmt(base['peak_hz'])} Hz and a −3 dB range to "
        f"{fmt(base['upper_bandwidth_hz'])} Hz"
        + (
            ""
            if c["uncontrolled_peak_near_thesis"] is None
            else (
                f' (the thesis\'s "about {t["peak_from_hz"]:g} Hz": '
                f"{'matches' if c['uncontrolled_peak_near_thesis'] else 'does not match'})"
            )
        )
        + "."
    )
    items = []
    hi = c["highest_peak"]
    items.append(
        f"**Rotor resonance lifted to about {t['peak_to_hz']:g} Hz: "
        f"{_verdict(v['resonance_lifted'])}.** "
        + (
            f"The highest rotor peak frequency of a stable strategy is {fmt(hi['peak_hz'])} Hz "
            f"({hi['label']}, peak {fmt(hi['peak_db'])} dB), against "
            f"{fmt(base['peak_hz'])} Hz uncontrolled."
            if hi
            else "No stable strategy."
        )
    )
    lower, lo = c["lower_peak_than_uncontrolled"], c["lowest_peak"]
    items.append(
        f"**A lower rotor peak than the uncontrolled FCA: {_verdict(v['lower_peak'])}.** "
        + (
            f"{len(lower)} of the {c['stable_strategies']} stable strategies other than the "
            f"uncontrolled FCA have a rotor peak below its {fmt(base['peak_db'])} dB"
            + (
                f" ({sum(bool(x['within_physical_limits']) for x in lower)} of them within the "
                "physical limits)"
                if lower
                else ""
            )
            + (
                ": "
                + "; ".join(
                    f"{x['label']} ({fmt(x['peak_db'])} dB @ {fmt(x['peak_hz'])} Hz)" for x in lower
                )
                if lower
                else ""
            )
            + (f". The lowest is {fmt(lo['peak_db'])} dB ({lo['label']})." if lo else ".")
            if v["lower_peak"] is not None
            else "The uncontrolled FCA or every strategy is "
            "unstable, so there's nothing to compare."
        )
    )
    wide = c["largest_range"]
    items.append(
        f"**−3 dB range beyond {t['range_beyond_hz']:g} Hz: {_verdict(v['range_beyond_15hz'])}.** "
        + (
            f"The largest rotor −3 dB range of a stable strategy is "
            f"{fmt(wide['upper_bandwidth_hz'])} Hz ({wide['label']}), against "
            f"{fmt(base['upper_bandwidth_hz'])} Hz uncontrolled."
            if wide
            else "No stable strategy."
        )
    )
    unstable = c["unstable"]
    items.append(
        f"**Unstable strategies: {len(unstable)}.** "
        + ("; ".join(unstable) + "." if unstable else "Every strategy is stable.")
    )
    doc.ul(items)
    found = [d for d in (dominance(r) for r in records) if d is not None]
    if not found:
        doc.p(
            "No optimised design was compared with the strategies (`dominated_by_best` is "
            "recorded only for optimised studies), so dominance is not reported."
        )
    texts = []
    for d in found:
        within = d["dominates_all_within_limits"]
        texts.append(
            f"**Best design of {d['record']}** ({d['output']} bandwidth "
            f"{fmt(d['best_bandwidth_hz'])} Hz, peak {fmt(d['best_peak_db'])} dB) dominates "
            f"{d['dominated']} of the {d['stable_rows']} stable strategies (bandwidth at least "
            f"as high and peak at least as low, one of them strictly) and "
            f"{d['dominated_within_limits']} of the {d['within_limits_rows']} within the "
            f"physical limits; {d['unstable_rows']} unstable strategies have no response to "
            f"compare. Dominates every thesis strategy: "
            f"**{'yes' if d['dominates_all'] else 'no'}**; every strategy within the physical "
            f"limits: **{'n/a (none is)' if within is None else ('yes' if within else 'no')}**."
            + (
                f" Not dominated: {'; '.join(d['not_dominated'])}."
                if d["not_dominated"] and d["dominated"]
                else ""
            )
        )
    doc.ul(texts)
    return {"claims": c, "dominance": found}
