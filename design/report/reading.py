"""Reading study records: their numbers, names and key metrics, and numbers as table text.

Records are plain JSON (``result.json``: non-finite numbers spelled as strings, older records
without newer fields), so every reader here tolerates absent or odd values.
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any

from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.records import to_jsonable
from swashlab.models import plants
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "KIND_TEXT",
    "OUTPUTS",
    "finite",
    "flat_metrics",
    "fmt",
    "metric_format",
    "metric_of",
    "metric_unit",
    "normalise",
    "num",
    "record_name",
    "record_study",
    "rotor_output",
    "strategy_label",
    "yes",
]


OUTPUTS = ("x_p", "x_R")
"""The closed-loop outputs reported: piston and rotor."""


KIND_TEXT = {
    "1mass": "1-mass FCA (piston and lumped load)",
    "2mass": "2-mass (piston, rotor)",
    "3mass": "3-mass (piston, swashplate, blades)",
}
"""Model kind -> its description in the text."""


def num(value: Any) -> float | None:
    """A record number as a float (the JSON strings "inf"/"nan" included); None when absent."""
    if value is None or isinstance(value, bool):
        return None if value is None else float(value)
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def finite(value: Any) -> float | None:
    """:func:`num`, but None for inf and nan too."""
    x = num(value)
    return x if x is not None and math.isfinite(x) else None


def fmt(value: Any, spec: str = ".4g", scale: float = 1.0) -> str:
    """A record value (times ``scale``) as table text: "–" absent, "n/a" nan, "∞" infinite."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    x = num(value)
    if x is None:
        return "–"
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return format(x * scale, spec)


def yes(value: Any) -> str:
    """A flag as "yes"/"no", "–" when absent."""
    return "–" if value is None else ("yes" if value else "no")


def normalise(record: dict) -> dict:
    """A plain-JSON deep copy (numpy values and non-finite floats as in ``result.json``)."""
    return json.loads(json.dumps(to_jsonable(copy.deepcopy(record))))


def record_name(record: dict) -> str:
    """The study name of a record (from its provenance, else its study file)."""
    prov = record.get("provenance") or {}
    return str(prov.get("study_name") or record.get("study", {}).get("study", {}).get("name", "?"))


def record_study(record: dict) -> dict:
    """The study file a record was run from, as a dict ({} when absent)."""
    return record.get("study") or {}


def metric_unit(label: str) -> str:
    """The unit of a metric or of a label such as ``bandwidth_hz(x_R)`` (the registry's); ""
    when unknown or dimensionless."""
    info = REGISTRY.get(metric_of(label))
    return "" if info is None or info.unit == "-" else info.unit


def metric_format(label: str) -> str:
    """The format spec a metric's (or a label's, as :func:`metric_unit`) values are printed with
    (the registry's; ``.4g`` if unknown)."""
    info = REGISTRY.get(metric_of(label))
    return ".4g" if info is None else info.format


def metric_of(label: str) -> str:
    """The metric of an objective or constraint label such as ``bandwidth_hz(x_R)``."""
    return label.split("(", 1)[0]


def rotor_output(record: dict) -> str:
    """The output the thesis's claims are about: x_R, or x_p for the 1-mass model."""
    return plants.rotor_output(record.get("model"))


def flat_metrics(ev: dict | None) -> dict[str, float | bool | None]:
    """The key metrics of an evaluation dict (``Evaluation.to_dict``) as one flat mapping."""
    out: dict[str, float | bool | None] = {"stable": bool(ev and ev.get("stable"))}
    ev = ev or {}
    channels = ev.get("channels") or {}
    for o in OUTPUTS:
        ch = channels.get(o) or {}
        for key in (
            "bandwidth_hz",
            "upper_bandwidth_hz",
            "peak_db",
            "peak_hz",
            "phase_deg",
            "phase_frequency_hz",
            "rise_time_s",
            "settling_time_s",
            "overshoot_pct",
        ):
            out[f"{o}.{key}"] = num(ch.get(key))
    margins = ev.get("margins") or {}
    out["phase_margin_deg"] = num(margins.get("phase_margin_deg"))
    out["gain_margin_db"] = num(margins.get("gain_margin_db"))
    for test in ("sine", "step"):
        usage = ev.get(f"{test}_usage") or {}
        peaks = usage.get("peaks") or {}
        flow = num(peaks.get("Q_L"))
        out[f"{test}.frequency_hz"] = num(usage.get("frequency_hz"))
        out[f"{test}.spool_opening_m"] = num(peaks.get("x_v"))
        out[f"{test}.flow_l_per_min"] = None if flow is None else flow * M3_PER_S_TO_L_PER_MIN
        out[f"{test}.piston_travel_m"] = num(peaks.get("x_p"))
        out[f"{test}.sca_travel_m"] = num(peaks.get("x_SCA"))
    return out


def strategy_label(row: dict) -> str:
    """A thesis-strategy row as text: name, f2/f1 ratio and SCA."""
    return f"{row['strategy']}, f2/f1 = {fmt(row.get('f2_f1'), 'g')}, SCA {row.get('sca')}"
