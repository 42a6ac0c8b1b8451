"""The fast evaluator: compiled closed-loop matrices and one eigen-decomposition per row.

One compiled C function per model structure (:func:`loop_function`, cached) maps the model's
whole parameter vector (plant and controller values, SI) to every matrix entry the metrics
need, so the same function serves every design, every plant sample and every sweep of that
structure: nothing about the parameter values is baked in. :class:`SweepEvaluator` decomposes
each row's closed loop once (:class:`~.modal.ModalStack`) and shares it between the channel
metrics, the phase, the phase margin (closed-loop identity), the usage amplitudes and the load
metrics. :class:`~.batch.BatchEvaluator` and the sweep engine both evaluate through it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.analysis.batch_metrics import channel_metrics
from swashlab.design.analysis.compiled import BatchFunction, batch_function
from swashlab.design.analysis.contract import Evaluator
from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.load import LOAD_FREQUENCIES_HZ, LOAD_KEYS, band_minimum
from swashlab.design.analysis.modal import ModalStack, dc_gain, phase_from_dc, phase_margins_from_t
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis
from swashlab.models.errors import BadInput
from swashlab.models.plants import PlantKind, rotor_output
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "LoopFunction",
    "SweepEvaluator",
    "UsageFrequency",
    "loop_function",
    "value_matrix",
    "variable_index",
]

UsageFrequency = np.ndarray | Callable[[dict[str, np.ndarray]], np.ndarray] | None
"""The usage sine's frequency per row [Hz]: an array, a function of a chunk's metrics, or None."""


@dataclass(frozen=True)
class LoopFunction:
    """A compiled map: parameter-vector rows (N × n_parameters) -> packed matrix entries.

    ``layout`` names the slices of a row of the result: ``A`` (n·n, row-major), ``b`` (the x_i
    column), ``C``/``d`` (the ``rows`` outputs), ``b_brk``/``c_cmd``/``d_cmd`` (the loop broken
    at the valve) and, with ``load``, ``b_load``/``d_load`` (the F_ext column and feedthrough).
    """

    function: BatchFunction
    layout: dict[str, slice]
    n: int
    rows: tuple[str, ...]


@cache
def loop_function(
    kind: PlantKind,
    structure: ControllerStructure,
    rows: tuple[str, ...],
    load: bool = False,
    compile: bool = True,
) -> LoopFunction:
    """The (cached) :class:`LoopFunction` of a model structure for the output ``rows``."""
    import casadi as ca

    model = controlled_linear_model(kind, structure)
    broken = controlled_linear_model(kind, structure, break_at_valve=True)
    p = ca.SX.sym("p", len(model.parameter_names))
    a, b, c, d = model.abcd(p)
    out_names = [s.name for s in model.outputs]
    in_names = [s.name for s in model.inputs]
    i_x = in_names.index("x_i")
    o = [out_names.index(r) for r in rows]
    parts = {"A": ca.vec(a.T), "b": b[:, i_x], "C": ca.vec(c[o, :].T), "d": d[o, i_x]}
    _, bo, co, do = broken.abcd(p)
    i_brk = [s.name for s in broken.inputs].index("x_v_break")
    o_cmd = [s.name for s in broken.outputs].index("x_v_cmd")
    parts |= {"b_brk": bo[:, i_brk], "c_cmd": co[o_cmd, :].T, "d_cmd": do[o_cmd, i_brk]}
    if load:
        i_f = in_names.index("F_ext")
        parts |= {"b_load": b[:, i_f], "d_load": d[o, i_f]}
    layout: dict[str, slice] = {}
    start = 0
    for key, expr in parts.items():
        layout[key] = slice(start, start + expr.numel())
        start += expr.numel()
    fn = ca.Function("swashlab_loop", [p], [ca.densify(ca.vertcat(*parts.values()))])
    check = model.parameter_vector(thesis(), ControllerParameters.default().vector())
    n = model.abcd.size_out(0)[0]
    return LoopFunction(batch_function(fn, compile=compile, check=check), layout, n, rows)


def variable_index(parameter_names: Sequence[str], variables: Sequence[str]) -> np.ndarray:
    """Positions of ``variables`` in a model's parameter vector; names the first unknown one."""
    unknown = [v for v in variables if v not in parameter_names]
    if unknown:
        raise BadInput(f"design variable {unknown[0]}: not a parameter of the model")
    return np.array([list(parameter_names).index(v) for v in variables], dtype=int)


