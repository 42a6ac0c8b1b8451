"""Batched evaluation of many designs at once: arrays in, arrays out.

The closed-loop matrices of N samples come from the *same* CasADi function the one-at-a-time
path uses, evaluated with ``Function.map`` (no second, hand-copied model); the frequency metrics
come from the batched modal algorithm of :mod:`.batch_metrics`; the phase margin and the usage
amplitudes from batched complex solves. :func:`evaluate_batch` agrees with
:func:`swashlab.design.analysis.evaluation.evaluate` to 1e-9 (tests).

>>> import numpy as np
>>> from swashlab.models import thesis
>>> from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
>>> batch = BatchEvaluator("2mass", ControllerStructure(sca="P"), thesis(),
...                        ControllerParameters.default(), ("layshaft_ratio", "sca_kp"))
>>> out = batch.evaluate(np.array([[0.147, 0.0], [0.147, 1.0]]))
>>> [round(float(v), 2) for v in out["x_p.bandwidth_hz"]]
[6.3, 18.46]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.analysis.batch_metrics import channel_metrics
from swashlab.design.analysis.contract import Evaluator, evaluator_keys
from swashlab.design.analysis.load import LOAD_FREQUENCIES_HZ, LOAD_KEYS, band_minimum
from swashlab.design.analysis.modal import ModalStack, phase_from_dc, phase_margins_from_t
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters
from swashlab.models.errors import BadInput
from swashlab.models.plants import PlantKind, position_outputs
from swashlab.models.reads import check_overrides, check_parameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

if TYPE_CHECKING:
    import casadi as ca

    from swashlab.models.linear import LinearModel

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


def variable_index(parameter_names: Sequence[str], variables: Sequence[str]) -> np.ndarray:
    """Positions of ``variables`` in a model's parameter vector; names the first unknown one."""
    unknown = [v for v in variables if v not in parameter_names]
    if unknown:
        raise BadInput(f"design variable {unknown[0]}: not a parameter of the model")
    return np.array([list(parameter_names).index(v) for v in variables], dtype=int)


