"""The evaluator contract: what every evaluator of many designs promises, and the exact one.

:class:`Evaluator` is implemented by :class:`ExactEvaluator` (the one-at-a-time reference,
:func:`~swashlab.design.analysis.evaluation.evaluate` row by row), the fast engine
:class:`~swashlab.design.analysis.fast.SweepEvaluator` (compiled matrices, one
eigen-decomposition per row; what the sweeps use) and
:class:`~swashlab.design.analysis.batch.BatchEvaluator` (the contract's keys on that engine;
what the optimisers, the robust worst case and the gain tables use); ``tests/contracts`` runs
one suite on all of them. A new back end passes that suite.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.analysis.modal import dc_gain_direct
from swashlab.design.analysis.registry import REGISTRY
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = ["CONTRACT_RTOL", "Evaluator", "ExactEvaluator", "evaluator_keys"]

CONTRACT_RTOL = 1e-9
"""Relative agreement of every evaluator with :class:`ExactEvaluator` where the maths is the
same (frequency metrics, usage); the documented exceptions are in :class:`Evaluator`."""


class Evaluator(ABC):
    """Metrics of one design at many values of its ``variables``.

    **Input.** ``evaluate(values)`` takes design-value rows, an (N, len(variables)) float array
    (one row a 1-D array); column j overwrites the plant or controller parameter named
    ``variables[j]`` (a name of the controlled model's parameter vector, e.g. ``blade_mass``,
    ``layshaft_ratio``, ``sca_kp``). Non-finite values or a wrong column count raise.

    **Output.** A dict of arrays of length N (every key of :attr:`keys`):

    * ``stable`` (bool, :func:`~swashlab.design.analysis.stability.stable_poles`) and
      ``max_real_pole`` [rad/s];
    * ``<output>.<metric>`` for the x_i → output channels (``x_p``, and ``x_R`` for the 2- and
      3-mass plants): ``dc_gain`` [m/m, signed], ``bandwidth_hz`` and ``upper_bandwidth_hz``
      [Hz, −3 dB re |G(0)|; inf if never], ``peak_db`` [dB re |G(0)|; 0 without a peak],
      ``peak_hz`` [Hz; nan without a peak], ``has_peak`` (bool), ``phase_deg`` [deg at 10 Hz
      re the DC sign, continuous from DC];
    * ``phase_margin_deg`` [deg, smallest over the gain crossovers of the loop broken at the
      valve; inf without a crossover];
    * ``sine.<usage>`` [m; ``flow_l_per_min`` in L/min] for a 1 cm pilot sine at the rotor
      output's bandwidth (an evaluator may be told another frequency).

    **Unstable samples** (``stable`` False, the one test of :mod:`.stability`): every metric
    nan and ``has_peak`` False, except ``max_real_pole`` and ``<output>.dc_gain`` (the
    algebraic ``D − C A⁻¹ B``, nan where A is singular).

    **Tolerance.** Every evaluator agrees with :class:`ExactEvaluator` to
    :data:`CONTRACT_RTOL` = 1e-9 relative (and 1e-9 absolute near zero), except the phase at
    10 Hz (1e-8 deg absolute: unwrapped on an 80-point grid instead of tracked exactly) and the
    phase margin (1e-8 relative: the batched engines find the crossovers where Re T = −1/2 on the
    closed loop, the exact path where |L| = 1 on the broken loop).
    """

    variables: tuple[str, ...]

    @property
    @abstractmethod
    def keys(self) -> tuple[str, ...]:
        """The keys :meth:`evaluate` returns."""

    @abstractmethod
    def evaluate(self, values: NDArray[np.float64]) -> dict[str, NDArray]:
        """Metrics of every row of ``values`` (see the class docstring)."""


def evaluator_keys(outputs: Sequence[str], usage_keys: Iterable[str]) -> tuple[str, ...]:
    """Every key of the contract for the channels ``outputs`` and the ``sine.<usage_keys>``."""
    keys = ["stable", "max_real_pole"]
    for o in outputs:
        keys += [f"{o}.{k}" for k in (*REGISTRY.channel_keys, "phase_deg")]
    keys.append("phase_margin_deg")
    keys += [f"sine.{k}" for k in usage_keys]
    return tuple(keys)


class ExactEvaluator(Evaluator):
    """The one-at-a-time reference behind the contract: :func:`evaluate` of each row."""

    def __init__(
        self,
        design: Design,
        variables: Sequence[str],
        *,
        phase_frequency_hz: float = 10.0,
        usage_amplitude_m: float = 0.01,
    ) -> None:
        self.design = design
        self.variables = tuple(variables)
        self.phase_frequency_hz = phase_frequency_hz
        self.usage_amplitude_m = usage_amplitude_m
        plant = set(design.params.names())
        self._plant = [v in plant for v in self.variables]
        names = [s.name for s in design.state_space().outputs]
        self.outputs = ("x_p",) if design.kind == "1mass" else ("x_p", "x_R")
        self.usage = {s: k for s, k in REGISTRY.usage.items() if s in names}

    @property
    def keys(self) -> tuple[str, ...]:
        """Every contract key for this design's channels and usage signals."""
        return evaluator_keys(self.outputs, self.usage.values())

    def design_at(self, row: Sequence[float]) -> Design:
        """The design with ``row``'s values of :attr:`variables`."""
        d = self.design
        values = dict(zip(self.variables, (float(v) for v in row), strict=True))
        plant = {n: v for (n, v), p in zip(values.items(), self._plant, strict=True) if p}
        ctrl = {n: v for (n, v), p in zip(values.items(), self._plant, strict=True) if not p}
        return Design(d.kind, d.params.replace(**plant), d.structure, d.controller.replace(**ctrl))

    def evaluate(self, values: NDArray[np.float64]) -> dict[str, NDArray]:
        """:func:`evaluate` of the design at each row of ``values``, as contract arrays."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        if values.shape[1] != len(self.variables) or not np.all(np.isfinite(values)):
            raise ValueError(f"values: expected finite rows of {len(self.variables)} columns")
        rows = [self._row(self.design_at(row)) for row in values]
        return {k: np.array([r[k] for r in rows]) for k in self.keys}

    def _row(self, design: Design) -> dict[str, float | bool]:
        ev = evaluate(
            design,
            phase_frequency_hz=self.phase_frequency_hz,
            usage_amplitude_m=self.usage_amplitude_m,
        )
        row: dict[str, float | bool] = dict.fromkeys(self.keys, math.nan)
        row.update({"stable": ev.stable, "max_real_pole": ev.max_real_pole})
        ss = design.state_space()
        for o in self.outputs:
            row[f"{o}.has_peak"] = False
            ch = ev.channels.get(o)
            if ch is None:
                row[f"{o}.dc_gain"] = dc_gain_direct(*ss.channel(o, "x_i"))
                continue
            for k in (*REGISTRY.channel_keys, "phase_deg"):
                row[f"{o}.{k}"] = getattr(ch, k)
        if ev.stable:
            row["phase_margin_deg"] = ev.margins.phase_margin_deg
        if ev.sine_usage is not None:
            for signal, key in self.usage.items():
                scale = M3_PER_S_TO_L_PER_MIN if signal == "Q_L" else 1.0
                row[f"sine.{key}"] = ev.sine_usage.peaks[signal] * scale
        return row