def value_matrix(values: np.ndarray, variables: Sequence[str]) -> np.ndarray:
    """``values`` as a finite (N, len(variables)) float array, or a BadInput saying why."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if values.shape[1] != len(variables):
        raise BadInput(
            f"values: expected {len(variables)} columns ({', '.join(variables)}),"
            f" got {values.shape[1]}"
        )
    if not np.all(np.isfinite(values)):
        raise BadInput("values: must be finite")
    return values


class SweepEvaluator(Evaluator):
    """Metrics of one design at many values of ``variables``, one eig per row.

    Keys (as :class:`~swashlab.design.analysis.batch.BatchEvaluator`): ``stable``,
    ``max_real_pole``,
    ``x_R.<dc_gain|bandwidth_hz|upper_bandwidth_hz|peak_db|peak_hz|has_peak>`` (and ``x_p.*``
    when ``channels`` asks), ``<output>.phase_deg`` at ``phase_frequency_hz`` for ``phase``
    outputs, ``phase_margin_deg``, ``sine.*`` usage for a pilot sine of ``usage_amplitude_m``
    and, with ``load``, the load metrics of the ``channels`` (:mod:`.load`). ``seconds``
    accumulates the time spent on the matrices and on the metrics.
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
        load: bool = False,
        phase_frequency_hz: float = 10.0,
        usage_amplitude_m: float = 0.01,
    ) -> None:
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
        self.phase_frequency_hz = phase_frequency_hz
        self.usage_amplitude_m = usage_amplitude_m
        self.load = load
        out_names = [s.name for s in self.model.outputs]
        self.usage = {s: k for s, k in REGISTRY.usage.items() if s in out_names} if usage else {}
        self.margins = margins
        rows = tuple(dict.fromkeys((*self.channels, *self.phase, *self.usage)))
        self.rows = {name: i for i, name in enumerate(rows)}
        self.loop = loop_function(design.kind, design.structure, rows, load, compile)
        self.function = self.loop.function
        self.n = self.loop.n
        self.seconds = {"matrices": 0.0, "metrics": 0.0}
        self._lock = threading.Lock()
        self._local = threading.local()
        self.fallbacks = {"exact_phase_margin": 0, "robust_channel": 0}
        self._margin_via_closed_loop = self._closed_loop_identity()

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
            keys += [f"{ch}.{k}" for k in REGISTRY.channel_keys]
        keys += [f"{o}.phase_deg" for o in self.phase]
        if self.margins:
            keys.append("phase_margin_deg")
        keys += [f"sine.{k}" for k in self.usage.values()]
        if self.load:
            keys += [f"{o}.{k}" for o in self.channels for k in LOAD_KEYS]
        return tuple(keys)

    def matrices(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The closed loop's A, b (x_i), C/d rows, and the loop-break vectors, per row."""
        values = value_matrix(values, self.variables)
        p = np.repeat(self.base[None, :], values.shape[0], axis=0)
        p[:, self.index] = values
        y = self.function(p)
        N, n, m = y.shape[0], self.n, len(self.rows)
        lay = self.loop.layout
        out = {
            "A": y[:, lay["A"]].reshape(N, n, n),
            "b": y[:, lay["b"]],
            "C": y[:, lay["C"]].reshape(N, m, n),
            "d": y[:, lay["d"]],
            "b_brk": y[:, lay["b_brk"]],
            "c_cmd": y[:, lay["c_cmd"]],
            "d_cmd": y[:, lay["d_cmd"]][:, 0],
        }
        if self.load:
            out["b_load"], out["d_load"] = y[:, lay["b_load"]], y[:, lay["d_load"]]
        return out

    @one_blas_thread
    def evaluate(
        self,
        values: np.ndarray,
        *,
        chunk: int = 4096,
        usage_frequency_hz: UsageFrequency = None,
        **options: bool | float | Collection[str] | None,
    ) -> dict[str, np.ndarray]:
        """Metrics of every row of ``values`` (N × len(variables)).

        ``usage_frequency_hz`` sets the pilot sine of the ``sine.*`` usage per row [Hz]: an
        array (N,) or, as :meth:`BatchEvaluator.evaluate`'s, a function of a chunk's metrics;
        default the constructor's fixed frequency, else each row's rotor bandwidth.
        ``options`` (``only``, ``margins``, ``usage``, ``load``, ``phase_frequency_hz``,
        ``usage_amplitude_m``) as in :meth:`metrics`.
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
            rows = values[i : i + chunk]
            if per_row is None and not options:  # (the plain call, as tests wrap it)
                parts.append(self.metrics(mats, rows))
            else:
                f_usage = per_row[i : i + chunk] if isinstance(per_row, np.ndarray) else per_row
                parts.append(self.metrics(mats, rows, usage_frequency_hz=f_usage, **options))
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
        only: Collection[str] | None = None,
        margins: bool | None = None,
        usage: bool | None = None,
        load: bool | None = None,
        phase_frequency_hz: float | None = None,
        usage_amplitude_m: float | None = None,
    ) -> dict[str, np.ndarray]:
        """Metrics from the matrices of :meth:`matrices` (``values``: the rows they came from);
        ``usage_frequency_hz`` as in :meth:`evaluate`, for these rows.

        ``only`` names the keys wanted (with ``stable`` and ``max_real_pole``, always there):
        the stages no wanted key needs are skipped, and the numbers of the others are the same.
        ``margins``, ``usage``, ``load``, ``phase_frequency_hz`` [Hz] and ``usage_amplitude_m``
        [m] default to the constructor's.
        """
        clock = [time.perf_counter()]
        wanted = (lambda key: True) if only is None else set(only).__contains__
        phase_hz = self.phase_frequency_hz if phase_frequency_hz is None else phase_frequency_hz
        amplitude = self.usage_amplitude_m if usage_amplitude_m is None else usage_amplitude_m
        margins = (self.margins if margins is None else margins) and wanted("phase_margin_deg")
        usage = self.usage if usage is None or usage else {}
        usage = {s: k for s, k in usage.items() if wanted(f"sine.{k}")}
        load = (self.load if load is None else load) and any(
            wanted(f"{o}.{k}") for o in self.channels for k in LOAD_KEYS
        )
        phases = [o for o in self.phase if wanted(f"{o}.phase_deg")]
        rotor_for_usage = bool(usage) and (
            callable(usage_frequency_hz)
            or (usage_frequency_hz is None and self.usage_frequency_hz is None)
        )
        channels = [
            ch
            for ch in self.channels
            if any(wanted(f"{ch}.{k}") for k in REGISTRY.channel_keys)
            or ch in phases
            or (ch == self.rotor and rotor_for_usage)
        ]

        def lap(key: str) -> None:
            clock.append(time.perf_counter())
            with self._lock:
                self.seconds[key] = self.seconds.get(key, 0.0) + clock[-1] - clock[-2]

        A, b = m["A"], m["b"]
        modal = ModalStack(A)
        stable = modal.stable
        used = list(dict.fromkeys((*channels, *phases, *usage)))  # the output rows needed, at once
        residue = {}
        if used:
            picked = modal.residues(b, m["C"][:, [self.rows[o] for o in used], :])
            residue = {o: picked[:, i, :] for i, o in enumerate(used)}
        out: dict[str, np.ndarray] = {"stable": stable, "max_real_pole": modal.max_real_pole}
        lap("eig")
        for ch in channels:
            row = self.rows[ch]
            fm, robust = channel_metrics(modal, b, m["C"][:, row, :], m["d"][:, row], r=residue[ch])
            for key in REGISTRY.channel_keys:
                out[f"{ch}.{key}"] = fm[key]
            self._fell_back("robust_channel", robust.size)
        for o in phases:
            row = self.rows[o]
            c, d = m["C"][:, row, :], m["d"][:, row]
            dc = out[f"{o}.dc_gain"] if f"{o}.dc_gain" in out else dc_gain(A, b, c, d)
            phase = phase_from_dc(modal, residue[o], b, c, d, dc, phase_hz)
            out[f"{o}.phase_deg"] = np.where(stable, phase, np.nan)
        lap("channels")
        if margins:
            out["phase_margin_deg"] = self._phase_margin(m, values, modal)
            lap("phase_margin")
        if usage:
            if callable(usage_frequency_hz):
                f_b = np.asarray(usage_frequency_hz(out), dtype=float)
            elif usage_frequency_hz is not None:
                f_b = np.asarray(usage_frequency_hz, dtype=float)
            elif self.usage_frequency_hz is not None:
                f_b = np.full(stable.shape, float(self.usage_frequency_hz))
            else:
                f_b = out[f"{self.rotor}.bandwidth_hz"]
            ok = stable & np.isfinite(f_b)
            w = 2 * np.pi * np.where(ok, f_b, 1.0)
            for signal, key in usage.items():
                row = self.rows[signal]
                g = modal.response(residue[signal], b, m["C"][:, row, :], m["d"][:, row], w)
                g = np.abs(g) * amplitude
                if signal == "Q_L":
                    g = g * M3_PER_S_TO_L_PER_MIN
                out[f"sine.{key}"] = np.where(ok, g, np.nan)
            lap("usage")
        if load:
            out.update(self._load(m, modal))
            lap("load")
        return out

    def _load(self, m: dict[str, np.ndarray], modal: ModalStack) -> dict[str, np.ndarray]:
        """The load metrics (:mod:`.load`) of every channel output; nan where unstable."""
        stable = modal.stable
        result = {}
        bo = m["b_load"]
        for output in self.channels:
            row = self.rows[output]
            co, do = m["C"][:, row, :], m["d_load"][:, row]
            r = modal.residues(bo, co)

            def stiffness(f_hz, r=r, co=co, do=do):
                with np.errstate(divide="ignore"):
                    return 1.0 / np.abs(modal.response(r, bo, co, do, 2 * np.pi * f_hz))

            k_min, _ = band_minimum(stiffness, bo.shape[0])
            named = np.tile(np.asarray(LOAD_FREQUENCIES_HZ, float), (bo.shape[0], 1))
            at = stiffness(named)
            for key, value in zip(LOAD_KEYS, (k_min, *at.T), strict=True):
                result[f"{output}.{key}"] = np.where(stable, value, np.nan)
        return result

    def _phase_margin(
        self, m: dict[str, np.ndarray], values: np.ndarray, modal: ModalStack
    ) -> np.ndarray:
        """Phase margin of L = −x_v_cmd/x_v_break from the closed loop's modal form [deg].

        With T = c_cmd (sI − A)⁻¹ b_brk/(1 − d)² + d/(1 − d), the closed-loop transfer from a
        disturbance at the break to x_v_cmd, L = −T/(1 + T); so |L| = 1 exactly where
        Re T(jω) = −1/2, a real rational function of ω² with the closed loop's poles, whose
        crossings :func:`phase_margins_from_t` brackets with certified bounds and refines.
        Rows it cannot settle (and every stable row when the closed loop is not the valve
        loop closed) are computed exactly with :func:`.metrics.loop_margins`; unstable: nan.
        """
        N = m["A"].shape[0]
        pm = np.full(N, np.nan)
        stable, modal_ok = modal.stable, modal.modal_ok
        fast = stable & modal_ok if self._margin_via_closed_loop else np.zeros(N, dtype=bool)
        exact = list(np.flatnonzero(stable & ~fast))
        if fast.any():
            g = 1.0 / (1.0 - m["d_cmd"])
            dd = m["d_cmd"] * g
            sel = slice(None) if fast.all() else np.flatnonzero(fast)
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
        """The phase margin of the loop broken at the valve at one row of values [deg]."""
        p = self.base.copy()
        p[self.index] = row
        a, b, c, d = (np.array(x, dtype=float) for x in self.broken.abcd(p))
        o = [s.name for s in self.broken.outputs].index("x_v_cmd")
        i = [s.name for s in self.broken.inputs].index("x_v_break")
        return metrics.loop_margins(a, -b[:, i], c[o, :], -d[o, i]).phase_margin_deg
