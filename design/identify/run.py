"""Run an identification file: read and check everything, fit every candidate, select, propose.

Everything that can be wrong with the user's input (file, data, an unidentifiable request) is
found before anything is written. The structure is selected by the file's rule: ``validation``
(the smallest weighted error on the named validation points; AIC without them), ``aic`` or
``bic``; every candidate's AIC, BIC and validation error are reported either way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.data import BodeData, TimeLog, read_bode, read_time_log
from swashlab.design.identify.design_of_experiments import ProposedTest, StepTest, next_tests
from swashlab.design.identify.fit import BodeProblem, FitResult, pack
from swashlab.design.identify.response import FreeParameter, Structure, plant_free
from swashlab.design.identify.spec import IdentifySpec, load_identify
from swashlab.design.identify.time_domain import TimeFit, TimeProblem
from swashlab.design.progress import SILENT, Progress
from swashlab.models.errors import BadInput, FileError
from swashlab.models.parameter_files import read_parameter_file
from swashlab.models.parameters import PlantParameters, thesis

__all__ = [
    "Candidate",
    "Identification",
    "LogCandidate",
    "LogIdentification",
    "identify",
    "prepare",
]


@dataclass(frozen=True)
class Candidate:
    """One fitted structure with its prediction errors on the fit and validation points."""

    fit: FitResult
    fit_error: np.ndarray  # (2, n_fit): model − measured, dB and deg
    validation_error: np.ndarray | None  # (2, n_val)
    validation_rss: float | None  # weighted


@dataclass
class Identification:
    """What ``swashlab identify`` computed; :mod:`.record` and :mod:`.report` write it."""

    spec: IdentifySpec
    spec_path: Path
    spec_sha256: str
    base: PlantParameters
    fit_data: BodeData
    validation_data: BodeData | None
    candidates: list[Candidate]
    selected: int
    default_error_fit: np.ndarray
    default_error_validation: np.ndarray | None
    proposals: list[ProposedTest] = field(default_factory=list)

    @property
    def best(self) -> Candidate:
        return self.candidates[self.selected]

    @property
    def results_dir(self) -> Path:
        info = self.spec.identify
        return (self.spec_path.parent / (info.results or f"results/{info.name}")).resolve()


def _resolve(folder: Path, name: str) -> Path:
    path = Path(name)
    return path if path.is_absolute() else folder / path


def _free_parameters(
    spec: IdentifySpec, additions: tuple[str, ...], base: PlantParameters
) -> tuple[FreeParameter, ...]:
    free: list[FreeParameter] = []
    given = {f.name: f for f in spec.free}
    for f in spec.free:
        if f.name in PlantParameters.names():
            free.append(plant_free(f.name, f.low, f.high, f.initial, f.uses_log, base))
    for addition in additions:
        for parameter in ADDITIONS[addition].parameters:
            entry = parameter
            f = given.get(parameter.name)
            if f is not None:
                start = parameter.initial if f.initial is None else f.initial
                entry = FreeParameter(
                    parameter.name,
                    parameter.unit,
                    f.low,
                    f.high,
                    min(max(start, f.low), f.high),
                    f.uses_log if f.log is not None else parameter.log,
                )
            free.append(entry)
    return tuple(free)


def _data_vector(spec: IdentifySpec, data: BodeData) -> np.ndarray:
    sa = (
        data.amplitude_std_db if data.amplitude_std_db is not None else spec.data.sigma_amplitude_db
    )
    sp = data.phase_std_deg if data.phase_std_deg is not None else spec.data.sigma_phase_deg
    return pack(data.amplitude_db, data.phase_lag_deg, sa, sp)


def prepare(
    path: str | Path,
) -> tuple[IdentifySpec, Path, str, PlantParameters, BodeData | None, BodeData | None]:
    """Read and check the file and its data (no fitting, nothing written)."""
    spec, folder, sha = load_identify(path)
    label = str(path)
    base = thesis()
    if spec.model.parameters is not None:
        base = read_parameter_file(_resolve(folder, spec.model.parameters)).parameters
    if spec.data.log is not None:
        read_time_log(_resolve(folder, spec.data.log))
        if spec.data.validation is not None:
            read_time_log(_resolve(folder, spec.data.validation))
        return spec, Path(path).resolve(), sha, base, None, None
    if spec.model.hydraulics != "linear":
        raise FileError(
            label,
            "model.hydraulics",
            "Bode points are fitted on the linear model; the nonlinear one needs a time log",
        )
    fit_data = read_bode(_resolve(folder, spec.data.fit))
    validation = None
    if spec.data.validation is not None:
        validation = read_bode(_resolve(folder, spec.data.validation))
        shared = sorted(set(validation.names) & set(fit_data.names))
        if shared:
            raise FileError(label, "data.validation", f"test {shared[0]} is in the fitted data too")
    return spec, Path(path).resolve(), sha, base, fit_data, validation


def _begin(spec: IdentifySpec, progress: Progress) -> None:
    progress.note(
        f"identify {spec.identify.name}: {len(spec.candidate_additions())} candidate "
        f"structures, {spec.identify.starts} IPOPT starts each"
    )


def _candidate_line(i: int, n: int, label: str, k: int, starts: int) -> str:
    return f"identify: candidate {i} of {n}: {label} ({k} free parameters, {starts} starts)"


def identify(
    path: str | Path, *, next_count: int = 0, progress: Progress = SILENT
) -> Identification | LogIdentification:
    """Fit every candidate of the file, select one, propose ``next_count`` tests; a file
    with a time log instead fits it in the time domain (:func:`identify_log`). ``progress``
    hears each candidate structure, each IPOPT start (status, iterations, cost) and each
    candidate's outcome; silent by default."""
    spec, spec_path, sha, base, fit_data, validation = prepare(path)
    if fit_data is None:
        if next_count:
            raise BadInput("--next-tests: proposes tests from Bode fits, not from a time log")
        return identify_log(spec, spec_path, sha, base, progress)
    candidates: list[Candidate] = []
    data = _data_vector(spec, fit_data)
    problems = []
    for additions in spec.candidate_additions():
        structure = Structure(
            spec.model.kind, base, _free_parameters(spec, additions, base), additions
        )
        problems.append(BodeProblem(structure, fit_data.frequency_hz))
    for problem in problems:  # refuse an unidentifiable request before any fit
        structure = problem.structure
        lo, hi = structure.theta_bounds()
        problem.check_identifiable(np.clip(structure.theta0(), lo, hi), data)
    _begin(spec, progress)  # after every check: a refusal stays one line
    starts = spec.identify.starts
    for i, problem in enumerate(problems, start=1):
        free = len(problem.structure.free)
        progress.note(_candidate_line(i, len(problems), problem.structure.label, free, starts))
        result = problem.fit(data, starts=starts, seed=spec.identify.seed, progress=progress)
        candidate = _candidate(spec, result, fit_data, validation)
        candidates.append(candidate)
        val = candidate.validation_error
        shown = (
            ""
            if val is None
            else f", validation max {np.abs(val[0]).max():.3f} dB / {np.abs(val[1]).max():.2f}°"
        )
        progress.note(
            f"identify {problem.structure.label}: {result.status}, AIC {result.aic:.2f}, "
            f"BIC {result.bic:.2f}{shown}"
        )
    selected = _select(spec.identify.selection, candidates)
    default = Structure(spec.model.kind, base, (), ())
    default_fit = _error(default, np.zeros(0), fit_data)
    default_val = _error(default, np.zeros(0), validation) if validation else None
    outcome = Identification(
        spec,
        spec_path,
        sha,
        base,
        fit_data,
        validation,
        candidates,
        selected,
        default_fit,
        default_val,
    )
    if next_count > 0:
        nt = spec.next_tests
        progress.note(f"identify: proposing {next_count} next tests (D-optimal)")
        outcome.proposals = next_tests(
            outcome.best.fit,
            next_count,
            nt.frequency_range_hz,
            nt.amplitude_m,
            spec.data.sigma_amplitude_db,
            spec.data.sigma_phase_deg,
            nt.grid,
            StepTest(nt.step_duration_s, nt.step_rate_hz, spec.data.sigma_position_m)
            if nt.steps
            else None,
        )
    return outcome


