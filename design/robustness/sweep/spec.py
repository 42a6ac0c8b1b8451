"""The validated sweep (:class:`Sweep`) and :func:`load_sweep`, which reads one from TOML."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swashlab.design.analysis.evaluation import Design
from swashlab.design.robustness.sweep.resolve import (
    apply_overrides,
    check_sweepable,
    check_used,
    parameter_value,
    resolve_design,
    resolve_ranges,
)
from swashlab.design.robustness.sweep.schema import MAX_ROWS, SweepFile, issue_message
from swashlab.design.study.schema import Constraint, StudyError, read_toml
from swashlab.design.study.validation import validate_file
from swashlab.models.errors import BadInput

__all__ = ["Sweep", "load_sweep"]


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep: the plan, the resolved design, ranges and constraints."""

    plan: SweepFile
    source: str
    design: Design
    ranges: dict[str, tuple[float, float]]
    """Canonical parameter name -> (low, high), in file order."""
    constraints: tuple[Constraint, ...]
    constraints_from: str
    origin: dict[str, Any]
    base_dir: Path | None = None
    file_hash: str | None = None
    samples_override: int | None = None

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        source: str = "<dict>",
        *,
        base_dir: Path | None = None,
        file_hash: str | None = None,
        overrides: Mapping[str, float] | None = None,
    ) -> Sweep:
        """Validate a parsed sweep; every problem is one :class:`StudyError` line.

        ``overrides`` (parameter name -> value, e.g. from ``swashlab sweep --set``) change the
        resolved design, whatever its source; errors name them as ``--set NAME``.
        """
        plan = validate_file(SweepFile, data, source, "sweep", issue_message)
        base = base_dir if base_dir is not None else Path.cwd()
        parameters = plan.model.parameters if plan.model is not None else None
        design, origin, study_constraints = resolve_design(plan.design, source, base, parameters)
        if overrides:
            design = apply_overrides(design, overrides, source)
            origin = {**origin, "overrides": {k: float(v) for k, v in overrides.items()}}
        ranges = resolve_ranges(plan, design, source)
        if plan.constraints is not None:
            constraints, origin_c = plan.constraints, "the sweep file"
            field = "constraints"
        elif study_constraints is not None:
            constraints, origin_c = study_constraints, f"study {plan.design.study}"
            field = "design.study"
        else:
            constraints, origin_c, field = (), "none (yield = fraction stable)", "constraints"
        check_sweepable(constraints, design, source, field)
        check_used(design, ranges, plan, source)
        sweep = cls(
            plan,
            source,
            design,
            ranges,
            tuple(constraints),
            origin_c,
            origin,
            base_dir=base_dir,
            file_hash=file_hash,
        )
        if plan.sweep.sampler in ("grid", "vertices"):
            sweep.row_count()  # checks the size
        return sweep

    @property
    def usage_frequency_hz(self) -> float | None:
        """The usage limits' pilot-sine frequency [Hz], None for each sample's own bandwidth."""
        given = self.plan.sweep.usage_frequency_hz
        return given if given is not None else self.origin.get("guaranteed_bandwidth_hz")

    def with_samples(self, samples: int) -> Sweep:
        """The same sweep with another sample budget (sobol, lhs, montecarlo only)."""
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise BadInput(f"--samples: must be a positive integer, got {samples!r}")
        if samples > MAX_ROWS:
            raise BadInput(f"--samples: at most {MAX_ROWS}, got {samples}")
        if self.plan.sweep.sampler in ("grid", "vertices"):
            raise BadInput(
                f"--samples: the {self.plan.sweep.sampler} sampler's count is fixed by the "
                "ranges (grid_points^d or 2^d)"
            )
        return dataclasses.replace(self, samples_override=samples)

    # --- places and sizes -------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The sweep's name (``[sweep] name``)."""
        return self.plan.sweep.name

    @property
    def variables(self) -> tuple[str, ...]:
        """The swept parameters, in the file's order."""
        return tuple(self.ranges)

    @property
    def low(self) -> np.ndarray:
        """Lower ends of the ranges, in :attr:`variables` order."""
        return np.array([lo for lo, _ in self.ranges.values()])

    @property
    def high(self) -> np.ndarray:
        """Upper ends of the ranges, in :attr:`variables` order."""
        return np.array([hi for _, hi in self.ranges.values()])

    @property
    def nominal(self) -> np.ndarray:
        """The design's own values of the swept parameters (sample 0)."""
        return np.array([parameter_value(self.design, v) for v in self.variables])

    @property
    def results_dir(self) -> Path:
        """``results`` (default ``results/<name>``) from the file's folder."""
        base = self.base_dir if self.base_dir is not None else Path.cwd()
        return (base / (self.plan.sweep.results or f"results/{self.name}")).resolve()

    def row_count(self) -> int:
        """Drawn samples (the file holds one more row: the nominal sample 0)."""
        info = self.plan.sweep
        d = len(self.ranges)
        if info.sampler == "grid":
            n, field = info.grid_points**d, "sweep.grid_points"
        elif info.sampler == "vertices":
            n, field = 2**d, "ranges"
        else:
            return self.samples_override or info.samples
        if n > MAX_ROWS:
            raise StudyError(
                self.source,
                field,
                f"{info.sampler} of {d} parameters is {n} samples; at most {MAX_ROWS}",
            )
        return n


def load_sweep(
    path: str | Path,
    *,
    design: Mapping[str, Any] | None = None,
    overrides: Mapping[str, float] | None = None,
    parameters: str | Path | None = None,
) -> Sweep:
    """Read and validate a sweep file; every problem is one :class:`StudyError` line.

    ``design`` replaces the file's ``[design]`` table (its paths relative to the current
    folder, as a command line gives them); ``overrides`` change single design values;
    ``parameters`` (``--params FILE``, relative to the current folder) replaces the file's
    ``[model] parameters``. All enter the sweep's hash, as does the parameter file's content,
    so stored results of the plain file are not taken for theirs.
    """
    label = str(path)
    file = Path(path)
    data, raw = read_toml(path, "sweep")
    digest = hashlib.sha256(raw)
    base = file.parent
    if design is not None:
        data = {**data, "design": {**design}}
        for key in ("study", "table"):
            if isinstance(data["design"].get(key), str):
                data["design"][key] = str(Path(data["design"][key]).resolve())
    if design is not None or overrides:
        extra = {"design": data.get("design") if design else None, "overrides": overrides}
        digest.update(json.dumps(extra, sort_keys=True, default=str).encode())
    if parameters is not None:
        data = {**data, "model": {"parameters": str(Path(parameters).resolve())}}
    model = data.get("model")
    if isinstance(model, dict) and isinstance(model.get("parameters"), str):
        file = base / model["parameters"]  # an absolute path stays itself
        if file.is_file():
            digest.update(b"parameters:" + hashlib.sha256(file.read_bytes()).digest())
    return Sweep.from_dict(
        data, source=label, base_dir=base, file_hash=digest.hexdigest(), overrides=overrides
    )
