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

import math
from collections.abc import Callable, Sequence

import numpy as np

from swashlab.design.analysis.batch_metrics import batch_frequency_metrics
from swashlab.design.analysis.modal import direct_response, phase_margins_from_t
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters
from swashlab.models.plants import PlantKind

__all__ = ["BatchEvaluator", "value_matrix", "variable_index"]

L_PER_MIN = 6e4
USAGE = {
    "x_v": "spool_opening_m",
    "Q_L": "flow_l_per_min",
    "x_p": "piston_travel_m",
    "x_SCA": "sca_travel_m",
    "x_fbact": "feedback_actuator_travel_m",
}


def stack_sparse(
    matrix, n_samples: int, pattern: tuple[np.ndarray, np.ndarray, tuple]
) -> np.ndarray:
    """casadi's map horzcats the N results: (r, N·c) sparse -> (N, r, c) dense.

    Reading the nonzeros and scattering them by the single function's sparsity pattern is
    ~10x faster than converting the dense DM (which dominated for 1e5 samples).
    """
    rows, cols, shape = pattern
    out = np.zeros((n_samples, *shape))
    out[:, rows, cols] = np.asarray(matrix.nonzeros()).reshape(n_samples, rows.size)
    return out


def sparsity_patterns(function) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """(rows, cols, shape) of every output of a casadi Function, for :func:`stack_sparse`."""
    patterns = []
    for i in range(function.n_out()):
        sparsity = function.sparsity_out(i)
        r, c = sparsity.get_triplet()
        patterns.append((np.asarray(r, dtype=int), np.asarray(c, dtype=int), sparsity.shape))
    return patterns


MODAL_COND_MAX = 1e8