def _error(structure: Structure, theta: np.ndarray, data: BodeData) -> np.ndarray:
    bode = structure.bode(theta, data.frequency_hz)
    return np.vstack([bode[0] - data.amplitude_db, bode[1] - data.phase_lag_deg])


def _candidate(
    spec: IdentifySpec, result: FitResult, fit_data: BodeData, validation: BodeData | None
) -> Candidate:
    fit_error = _error(result.structure, result.theta, fit_data)
    if validation is None:
        return Candidate(result, fit_error, None, None)
    error = _error(result.structure, result.theta, validation)
    sigma = _data_vector(spec, validation)[2 * len(validation.names) :]
    weighted = np.concatenate([error[0], error[1]]) / sigma
    return Candidate(result, fit_error, error, float(weighted @ weighted))


def _select(rule: str, candidates: list[Candidate]) -> int:
    if rule == "validation" and candidates[0].validation_rss is not None:
        return int(np.argmin([c.validation_rss for c in candidates]))
    if rule == "bic":
        return int(np.argmin([c.fit.bic for c in candidates]))
    return int(np.argmin([c.fit.aic for c in candidates]))


@dataclass(frozen=True)
class LogCandidate:
    """One structure fitted to a log, with its x_p error on the validation log (if any)."""

    additions: tuple[str, ...]
    problem: TimeProblem
    fit: TimeFit
    validation_rms_m: float | None
    validation_rss: float | None  # weighted by σ_position

    @property
    def label(self) -> str:
        return "+".join(self.additions) or "none"


