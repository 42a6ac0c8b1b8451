"""Batched evaluation of many designs at once: arrays in, arrays out.

The closed-loop matrices of N samples come from the *same* CasADi expressions the one-at-a-time
path uses, compiled once per model structure with the whole parameter vector as the input
(:func:`.fast.loop_function`; no second, hand-copied model); one eigen-decomposition per row
serves the frequency metrics (the certified modal algorithm of :mod:`.batch_metrics`), the
phase, the usage amplitudes and the phase margin (:class:`.fast.SweepEvaluator`).
:class:`BatchEvaluator` agrees with :func:`swashlab.design.analysis.evaluation.evaluate` to 1e-9
(``tests/contracts``).

>>> import numpy as np
>>> from swashlab.models import thesis
>>> from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
>>> batch = BatchEvaluator("2mass", ControllerStructure(sca="P"), thesis(),
...                        ControllerParameters.default(), ("layshaft_ratio", "sca_kp"))
>>> out = batch.evaluate(np.array([[0.147, 0.0], [0.147, 1.0]]))
>>> [round(float(v), 2) for v in out["x_p.bandwidth_hz"]]
[6.36, 18.42]
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from typing import TYPE_CHECKING

import numpy as np

from swashlab.design.analysis.contract import Evaluator, evaluator_keys
from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.fast import SweepEvaluator, value_matrix, variable_index
from swashlab.design.analysis.load import LOAD_KEYS
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters
from swashlab.models.plants import PlantKind, position_outputs
from swashlab.models.reads import check_overrides, check_parameters

if TYPE_CHECKING:
    import casadi as ca

__all__ = ["BatchEvaluator", "value_matrix", "variable_index"]

USAGE = REGISTRY.usage
"""Usage signal -> its ``sine.<key>`` (the registry's)."""


def stack_sparse(
    matrix: ca.DM, n_samples: int, pattern: tuple[np.ndarray, np.ndarray, tuple]
) -> np.ndarray:
    """casadi's map horzcats the N results: (r, N·c) sparse -> (N, r, c) dense.

    Reading the nonzeros and scattering them by the single function's sparsity pattern is
    ~10x faster than converting the dense DM (which dominated for 1e5 samples).
    """
    rows, cols, shape = pattern
    out = np.zeros((n_samples, *shape))
    out[:, rows, cols] = np.asarray(matrix.nonzeros()).reshape(n_samples, rows.size)
    return out


def sparsity_patterns(function: ca.Function) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """(rows, cols, shape) of every output of a casadi Function, for :func:`stack_sparse`."""
    patterns = []
    for i in range(function.n_out()):
        sparsity = function.sparsity_out(i)
        r, c = sparsity.get_triplet()
        patterns.append((np.asarray(r, dtype=int), np.asarray(c, dtype=int), sparsity.shape))
    return patterns


class BatchEvaluator(Evaluator):
    """Evaluate designs that differ in ``variables`` (plant or controller parameter names).

    Every metric comes from the fast evaluator (:class:`~.fast.SweepEvaluator`: the compiled
    closed-loop matrices of the model's whole parameter vector, one eigen-decomposition per
    row shared by every channel, phase, usage amplitude, load metric and the phase margin).

    Parameters
    ----------
    kind, structure, params, controller:
        The design's fixed part; ``variables`` overwrite entries of the parameter vector.
    load:
        Also compute the load metrics ``<output>.<key>`` of :data:`.load.LOAD_KEYS` (dynamic
        stiffness [N/m], :func:`.load.band_minimum`); off by default (not in the contract).
    needs:
        The keys the callers read (an optimiser's objective and constraint keys): then
        :meth:`evaluate` computes only these, with ``stable`` and ``max_real_pole``, skipping
        the stages no other key needs (the same numbers); None (default) computes every key.
    """

    def __init__(
        self,
        kind: PlantKind,
        structure: ControllerStructure,
        params: PlantParameters,
        controller: ControllerParameters,
        variables: Sequence[str],
        *,
        load: bool = False,
        needs: Collection[str] | None = None,
    ) -> None:
        check_parameters(kind, params)
        check_overrides(kind, [v for v in variables if v in PlantParameters.names()])
        self.kind = kind
        self.model = controlled_linear_model(kind, structure)
        self.broken = controlled_linear_model(kind, structure, break_at_valve=True)
        self.variables = tuple(variables)
        self.index = variable_index(self.model.parameter_names, variables)
        self.base = self.model.parameter_vector(params, controller.vector())
        self.outputs = position_outputs(kind)
        self.rotor_output = self.outputs[-1]
        self.load = load
        self.needs = None if needs is None else frozenset(needs)
        self.fast = SweepEvaluator(
            Design(kind, params, structure, controller),
            self.variables,
            channels=self.outputs,
            phase=self.outputs,
            load=load,
        )

    @property
    def keys(self) -> tuple[str, ...]:
        """The keys :meth:`evaluate` returns with its default options."""
        names = {s.name for s in self.model.outputs}
        keys = evaluator_keys(self.outputs, [k for s, k in USAGE.items() if s in names])
        if self.load:
            keys += tuple(f"{o}.{k}" for o in self.outputs for k in LOAD_KEYS)
        if self.needs is not None:
            keys = tuple(k for k in keys if k in {"stable", "max_real_pole", *self.needs})
        return keys

    def parameter_matrix(self, values: np.ndarray) -> np.ndarray:
        """The model's parameter vector per row of ``values``: (n_parameters, N)."""
        values = value_matrix(values, self.variables)
        p = np.repeat(self.base[:, None], values.shape[0], axis=1)
        p[self.index, :] = values.T
        return p

    def evaluate(
        self,
        values: np.ndarray,
        *,
        margins: bool = True,
        usage: bool = True,
        usage_amplitude_m: float = 0.01,
        phase_frequency_hz: float = 10.0,
        usage_frequency_hz: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
        chunk: int = 4096,
        keys: Collection[str] | None = None,
    ) -> dict[str, np.ndarray]:
        """Metrics of every row of ``values`` (N × len(variables)), as named arrays.

        ``usage_frequency_hz`` maps a chunk's frequency metrics to the pilot sine's frequency
        [Hz] per row (default: each row's rotor bandwidth); it sees one chunk at a time.
        ``keys`` (default the constructor's ``needs``) limits the result to these keys, with
        ``stable`` and ``max_real_pole``.

        Keys: ``stable``, ``max_real_pole``, ``<output>.<metric>`` for the frequency metrics of
        x_i -> x_p and x_R (``dc_gain``, ``bandwidth_hz``, ``upper_bandwidth_hz``, ``peak_db``,
        ``peak_hz``, ``has_peak``, ``phase_deg``), ``phase_margin_deg``, and ``sine.<usage>``
        (spool opening, flow in L/min, travels) for a pilot sine at the rotor bandwidth.
        Unstable samples have nan metrics.
        """
        only = self.needs if keys is None else frozenset(keys)
        stages = {"margins": margins, "usage": usage, "only": only}
        out = self.fast.evaluate(
            value_matrix(values, self.variables),
            chunk=chunk,
            usage_frequency_hz=usage_frequency_hz,
            usage_amplitude_m=usage_amplitude_m,
            phase_frequency_hz=phase_frequency_hz,
            **stages,
        )
        order = ["stable", "max_real_pole"]  # the order of the dict before the fast evaluator
        for output in self.outputs:
            order += [f"{output}.{k}" for k in (*REGISTRY.channel_keys, "phase_deg")]
        order += [k for k in out if k.startswith("sine.")]
        order += ["phase_margin_deg"]
        order += [f"{o}.{k}" for o in self.outputs for k in LOAD_KEYS]
        if only is not None:
            order = [k for k in order if k in {"stable", "max_real_pole", *only}]
        return {k: out[k] for k in order if k in out}

    def usage(
        self,
        values: np.ndarray,
        frequency_hz: np.ndarray,
        *,
        amplitude_m: float = 0.01,
        chunk: int = 4096,
    ) -> dict[str, np.ndarray]:
        """``sine.<usage>`` of every row for a pilot sine at that row's ``frequency_hz``.

        The robust design's reading of the usage limits: each plant sample must follow the
        *guaranteed* (worst-case) bandwidth's sine, not a sine at its own, faster bandwidth.
        Unstable rows and non-finite frequencies give nan.
        """
        values = value_matrix(values, self.variables)
        out = self.fast.evaluate(
            values,
            chunk=chunk,
            usage_frequency_hz=np.broadcast_to(np.asarray(frequency_hz, float), values.shape[:1]),
            only=[f"sine.{k}" for k in self.fast.usage.values()],
            usage=True,
            usage_amplitude_m=amplitude_m,
        )
        return {k: v for k, v in out.items() if k.startswith("sine.")}

    def phase_margin(self, values: np.ndarray, *, chunk: int = 4096) -> np.ndarray:
        """``phase_margin_deg`` of every row of ``values`` alone, without the other metrics.

        The numbers of :meth:`evaluate`: the smallest phase margin over the gain crossovers of
        the loop broken at the valve [deg]; nan for unstable rows (:mod:`.stability`).
        """
        out = self.fast.evaluate(
            value_matrix(values, self.variables),
            chunk=chunk,
            only=("phase_margin_deg",),
            margins=True,
        )
        return out["phase_margin_deg"]
