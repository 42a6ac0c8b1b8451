"""The fast sweep engine: compiled matrices and one eigen-decomposition per sample."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.analysis.batch import BatchEvaluator, value_matrix, variable_index
from swashlab.design.analysis.batch_metrics import channel_metrics
from swashlab.design.analysis.compiled import batch_function
from swashlab.design.analysis.contract import Evaluator
from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.modal import ModalStack, dc_gain, phase_from_dc, phase_margins_from_t
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.robustness.sweep.channels import CHANNEL_KEYS
from swashlab.models.plants import rotor_output
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = ["SweepEvaluator", "UsageFrequency"]

UsageFrequency = np.ndarray | Callable[[dict[str, np.ndarray]], np.ndarray] | None
"""The usage sine's frequency per row [Hz]: an array, a function of a chunk's metrics, or None."""


class SweepEvaluator(Evaluator):
    """Sweep metrics of one design at many values of ``variables``, one eig per sample.

    Keys (as :class:`~swashlab.design.analysis.batch.BatchEvaluator`): ``stable``,
    ``max_real_pole``,
    ``x_R.<dc_gain|bandwidth_hz|upper_bandwidth_hz|peak_db|peak_hz|has_peak>`` (and ``x_p.*``
    when ``channels`` asks), ``<output>.phase_deg`` for ``phase`` outputs,
    ``phase_margin_deg``, ``sine.*`` usage. ``seconds`` accumulates the time spent on the
    matrices and on the metrics.
    """

    def __init__(
        self,
        design: Design,
        variables: Sequence[str],
        *,
        channels: Sequence[str] = ("x_R",),
        phase: Sequence[str] = (),
        usage: bool = True,
        usage_frequency_hz: float | None = None,
        margins: bool = True,
        compile: bool = True,
    ) -> None:
        import casadi as ca

        self.design = design
        self.model = controlled_linear_model(design.kind, design.structure)
        self.broken = controlled_linear_model(design.kind, design.structure, break_at_valve=True)
        self.variables = tuple(variables)
        self.index = variable_index(self.model.parameter_names, variables)
        self.base = self.model.parameter_vector(design.params, design.controller.vector())
        self.rotor = rotor_output(design.kind)
        self.channels = tuple(dict.fromkeys((self.rotor, *channels)))
        self.phase = tuple(phase)
        self.usage_frequency_hz = usage_frequency_hz
        out_names = [s.name for s in self.model.outputs]
        self.usage = {s: k for s, k in REGISTRY.usage.items() if s in out_names} if usage else {}
        self.margins = margins
        rows = list(dict.fromkeys((*self.channels, *self.phase, *self.usage)))
        self.rows = {name: i for i, name in enumerate(rows)}
        self.n = self.model.abcd.size_out(0)[0]

        # one function: values of the variables -> every matrix entry the metrics need
        v = ca.SX.sym("v", len(self.variables))
        entries = [ca.SX(float(x)) for x in self.base]
        for j, i in enumerate(self.index):
            entries[i] = v[j]
        p = ca.vertcat(*entries)
        a, b, c, d = self.model.abcd(p)
        i_x = [s.name for s in self.model.inputs].index("x_i")
        o = [out_names.index(r) for r in rows]
        parts = {
            "A": ca.vec(a.T),
            "b": b[:, i_x],
            "C": ca.vec(c[o, :].T),
            "d": d[o, i_x],
        }
        _, bo, co, do = self.broken.abcd(p)
        i_brk = [s.name for s in self.broken.inputs].index("x_v_break")
        o_cmd = [s.name for s in self.broken.outputs].index("x_v_cmd")
        parts |= {"b_brk": bo[:, i_brk], "c_cmd": co[o_cmd, :].T, "d_cmd": do[o_cmd, i_brk]}
        self._layout: dict[str, slice] = {}
        start = 0
        for key, expr in parts.items():
            self._layout[key] = slice(start, start + expr.numel())
            start += expr.numel()
        fn = ca.Function("swashlab_sweep", [v], [ca.densify(ca.vertcat(*parts.values()))])
        self.function = batch_function(fn, compile=compile, check=self.base[self.index])
        self.seconds = {"matrices": 0.0, "metrics": 0.0}
        self._lock = threading.Lock()
        self._local = threading.local()
        self.fallbacks = {"exact_phase_margin": 0, "robust_channel": 0}
        self._margin_via_closed_loop = self._closed_loop_identity()
        self._batch = None

    @property
    def compiled(self) -> bool:
        """Whether the matrices come from compiled C (else the CasADi virtual machine)."""
        return self.function.compiled

    @property
    def last_fallbacks(self) -> dict[str, int]:
        """:attr:`fallbacks` of this thread's latest :meth:`evaluate` call alone."""
        return dict(getattr(self._local, "fallbacks", dict.fromkeys(self.fallbacks, 0)))

    def _fell_back(self, key: str, count: int) -> None:
        with self._lock:
            self.fallbacks[key] += count
        local = getattr(self._local, "fallbacks", None)
        if local is not None:
            local[key] += count

    @property
    def keys(self) -> tuple[str, ...]:
        """The keys of :meth:`evaluate`'s dict, in order."""
        keys = ["stable", "max_real_pole"]
        for ch in self.channels:
            keys += [f"{ch}.{k}" for k in CHANNEL_KEYS]
        keys += [f"{o}.phase_deg" for o in self.phase]
        if self.margins:
            keys.append("phase_margin_deg")
        keys += [f"sine.{k}" for k in self.usage.values()]
        return tuple(keys)

    def matrices(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The closed loop's A, b (x_i), C/d rows, and the loop-break vectors, per sample."""
        values = value_matrix(values, self.variables)
        y = self.function(values)
        N, n, m = y.shape[0], self.n, len(self.rows)
        lay = self._layout
        return {
            "A": y[:, lay["A"]].reshape(N, n, n),
            "b": y[:, lay["b"]],
            "C": y[:, lay["C"]].reshape(N, m, n),
            "d": y[:, lay["d"]],
            "b_brk": y[:, lay["b_brk"]],
            "c_cmd": y[:, lay["c_cmd"]],
            "d_cmd": y[:, lay["d_cmd"]][:, 0],
        }

    @one_blas_thread
    def evaluate(
        self,
        values: np.ndarray,
        *,
        chunk: int = 4096,
        usage_frequency_hz: UsageFrequency = None,
    ) -> dict[str, np.ndarray]:
        """Metrics of every row of ``values`` (N × len(variables)).

        ``usage_frequency_hz`` sets the pilot sine of the ``sine.*`` usage per row [Hz]: an
        array (N,) or, as :meth:`BatchEvaluator.evaluate`'s, a function of a chunk's metrics;
        default the constructor's fixed frequency, else each row's rotor bandwidth.
        """
        values = np.atleast_2d(np.asarray(values, dtype=float))
        per_row = usage_frequency_hz
        if per_row is not None and not callable(per_row):
            per_row = np.broadcast_to(np.asarray(per_row, dtype=float), values.shape[:1])
        self._local.fallbacks = dict.fromkeys(self.fallbacks, 0)
        parts = []
        for i in range(0, values.shape[0], chunk):
            t0 = time.perf_counter()
            mats = self.matrices(values[i : i + chunk])
            t1 = time.perf_counter()
            if per_row is None:
                parts.append(self.metrics(mats, values[i : i + chunk]))
            else:
                f_usage = per_row[i : i + chunk] if isinstance(per_row, np.ndarray) else per_row
                parts.append(self.metrics(mats, values[i : i + chunk], usage_frequency_hz=f_usage))
            with self._lock:
                self.seconds["matrices"] += t1 - t0
                self.seconds["metrics"] += time.perf_counter() - t1
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _closed_loop_identity(self) -> bool:
        """Is A = A_open + b_brk c_cmd/(1 − d_cmd) (the loop closed at the valve)?"""
        m = self.matrices(self.base[self.index][None, :])
        ao, *_ = (np.array(x, dtype=float) for x in self.broken.abcd(self.base))
        d = m["d_cmd"][0]
        if abs(1.0 - d) < 1e-9:
            return False
        closed = ao + np.outer(m["b_brk"][0], m["c_cmd"][0]) / (1.0 - d)
        return bool(np.allclose(closed, m["A"][0], rtol=1e-12, atol=1e-12 * np.abs(ao).max()))

    # --- metrics ----------------------------------------------------------------------------
    def metrics(
        self,
        m: dict[str, np.ndarray],
        values: np.ndarray,
        *,
        usage_frequency_hz: UsageFrequency = None,
    ) -> dict[str, np.ndarray]:
        """Metrics from the matrices of :meth:`matrices` (``values``: the rows they came from);
        ``usage_frequency_hz`` as in :meth:`evaluate`, for these rows."""
        clock = [time.perf_counter()]

        def lap(key: str) -> None:
            clock.append(time.perf_counter())
            with self._lock:
                self.seconds[key] = self.seconds.get(key, 0.0) + clock[-1] - clock[-2]

        A, b = m["A"], m["b"]
        modal = ModalStack(A)
        stable = modal.stable
        residues = modal.residues(b, m["C"])  # every output row at once
        out: dict[str, np.ndarray] = {"stable": stable, "max_real_pole": modal.max_real_pole}
        lap("eig")
        for ch in self.channels:
            row = self.rows[ch]
            fm, robust = channel_metrics(
                modal, b, m["C"][:, row, :], m["d"][:, row], r=residues[:, row, :]
            )
            for key in CHANNEL_KEYS:
                out[f"{ch}.{key}"] = fm[key]
            self._fell_back("robust_channel", robust.size)
        for o in self.phase:
            row = self.rows[o]
            c, d = m["C"][:, row, :], m["d"][:, row]
            dc = out[f"{o}.dc_gain"] if f"{o}.dc_gain" in out else dc_gain(A, b, c, d)
            phase = phase_from_dc(modal, residues[:, row, :], b, c, d, dc)
            out[f"{o}.phase_deg"] = np.where(stable, phase, np.nan)
        lap("channels")
        if self.margins:
            out["phase_margin_deg"] = self._phase_margin(m, values, modal)
            lap("phase_margin")
        if self.usage:
            f_b = out[f"{self.rotor}.bandwidth_hz"]
            if callable(usage_frequency_hz):
                f_b = np.asarray(usage_frequency_hz(out), dtype=float)
            elif usage_frequency_hz is not None:
                f_b = np.asarray(usage_frequency_hz, dtype=float)
            elif self.usage_frequency_hz is not None:
                f_b = np.full_like(f_b, self.usage_frequency_hz)
            ok = stable & np.isfinite(f_b)
            w = 2 * np.pi * np.where(ok, f_b, 1.0)
            for signal in self.usage:
                row = self.rows[signal]
                g = modal.response(residues[:, row, :], b, m["C"][:, row, :], m["d"][:, row], w)
                g = np.abs(g) * 0.01
                if signal == "Q_L":
                    g = g * M3_PER_S_TO_L_PER_MIN
                out[f"sine.{self.usage[signal]}"] = np.where(ok, g, np.nan)
            lap("usage")
        return out

    def _phase_margin(
        self, m: dict[str, np.ndarray], values: np.ndarray, modal: ModalStack
    ) -> np.ndarray:
        """Phase margin of L = −x_v_cmd/x_v_break from the closed loop's modal form.

        With T = c_cmd (sI − A)⁻¹ b_brk/(1 − d)² + d/(1 − d), the closed-loop transfer from a
        disturbance at the break to x_v_cmd, L = −T/(1 + T); so |L| = 1 exactly where
        Re T(jω) = −1/2, a real rational function of ω² with the closed loop's poles, whose
        crossings :func:`phase_margins_from_t` brackets with certified bounds and refines.
        """
        N = values.shape[0]
        pm = np.full(N, np.nan)
        stable, modal_ok = modal.stable, modal.modal_ok
        if not self._margin_via_closed_loop:
            return np.where(stable, self._batch_margin(values), np.nan)
        g = 1.0 / (1.0 - m["d_cmd"])
        dd = m["d_cmd"] * g
        fast = stable & modal_ok
        exact = list(np.flatnonzero(stable & ~modal_ok))
        if fast.any():
            every = bool(fast.all())
            sel = slice(None) if every else np.flatnonzero(fast)
            r = modal.residues(m["b_brk"], m["c_cmd"][:, None, :], sel)[:, 0, :]
            r = r * (g[sel] ** 2)[:, None]
            value, failed = phase_margins_from_t(modal.lam[sel], r, dd[sel])
            pm[sel] = value
            exact += list(np.arange(N)[sel][failed])
        for i in exact:
            pm[i] = self._exact_margin(values[i])
        self._fell_back("exact_phase_margin", len(exact))
        return pm

    def _exact_margin(self, row: np.ndarray) -> float:
        p = self.base.copy()
        p[self.index] = row
        a, b, c, d = (np.array(x, dtype=float) for x in self.broken.abcd(p))
        o = [s.name for s in self.broken.outputs].index("x_v_cmd")
        i = [s.name for s in self.broken.inputs].index("x_v_break")
        return metrics.loop_margins(a, -b[:, i], c[o, :], -d[o, i]).phase_margin_deg

    def _batch_margin(self, values: np.ndarray) -> np.ndarray:
        if self._batch is None:
            d = self.design
            self._batch = BatchEvaluator(
                d.kind, d.structure, d.params, d.controller, self.variables
            )
        return self._batch.phase_margin(values)