@dataclass
class LogIdentification:
    """A time-domain fit of one log (multiple shooting on the file's model): every candidate
    structure, the selected one's problem and fit, the x_p errors of default and identified."""

    spec: IdentifySpec
    spec_path: Path
    spec_sha256: str
    base: PlantParameters
    log: TimeLog
    problem: TimeProblem
    fit: TimeFit
    samples_used: int
    default_rms_m: float
    identified_rms_m: float
    candidates: list[LogCandidate] = field(default_factory=list)
    selected: int = 0
    validation_log: TimeLog | None = None

    @property
    def results_dir(self) -> Path:
        info = self.spec.identify
        return (self.spec_path.parent / (info.results or f"results/{info.name}")).resolve()


def _uniform(log: TimeLog) -> float:
    """The log's sampling step [s]; a non-uniform one is refused naming the row."""
    step = np.diff(log.t_s)
    dt = float(np.median(step))
    if np.abs(step - dt).max() > 1e-6 * dt:
        k = int(np.argmax(np.abs(step - dt))) + 2
        raise FileError(log.path, f"t (row {k})", f"sampling must be uniform (step {dt:g} s)")
    return dt


def _log_signals(spec: IdentifySpec, log: TimeLog, used: int):
    f_ext = log.extra.get("F_ext", np.full(log.t_s.size, spec.data.static_load_n))
    return log.x_i_m[:used], f_ext[:used], log.x_p_m[:used]


def identify_log(
    spec: IdentifySpec,
    spec_path: Path,
    sha: str,
    base: PlantParameters,
    progress: Progress = SILENT,
) -> LogIdentification:
    """Fit every candidate structure of the file to its time log (uniform sampling, from
    rest), ``starts`` starts each; select by the validation log's error (or AIC/BIC)."""
    log = read_time_log(_resolve(spec_path.parent, spec.data.log))
    dt = _uniform(log)
    m = min(spec.data.interval, log.t_s.size - 1)
    used = 1 + m * ((log.t_s.size - 1) // m)
    validation = None
    if spec.data.validation is not None:
        validation = read_time_log(_resolve(spec_path.parent, spec.data.validation))
        if abs(_uniform(validation) - dt) > 1e-6 * dt:
            raise FileError(validation.path, "t", f"the validation log must be sampled at {dt:g} s")
    x_i, f_ext, x_p = _log_signals(spec, log, used)
    sigma = spec.data.sigma_position_m
    candidates: list[LogCandidate] = []
    structures = spec.candidate_additions()
    problems = [  # each checked (an unidentifiable request refused) before any fit
        TimeProblem(
            spec.model.kind,
            spec.model.hydraulics,
            base,
            _free_parameters(spec, additions, base),
            dt,
            used,
            m,
            additions=additions,
        )
        for additions in structures
    ]
    _begin(spec, progress)
    for i, (additions, problem) in enumerate(zip(structures, problems, strict=True), start=1):
        label = "+".join(additions) or "none"
        starts = spec.identify.starts
        progress.note(_candidate_line(i, len(structures), label, len(problem.free), starts))
        fit = problem.fit(
            x_i, f_ext, x_p, sigma, starts=starts, seed=spec.identify.seed, progress=progress
        )
        if fit.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise FileError(
                str(spec_path),
                "data.log",
                f"the fit of {additions or 'none'} did not converge ({fit.status})",
            )
        val_rms = val_rss = None
        if validation is not None:
            n_val = 1 + m * ((validation.t_s.size - 1) // m)
            other = problem.with_samples(n_val)
            vx_i, vf_ext, vx_p = _log_signals(spec, validation, n_val)
            error = other.simulate(fit.theta, vx_i, vf_ext) - vx_p
            val_rms = float(np.sqrt(np.mean(error**2)))
            val_rss = float(np.sum((error / sigma) ** 2))
        candidates.append(LogCandidate(additions, problem, fit, val_rms, val_rss))
        shown = "" if val_rms is None else f", validation RMS {1e6 * val_rms:.2f} µm"
        progress.note(
            f"identify {label}: {fit.status}, AIC {fit.aic:.1f}, BIC {fit.bic:.1f}{shown}"
        )
    rule = spec.identify.selection
    if rule == "validation" and validation is not None:
        selected = int(np.argmin([c.validation_rss for c in candidates]))
    elif rule == "bic":
        selected = int(np.argmin([c.fit.bic for c in candidates]))
    else:
        selected = int(np.argmin([c.fit.aic for c in candidates]))
    best = candidates[selected]
    plain = TimeProblem(
        spec.model.kind, spec.model.hydraulics, base, (), dt, used, m, compiled=False
    )
    default = plain.simulate(np.zeros(0), x_i, f_ext) - x_p
    ident = best.problem.simulate(best.fit.theta, x_i, f_ext) - x_p
    return LogIdentification(
        spec,
        spec_path,
        sha,
        base,
        log,
        best.problem,
        best.fit,
        used,
        float(np.sqrt(np.mean(default**2))),
        float(np.sqrt(np.mean(ident**2))),
        candidates,
        selected,
        validation,
    )