class _Modal:
    """Eigen-decomposition of a stack of A matrices, to evaluate G(jw) = d + Σ r/(jw − λ).

    Samples whose eigenvector matrix is ill conditioned (near-defective A) are evaluated by
    direct solves instead, so every value is accurate to ~1e-12 relative.
    """

    def __init__(self, a: np.ndarray) -> None:
        self.a = a
        self.lam, self.v = np.linalg.eig(a)
        self.w = np.linalg.inv(self.v)
        cond = np.linalg.norm(self.v, axis=(1, 2)) * np.linalg.norm(self.w, axis=(1, 2))
        self.direct = ~(cond < MODAL_COND_MAX)

    def residues(self, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ijk->ik", c, self.v) * np.einsum("ijk,ik->ij", self.w, b)

    def response(self, b, c, d, w: np.ndarray, residues=None) -> np.ndarray:
        """G(jw) for w of shape (N,) or (N, m), rad/s."""
        r = self.residues(b, c) if residues is None else residues
        w2 = w if w.ndim == 2 else w[:, None]
        g = d[:, None] + np.sum(
            r[:, None, :] / (1j * w2[:, :, None] - self.lam[:, None, :]), axis=2
        )
        if np.any(self.direct):
            idx = np.flatnonzero(self.direct)
            for j in range(w2.shape[1]):
                g[idx, j] = direct_response(self.a[idx], b[idx], c[idx], d[idx], w2[idx, j])
        return g if w.ndim == 2 else g[:, 0]


def variable_index(parameter_names: Sequence[str], variables: Sequence[str]) -> np.ndarray:
    """Positions of ``variables`` in a model's parameter vector; names the first unknown one."""
    unknown = [v for v in variables if v not in parameter_names]
    if unknown:
        raise ValueError(f"design variable {unknown[0]}: not a parameter of the model")
    return np.array([list(parameter_names).index(v) for v in variables], dtype=int)


def value_matrix(values: np.ndarray, variables: Sequence[str]) -> np.ndarray:
    """``values`` as a finite (N, len(variables)) float array, or a ValueError saying why."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if values.shape[1] != len(variables):
        raise ValueError(
            f"values: expected {len(variables)} columns ({', '.join(variables)}),"
            f" got {values.shape[1]}"
        )
    if not np.all(np.isfinite(values)):
        raise ValueError("values: must be finite")
    return values


class BatchEvaluator:
    """Evaluate designs that differ in ``variables`` (plant or controller parameter names).

    Parameters
    ----------
    kind, structure, params, controller:
        The design's fixed part; ``variables`` overwrite entries of the parameter vector.
    """

    def __init__(
        self,
        kind: PlantKind,
        structure: ControllerStructure,
        params: PlantParameters,
        controller: ControllerParameters,
        variables: Sequence[str],
    ) -> None:
        self.kind = kind
        self.model = controlled_linear_model(kind, structure)
        self.broken = controlled_linear_model(kind, structure, break_at_valve=True)
        self.variables = tuple(variables)
        self.index = variable_index(self.model.parameter_names, variables)
        self.base = self.model.parameter_vector(params, controller.vector())
        self.outputs = ("x_p",) if kind == "1mass" else ("x_p", "x_R")
        self.rotor_output = self.outputs[-1]
        self._maps: dict[tuple[int, int], object] = {}
        self._patterns: dict[int, list] = {}

    def parameter_matrix(self, values: np.ndarray) -> np.ndarray:
        values = value_matrix(values, self.variables)
        p = np.repeat(self.base[:, None], values.shape[0], axis=1)
        p[self.index, :] = values.T
        return p

    def _matrices(self, model, p: np.ndarray):
        n = p.shape[1]
        key = (id(model), n)
        if key not in self._maps:
            self._maps[key] = model.abcd.map(n)
        patterns = self._patterns.setdefault(id(model), sparsity_patterns(model.abcd))
        return [
            stack_sparse(m, n, pat) for m, pat in zip(self._maps[key](p), patterns, strict=True)
        ]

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

    def _evaluate_chunk(self, values, margins, usage, amplitude, phase_hz, usage_hz=None):
        p = self.parameter_matrix(values)
        a, b, c, d = self._matrices(self.model, p)
        out_names = [s.name for s in self.model.outputs]
        i_x = [s.name for s in self.model.inputs].index("x_i")
        result: dict[str, np.ndarray] = {}
        stable = None
        modal = _Modal(a)
        for output in self.outputs:
            o = out_names.index(output)
            fm = batch_frequency_metrics(a, b[:, :, i_x], c[:, o, :], d[:, o, i_x])
            stable = fm.stable if stable is None else stable
            result["stable"] = fm.stable
            result["max_real_pole"] = fm.max_real_pole
            for key in (
                "dc_gain",
                "bandwidth_hz",
                "upper_bandwidth_hz",
                "peak_db",
                "peak_hz",
                "has_peak",
            ):
                result[f"{output}.{key}"] = np.asarray(getattr(fm, key))
            phase = self._phase_from_dc(
                modal, b[:, :, i_x], c[:, o, :], d[:, o, i_x], fm.dc_gain, phase_hz
            )
            result[f"{output}.phase_deg"] = np.where(stable, phase, np.nan)
        if usage:
            f_b = result[f"{self.rotor_output}.bandwidth_hz"]
            if usage_hz is not None:
                f_b = np.asarray(usage_hz(result), dtype=float)
            result.update(self._usage(modal, b, c, d, stable & np.isfinite(f_b), f_b, amplitude))
        if margins:
            result["phase_margin_deg"] = self._phase_margin(p, modal, stable)
        return result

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
            modal = _Modal(a)
            f = frequency_hz[i : i + chunk]
            stable = np.max(modal.lam.real, axis=1) < 0
            parts.append(self._usage(modal, b, c, d, stable & np.isfinite(f), f, amplitude_m))
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _usage(self, modal, b, c, d, ok, f_hz, amplitude) -> dict[str, np.ndarray]:
        out_names = [s.name for s in self.model.outputs]
        i_x = [s.name for s in self.model.inputs].index("x_i")
        w = 2 * np.pi * np.where(ok, f_hz, 1.0)
        result = {}
        for signal, key in USAGE.items():
            if signal not in out_names:
                continue
            o = out_names.index(signal)
            g = np.abs(modal.response(b[:, :, i_x], c[:, o, :], d[:, o, i_x], w)) * amplitude
            if signal == "Q_L":
                g = g * L_PER_MIN
            result[f"sine.{key}"] = np.where(ok, g, np.nan)
        return result

    def phase_margin(self, values: np.ndarray, *, chunk: int = 4096) -> np.ndarray:
        """``phase_margin_deg`` of every row of ``values`` alone, without the other metrics.

        The numbers of :meth:`evaluate`: the smallest phase margin over the gain crossovers of
        the loop broken at the valve [deg]; nan for unstable rows (the stability test of
        :mod:`.metrics`). The sweep's fast engine falls back to it when its closed loop is not
        the valve loop closed.
        """
        from swashlab.design.analysis import metrics

        values = np.atleast_2d(np.asarray(values, dtype=float))
        parts = []
        for i in range(0, values.shape[0], chunk):
            p = self.parameter_matrix(values[i : i + chunk])
            a, *_ = self._matrices(self.model, p)
            modal = _Modal(a)
            lam = modal.lam
            stable = lam.real.max(axis=1) < -metrics.STABILITY_RTOL * np.abs(lam).max(axis=1)
            parts.append(self._phase_margin(p, modal, stable))
        return np.concatenate(parts)

    @staticmethod
    def _phase_from_dc(modal, b, c, d, dc, f_hz) -> np.ndarray:
        """Phase at f_hz re the DC sign [deg], continuous from DC (unwrapped on a log grid)."""
        n = b.shape[0]
        grid = np.tile(2 * np.pi * np.logspace(-3, math.log10(f_hz), 80), (n, 1))
        sign = np.where(np.isfinite(dc) & (dc != 0), np.sign(dc), 1.0)  # nan rows are masked
        g = modal.response(b, c, d, grid) * sign[:, None]
        return np.degrees(np.unwrap(np.angle(g), axis=1)[:, -1])

    def _phase_margin(self, p: np.ndarray, closed: _Modal, stable: np.ndarray) -> np.ndarray:
        """Smallest phase margin over the gain crossovers of L = −x_v_cmd/x_v_break [deg].

        Closing the break gives the closed loop A (no feedthrough from x_v_break to x_v_cmd),
        so with T = c_cmd (sI − A)⁻¹ b_brk, L = −T/(1 + T) and |L| = 1 exactly where
        Re T(jω) = −1/2: a real rational function of ω² with the closed loop's poles, whose
        crossings are all bracketed with certified bounds (:mod:`.modal`) — no grid can
        miss a pair of crossovers. Samples the certified path cannot settle are computed
        exactly with :func:`swashlab.design.analysis.metrics.loop_margins`.
        """
        from swashlab.design.analysis import metrics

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
        fast = (~closed.direct if identity else np.zeros(n, dtype=bool)) & stable
        exact = list(np.flatnonzero(~fast & stable))  # unstable samples have no margin: nan
        if fast.any():
            idx = np.flatnonzero(fast)
            r = np.einsum("ij,ijk->ik", c_cmd[idx], closed.v[idx]) * np.einsum(
                "ijk,ik->ij", closed.w[idx], b_brk[idx]
            )
            value, failed = phase_margins_from_t(closed.lam[idx], r, np.zeros(idx.size))
            margins[idx] = value
            exact += list(idx[failed])
        for k in exact:
            margins[k] = metrics.loop_margins(
                a_b[k], -b_brk[k], c_cmd[k], -d_cmd[k]
            ).phase_margin_deg
        return margins