def value_matrix(values: np.ndarray, variables: Sequence[str]) -> np.ndarray:
    """``values`` as a finite (N, len(variables)) float array, or a ValueError saying why."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if values.shape[1] != len(variables):
        raise BadInput(
            f"values: expected {len(variables)} columns ({', '.join(variables)}),"
            f" got {values.shape[1]}"
        )
    if not np.all(np.isfinite(values)):
        raise BadInput("values: must be finite")
    return values


class BatchEvaluator(Evaluator):
    """Evaluate designs that differ in ``variables`` (plant or controller parameter names).

    Parameters
    ----------
    kind, structure, params, controller:
        The design's fixed part; ``variables`` overwrite entries of the parameter vector.
    load:
        Also compute the load metrics ``<output>.<key>`` of :data:`.load.LOAD_KEYS` (dynamic
        stiffness [N/m], :func:`.load.band_minimum`); off by default (not in the contract).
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
        self._maps: dict[tuple[int, int], object] = {}
        self._patterns: dict[int, list] = {}

    @property
    def keys(self) -> tuple[str, ...]:
        """The keys :meth:`evaluate` returns with its default options."""
        names = {s.name for s in self.model.outputs}
        keys = evaluator_keys(self.outputs, [k for s, k in USAGE.items() if s in names])
        if self.load:
            keys += tuple(f"{o}.{k}" for o in self.outputs for k in LOAD_KEYS)
        return keys

    def parameter_matrix(self, values: np.ndarray) -> np.ndarray:
        """The model's parameter vector per row of ``values``: (n_parameters, N)."""
        values = value_matrix(values, self.variables)
        p = np.repeat(self.base[:, None], values.shape[0], axis=1)
        p[self.index, :] = values.T
        return p

    def _matrices(self, model: LinearModel, p: np.ndarray) -> list[np.ndarray]:
        n = p.shape[1]
        key = (id(model), n)
        if key not in self._maps:
            self._maps[key] = model.abcd.map(n)
        patterns = self._patterns.setdefault(id(model), sparsity_patterns(model.abcd))
        return [
            stack_sparse(m, n, pat) for m, pat in zip(self._maps[key](p), patterns, strict=True)
        ]

    @one_blas_thread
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
    ) -> dict[str, np.ndarray]:
        """Metrics of every row of ``values`` (N × len(variables)), as named arrays.

        ``usage_frequency_hz`` maps a chunk's frequency metrics to the pilot sine's frequency
        [Hz] per row (default: each row's rotor bandwidth); it sees one chunk at a time.

        Keys: ``stable``, ``max_real_pole``, ``<output>.<metric>`` for the frequency metrics of
        x_i -> x_p and x_R (``dc_gain``, ``bandwidth_hz``, ``upper_bandwidth_hz``, ``peak_db``,
        ``peak_hz``, ``has_peak``, ``phase_deg``), ``phase_margin_deg``, and ``sine.<usage>``
        (spool opening, flow in L/min, travels) for a pilot sine at the rotor bandwidth.
        Unstable samples have nan metrics.
        """
        values = np.atleast_2d(np.asarray(values, dtype=float))
        parts = [
            self._evaluate_chunk(
                values[i : i + chunk],
                margins,
                usage,
                usage_amplitude_m,
                phase_frequency_hz,
                usage_frequency_hz,
            )
            for i in range(0, values.shape[0], chunk)
        ]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _evaluate_chunk(
        self,
        values: np.ndarray,
        margins: bool,
        usage: bool,
        amplitude: float,
        phase_hz: float,
        usage_hz: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        p = self.parameter_matrix(values)
        a, b, c, d = self._matrices(self.model, p)
        out_names = [s.name for s in self.model.outputs]
        i_x = [s.name for s in self.model.inputs].index("x_i")
        result: dict[str, np.ndarray] = {}
        modal = ModalStack(a)
        stable = modal.stable
        result["stable"] = stable
        result["max_real_pole"] = modal.max_real_pole
        for output in self.outputs:
            o = out_names.index(output)
            bo, co, do = b[:, :, i_x], c[:, o, :], d[:, o, i_x]
            fm, _ = channel_metrics(modal, bo, co, do)
            for key in REGISTRY.channel_keys:
                result[f"{output}.{key}"] = fm[key]
            r = modal.residues(bo, co)
            phase = phase_from_dc(modal, r, bo, co, do, fm["dc_gain"], phase_hz)
            result[f"{output}.phase_deg"] = np.where(stable, phase, np.nan)
        if usage:
            f_b = result[f"{self.rotor_output}.bandwidth_hz"]
            if usage_hz is not None:
                f_b = np.asarray(usage_hz(result), dtype=float)
            result.update(self._usage(modal, b, c, d, stable & np.isfinite(f_b), f_b, amplitude))
        if margins:
            result["phase_margin_deg"] = self._phase_margin(p, modal, stable)
        if self.load:
            result.update(self._load(modal, b, c, d))
        return result

    def _load(
        self, modal: ModalStack, b: np.ndarray, c: np.ndarray, d: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The load metrics (:mod:`.load`) of every position output; nan where unstable."""
        out_names = [s.name for s in self.model.outputs]
        i_f = [s.name for s in self.model.inputs].index("F_ext")
        stable = modal.stable
        result = {}
        for output in self.outputs:
            o = out_names.index(output)
            bo, co, do = b[:, :, i_f], c[:, o, :], d[:, o, i_f]
            r = modal.residues(bo, co)

            def stiffness(f_hz, r=r, bo=bo, co=co, do=do):
                with np.errstate(divide="ignore"):
                    return 1.0 / np.abs(modal.response(r, bo, co, do, 2 * np.pi * f_hz))

            k_min, _ = band_minimum(stiffness, bo.shape[0])
            named = np.tile(np.asarray(LOAD_FREQUENCIES_HZ, float), (bo.shape[0], 1))
            at = stiffness(named)
            for key, value in zip(LOAD_KEYS, (k_min, *at.T), strict=True):
                result[f"{output}.{key}"] = np.where(stable, value, np.nan)
        return result

    @one_blas_thread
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
        values = np.atleast_2d(np.asarray(values, dtype=float))
        frequency_hz = np.broadcast_to(np.asarray(frequency_hz, float), values.shape[:1])
        parts = []
        for i in range(0, values.shape[0], chunk):
            a, b, c, d = self._matrices(self.model, self.parameter_matrix(values[i : i + chunk]))
            modal = ModalStack(a)
            f = frequency_hz[i : i + chunk]
            ok = modal.stable & np.isfinite(f)
            parts.append(self._usage(modal, b, c, d, ok, f, amplitude_m))
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _usage(
        self,
        modal: ModalStack,
        b: np.ndarray,
        c: np.ndarray,
        d: np.ndarray,
        ok: np.ndarray,
        f_hz: np.ndarray,
        amplitude: float,
    ) -> dict[str, np.ndarray]:
        out_names = [s.name for s in self.model.outputs]
        i_x = [s.name for s in self.model.inputs].index("x_i")
        w = 2 * np.pi * np.where(ok, f_hz, 1.0)
        result = {}
        for signal, key in USAGE.items():
            if signal not in out_names:
                continue
            o = out_names.index(signal)
            bo, co, do = b[:, :, i_x], c[:, o, :], d[:, o, i_x]
            g = np.abs(modal.response(modal.residues(bo, co), bo, co, do, w)) * amplitude
            if signal == "Q_L":
                g = g * M3_PER_S_TO_L_PER_MIN
            result[f"sine.{key}"] = np.where(ok, g, np.nan)
        return result

    @one_blas_thread
    def phase_margin(self, values: np.ndarray, *, chunk: int = 4096) -> np.ndarray:
        """``phase_margin_deg`` of every row of ``values`` alone, without the other metrics.

        The numbers of :meth:`evaluate`: the smallest phase margin over the gain crossovers of
        the loop broken at the valve [deg]; nan for unstable rows (:mod:`.stability`). The
        sweep's fast engine falls back to it when its closed loop is not the valve loop closed.
        """
        values = np.atleast_2d(np.asarray(values, dtype=float))
        parts = []
        for i in range(0, values.shape[0], chunk):
            p = self.parameter_matrix(values[i : i + chunk])
            a, *_ = self._matrices(self.model, p)
            modal = ModalStack(a)
            parts.append(self._phase_margin(p, modal, modal.stable))
        return np.concatenate(parts)

    def _phase_margin(self, p: np.ndarray, closed: ModalStack, stable: np.ndarray) -> np.ndarray:
        """Smallest phase margin over the gain crossovers of L = −x_v_cmd/x_v_break [deg].

        Closing the break gives the closed loop A (no feedthrough from x_v_break to x_v_cmd),
        so with T = c_cmd (sI − A)⁻¹ b_brk, L = −T/(1 + T) and |L| = 1 exactly where
        Re T(jω) = −1/2: a real rational function of ω² with the closed loop's poles, whose
        crossings are all bracketed with certified bounds (:mod:`.modal`) — no grid can
        miss a pair of crossovers. Samples the certified path cannot settle are computed
        exactly with :func:`swashlab.design.analysis.metrics.loop_margins`.
        """
        a_b, b_b, c_b, d_b = self._matrices(self.broken, p)
        o = [s.name for s in self.broken.outputs].index("x_v_cmd")
        i = [s.name for s in self.broken.inputs].index("x_v_break")
        b_brk, c_cmd, d_cmd = b_b[:, :, i], c_b[:, o, :], d_b[:, o, i]
        n = p.shape[1]
        margins = np.full(n, np.nan)
        identity = np.all(d_cmd == 0.0) and np.allclose(
            a_b + b_brk[:, :, None] * c_cmd[:, None, :],
            closed.a,
            rtol=1e-12,
            atol=1e-12 * np.abs(a_b).max(),
        )
        fast = (closed.modal_ok if identity else np.zeros(n, dtype=bool)) & stable
        exact = list(np.flatnonzero(~fast & stable))  # unstable samples have no margin: nan
        if fast.any():
            idx = np.flatnonzero(fast)
            r = closed.residues(b_brk, c_cmd, idx)
            value, failed = phase_margins_from_t(closed.lam[idx], r, np.zeros(idx.size))
            margins[idx] = value
            exact += list(idx[failed])
        for k in exact:
            margins[k] = metrics.loop_margins(
                a_b[k], -b_brk[k], c_cmd[k], -d_cmd[k]
            ).phase_margin_deg
        return margins
