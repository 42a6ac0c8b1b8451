"""The identification's outputs: the parameter datasheet, the JSON record with provenance.

The datasheet (``parameters.toml``) lists every plant value with unit and source; the
identified ones carry their 95 % interval and "identified from <data file> (sha256 …)". The
additions outside the plant (a delay, a PIA lag) go to its ``[additions]`` tables. The record
(``record.json``) holds every candidate's fit, the selection, the residual and validation
tables and the provenance (file hashes, versions).
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.run import (
    Candidate,
    Identification,
    LogCandidate,
    LogIdentification,
)
from swashlab.design.identify.time_domain import PADE_ORDER
from swashlab.design.records import write_json_atomic, write_text_atomic
from swashlab.models.parameter_files import (
    ParameterEntry,
    render_parameter_file,
    write_parameter_file,
)
from swashlab.models.parameters import PlantParameters

__all__ = [
    "datasheet_text",
    "log_record_data",
    "record_data",
    "write_log_outputs",
    "write_outputs",
]


def _source(outcome: Identification) -> str:
    data = outcome.fit_data
    return f"identified from {Path(data.path).name} (sha256 {data.sha256})"


def datasheet_text(outcome: Identification) -> str:
    """The TOML datasheet of the selected fit."""
    fit = outcome.best.fit
    structure = fit.structure
    source = _source(outcome)
    plant_names = set(PlantParameters.names())
    params = structure.plant(fit.theta)
    entries: dict[str, ParameterEntry] = {}
    additions: dict[str, ParameterEntry] = {}
    for p in structure.free:
        entry = ParameterEntry(fit.values[p.name], p.unit, source, fit.intervals[p.name])
        (entries if p.name in plant_names else additions)[p.name] = entry
    meta = {
        "source": source,
        "identification": f"{outcome.spec_path.name} (sha256 {outcome.spec_sha256})",
        "model": f"{structure.kind} linear, additions: {structure.label}",
        "in_loop_addition": str(structure.in_loop).lower(),
    }
    return render_parameter_file(params, entries, additions, meta)


def _fit_statistics(f: Any) -> dict[str, Any]:
    """A fit's weighted residual sum, counts, information criteria and Jacobian condition (the
    record entries shared by response and time-domain candidates, in record order)."""
    return {
        "rss_weighted": f.rss,
        "n": f.n,
        "k": f.k,
        "aic": f.aic,
        "bic": f.bic,
        "jacobian_condition": f.condition,
    }


def _candidate_data(c: Candidate) -> dict[str, Any]:
    f = c.fit
    return {
        "structure": f.structure.label,
        "in_loop": f.structure.in_loop,
        "placements": {a: ADDITIONS[a].placement for a in f.structure.additions},
        "free": list(f.structure.names),
        "values": f.values,
        "intervals_95": {k: list(v) for k, v in f.intervals.items()},
        "correlation": f.correlation,
        **_fit_statistics(f),
        "jacobian_rank": f.rank,
        "ipopt_status": f.status,
        "starts": f.starts,
        "starts_at_best": f.starts_at_best,
        "start_statuses": list(f.start_statuses),
        "fit_error_db": c.fit_error[0],
        "fit_error_deg": c.fit_error[1],
        "validation_error_db": None if c.validation_error is None else c.validation_error[0],
        "validation_error_deg": None if c.validation_error is None else c.validation_error[1],
        "validation_rss_weighted": c.validation_rss,
    }


def record_data(outcome: Identification) -> dict[str, Any]:
    """The JSON record: provenance, every candidate, the selection, proposed tests."""
    spec = outcome.spec
    val = outcome.validation_data
    return {
        "kind": "swashlab identification",
        "name": spec.identify.name,
        "provenance": {
            "identification_file": str(outcome.spec_path),
            "identification_sha256": outcome.spec_sha256,
            "fit_data": outcome.fit_data.path,
            "fit_data_sha256": outcome.fit_data.sha256,
            "validation_data": None if val is None else val.path,
            "validation_data_sha256": None if val is None else val.sha256,
            "casadi": ca.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "selection_rule": spec.identify.selection,
        "selected": outcome.best.fit.structure.label,
        "fit_tests": list(outcome.fit_data.names),
        "validation_tests": [] if val is None else list(val.names),
        "default_fit_error": {
            "db": outcome.default_error_fit[0],
            "deg": outcome.default_error_fit[1],
        },
        "default_validation_error": None
        if outcome.default_error_validation is None
        else {
            "db": outcome.default_error_validation[0],
            "deg": outcome.default_error_validation[1],
        },
        "candidates": [_candidate_data(c) for c in outcome.candidates],
        "next_tests": [
            {
                "kind": t.kind,
                "frequency_hz": t.frequency_hz,
                "amplitude_m": t.amplitude_m,
                "log_det_gain": t.log_det_gain,
                "intervals_95_after": {k: list(v) for k, v in t.intervals.items()},
            }
            for t in outcome.proposals
        ],
    }


def write_outputs(outcome: Identification, folder: Path) -> dict[str, Path]:
    """Write the datasheet, the record and the report into ``folder``; their paths."""
    from swashlab.design.identify.report import report_text, write_bode_figure

    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "parameters": folder / "parameters.toml",
        "record": folder / "record.json",
        "report": folder / "report.md",
        "figure": folder / "bode.png",
    }
    write_parameter_file(paths["parameters"], datasheet_text(outcome))
    write_json_atomic(paths["record"], record_data(outcome))
    write_bode_figure(outcome, paths["figure"])
    write_text_atomic(paths["report"], report_text(outcome, paths["figure"].name))
    return paths


def _log_candidate_data(c: LogCandidate) -> dict[str, Any]:
    f = c.fit
    return {
        "structure": c.label,
        "in_loop": any(ADDITIONS[a].in_loop for a in c.additions),
        "values": f.values,
        "intervals_95": {k: list(v) for k, v in f.intervals.items()},
        **_fit_statistics(f),
        "ipopt_status": f.status,
        "start_statuses": list(f.start_statuses),
        "starts_at_best": f.starts_at_best,
        "validation_rms_m": c.validation_rms_m,
        "validation_rss_weighted": c.validation_rss,
    }


def log_record_data(outcome: LogIdentification) -> dict[str, Any]:
    """The record of a time-domain fit (what ``record.json`` holds and ``identify --json``
    prints): provenance, the selected fit and every candidate structure."""
    fit, log = outcome.fit, outcome.log
    label = "+".join(outcome.problem.additions) or "none"
    return {
        "kind": "swashlab identification (time domain)",
        "name": outcome.spec.identify.name,
        "provenance": {
            "identification_file": str(outcome.spec_path),
            "identification_sha256": outcome.spec_sha256,
            "log": log.path,
            "log_sha256": log.sha256,
            "casadi": ca.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "method": (
            f"multiple shooting, RK4 at the log's step, {outcome.problem.interval} samples per "
            "interval, IPOPT with a Gauss-Newton Hessian"
        ),
        "samples_used": outcome.samples_used,
        "values": fit.values,
        "intervals_95": {k: list(v) for k, v in fit.intervals.items()},
        "rss_weighted": fit.rss,
        "n": fit.n,
        "k": fit.k,
        "jacobian_condition": fit.condition,
        "ipopt_status": fit.status,
        "ipopt_iterations": fit.iterations,
        "rms_error_default_m": outcome.default_rms_m,
        "rms_error_identified_m": outcome.identified_rms_m,
        "selected": label,
        "selection_rule": outcome.spec.identify.selection,
        "validation_log": None if outcome.validation_log is None else outcome.validation_log.path,
        "validation_log_sha256": (
            None if outcome.validation_log is None else outcome.validation_log.sha256
        ),
        "pade_order": PADE_ORDER,
        "candidates": [_log_candidate_data(c) for c in outcome.candidates],
    }


def write_log_outputs(outcome: LogIdentification, folder: Path) -> dict[str, Path]:
    """The datasheet, record and a short report of a time-domain fit."""
    fit, log = outcome.fit, outcome.log
    source = f"identified from {Path(log.path).name} (sha256 {log.sha256})"
    units = {f.name: f.unit for f in outcome.problem.free}
    plant_names = set(PlantParameters.names())
    entries: dict[str, ParameterEntry] = {}
    additions: dict[str, ParameterEntry] = {}
    for name, value in fit.values.items():
        entry = ParameterEntry(value, units[name], source, fit.intervals[name])
        (entries if name in plant_names else additions)[name] = entry
    label = "+".join(outcome.problem.additions) or "none"
    in_loop = any(ADDITIONS[a].in_loop for a in outcome.problem.additions)
    meta = {
        "source": source,
        "identification": f"{outcome.spec_path.name} (sha256 {outcome.spec_sha256})",
        "model": f"{outcome.problem.kind} {outcome.problem.hydraulics}, time domain, "
        f"additions: {label}",
        "in_loop_addition": str(in_loop).lower(),
    }
    params = outcome.base.replace(**{k: v for k, v in fit.values.items() if k in plant_names})
    record = log_record_data(outcome)
    rows = "\n".join(
        f"| {n} | {v:.6g} | {units[n]} | [{fit.intervals[n][0]:.6g}, {fit.intervals[n][1]:.6g}] |"
        for n, v in fit.values.items()
    )
    cand = "\n".join(
        f"| {c.label}{' (selected)' if i == outcome.selected else ''} | {c.fit.k} | "
        f"{c.fit.aic:.1f} | {c.fit.bic:.1f} | "
        f"{'—' if c.validation_rms_m is None else f'{1e6 * c.validation_rms_m:.2f}'} | "
        f"{', '.join(c.fit.start_statuses)} |"
        for i, c in enumerate(outcome.candidates)
    )
    report = (
        f"# Identification `{outcome.spec.identify.name}` (time domain)\n\n"
        f"{record['method']}; {outcome.samples_used} samples of {Path(log.path).name}.\n"
        f"IPOPT: {fit.status} in {fit.iterations} iterations. RMS x_p error: default "
        f"{1e6 * outcome.default_rms_m:.1f} µm, identified {1e6 * outcome.identified_rms_m:.1f} µm."
        f"\n\n| parameter | value | unit | 95 % interval |\n| --- | --- | --- | --- |\n{rows}\n"
        f"\nCandidates (delay as a [{PADE_ORDER}/{PADE_ORDER}] Padé approximant; selection "
        f"by {outcome.spec.identify.selection}):\n\n"
        "| structure | k | AIC | BIC | validation RMS [µm] | IPOPT status per start |\n"
        f"| --- | --- | --- | --- | --- | --- |\n{cand}\n"
    )
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "parameters": folder / "parameters.toml",
        "record": folder / "record.json",
        "report": folder / "report.md",
    }
    write_parameter_file(
        paths["parameters"], render_parameter_file(params, entries, additions, meta)
    )
    write_json_atomic(paths["record"], record)
    write_text_atomic(paths["report"], report)
    return paths
