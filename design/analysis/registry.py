"""The metric registry: every metric a study, sweep, gain table, report or CLI can name, once.

A :class:`Metric` is a name, the channel scope it applies to, its unit and direction, where the
exact one-at-a-time :class:`~swashlab.design.analysis.evaluation.Evaluation` and the batched
evaluators' dict keep it, and how it is printed. The study schema's metric lists, the batched
dict's keys, the usage signals, the sweep's Parquet columns and the gain table's columns are
all read from :data:`REGISTRY`, so adding a metric here adds it everywhere it applies.

>>> REGISTRY.batch_key("bandwidth_hz", "x_R"), REGISTRY["sine_flow_l_per_min"].unit
('x_R.bandwidth_hz', 'L/min')
>>> REGISTRY.label("x_R.peak_db")
'x_R peak [dB]'
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from swashlab.models.parameters import PlantParameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "HARDWARE_LIMITS",
    "REGISTRY",
    "Metric",
    "Registry",
]

Scope = Literal["channel", "loop", "usage"]
"""``channel``: one per x_i -> output channel (needs an output); ``loop``/``usage``: none."""
Direction = Literal["higher", "lower", "none"]
"""Which way is better for a design, ``none`` when neither is (a frequency, a gain)."""
Source = Literal["poles", "frequency", "phase", "step", "margin", "usage", "load"]
"""What computes the metric: the closed-loop poles, the certified frequency metrics of a
channel, the phase at a frequency, the step response, the loop broken at the valve, the
usage signals' responses to a pilot input, or the outputs' responses to the load force
(:mod:`~swashlab.design.analysis.load`; the batched evaluator computes them when built with
``load=True``, the sweep does not)."""
Study = Literal["objective", "constraint"] | None
"""What a study file may do with the metric: optimise (and bound) it, only bound it, or
neither (an evaluator output the sweep and tables keep)."""


@dataclass(frozen=True)
class Metric:
    """One metric, declared once.

    ``exact`` is the attribute path in an ``Evaluation`` (``{output}`` is the channel,
    ``peaks.<signal>`` a usage peak; values in ``unit``); ``batch`` the key of the batched
    evaluators' dict (after ``<output>.`` for a channel metric), None when only the exact
    path computes it. ``signal`` is the usage metric's output signal, ``test`` its pilot input.
    """

    name: str
    unit: str
    scope: Scope
    direction: Direction
    source: Source
    meaning: str
    label: str
    exact: str | None = None
    batch: str | None = None
    study: Study = "constraint"
    format: str = ".4g"
    flag: bool = False
    signal: str | None = None
    test: Literal["sine", "step"] | None = None


_SINE = "peak for a 1 cm pilot sine at the rotor output's bandwidth frequency"
_STEP = "peak for a 1 cm pilot step"


def _channel(name, unit, direction, source, meaning, label, *, exact=None, batch=None, **kw):
    """A channel metric; the exact path's attribute and the batch key default to its name."""
    exact = f"channels.{{output}}.{exact or name}"
    return Metric(name, unit, "channel", direction, source, meaning, label, exact, batch, **kw)


def _usage(test, signal, key, unit, what, label, *, batched, study: Study = "constraint"):
    """The peak of usage ``signal`` for the ``test`` pilot input (sine or step)."""
    peak = "peak_flow_l_per_min" if signal == "Q_L" else f"peaks.{signal}"  # Usage's L/min
    return Metric(
        f"{test}_{key}",
        unit,
        "usage",
        "lower",
        "usage",
        f"{what}, {_SINE if test == 'sine' else _STEP}",
        f"{test} {label}",
        f"{test}_usage.{peak}",
        f"{test}.{key}" if batched else None,
        study,
        signal=signal,
        test=test,
    )


_METRICS: tuple[Metric, ...] = (
    _channel(
        "dc_gain", "-", "none", "frequency", "|G(0)| of the channel, d - c A^-1 b", "DC gain",
        batch="dc_gain", study=None,
    ),
    _channel(
        "bandwidth_hz", "Hz", "higher", "frequency",
        "first frequency where |G| drops 3 dB below |G(0)| (MATLAB bandwidth)", "bandwidth",
        batch="bandwidth_hz", study="objective",
    ),
    _channel(
        "upper_bandwidth_hz", "Hz", "higher", "frequency",
        "highest frequency above which |G| stays 3 dB below |G(0)|", "−3 dB range",
        batch="upper_bandwidth_hz", study="objective",
    ),
    _channel(
        "peak_db", "dB", "lower", "frequency", "resonant peak of |G| relative to |G(0)|", "peak",
        batch="peak_db", study="objective",
    ),
    _channel(
        "peak_hz", "Hz", "none", "frequency", "frequency of the resonant peak", "peak frequency",
        batch="peak_hz", study="objective",
    ),
    _channel(
        "has_peak", "-", "none", "frequency", "|G| has a resonant peak above |G(0)|", "has peak",
        batch="has_peak", study=None, flag=True,
    ),
    _channel(
        "rise_time_s", "s", "lower", "step", "10-90 % rise time of the step response",
        "rise time", study="objective",
    ),
    _channel(
        "settling_time_s", "s", "lower", "step", "2 % settling time of the step response",
        "settling time", study="objective",
    ),
    _channel(
        "overshoot_pct", "%", "lower", "step", "step overshoot over the final value",
        "overshoot", study="objective",
    ),
    _channel(
        "phase_deg_at_10hz", "deg", "higher", "phase",
        "phase at 10 Hz relative to the DC sign (negative = lag)", "phase @ 10 Hz",
        exact="phase_deg", batch="phase_deg",
    ),
    Metric(
        "phase_margin_deg", "deg", "loop", "higher", "margin",
        "phase margin of the loop broken at the valve", "phase margin",
        "margins.phase_margin_deg", "phase_margin_deg",
    ),
    Metric(
        "gain_margin_db", "dB", "loop", "higher", "margin",
        "gain margin of the loop broken at the valve", "gain margin", "margins.gain_margin_db",
    ),
    Metric(
        "stable", "-", "loop", "higher", "poles",
        "closed loop is stable (no bounds: 'must be stable')", "stable",
        "stable", "stable", flag=True,
    ),
    Metric(
        "max_real_pole", "1/s", "loop", "lower", "poles",
        "largest real part of the closed-loop poles", "largest real pole",
        "max_real_pole", "max_real_pole", study=None,
    ),
    _usage("sine", "x_v", "spool_opening_m", "m", "spool opening |x_v|", "spool opening",
           batched=True),
    _usage("sine", "Q_L", "flow_l_per_min", "L/min", "load flow |Q_L|", "flow", batched=True),
    _usage("sine", "x_p", "piston_travel_m", "m", "piston travel |x_p|", "piston travel",
           batched=True),
    _usage("sine", "x_SCA", "sca_travel_m", "m", "SCA travel |x_SCA|", "SCA travel",
           batched=True),
    _usage("sine", "x_fbact", "feedback_actuator_travel_m", "m",
           "feedback-actuator travel |x_fbact|", "feedback-actuator travel", batched=True,
           study=None),
    _usage("step", "x_v", "spool_opening_m", "m", "spool opening |x_v|", "spool opening",
           batched=False),
    _usage("step", "Q_L", "flow_l_per_min", "L/min", "load flow |Q_L|", "flow", batched=False),
    _usage("step", "x_p", "piston_travel_m", "m", "piston travel |x_p|", "piston travel",
           batched=False),
    *(
        Metric(
            key, "N/m", "channel", "higher", "load",
            f"dynamic stiffness |F_ext/output|(j2πf) {what}, pilot at rest (output x_p: the "
            "FCA's; x_R: the inverse of the rotor output's response to load)",
            label, f"load.{{output}}.{key}", key, "objective",
        )
        for key, what, label in (
            ("load_stiffness_min_n_per_m", "minimum over 0.1–20 Hz", "min dynamic stiffness"),
            ("load_stiffness_n_per_m_at_1hz", "at 1 Hz", "dynamic stiffness @ 1 Hz"),
            ("load_stiffness_n_per_m_at_10hz", "at 10 Hz", "dynamic stiffness @ 10 Hz"),
        )
    ),
)  # fmt: skip

_TABLE: tuple[tuple[str, str | None], ...] = (
    ("bandwidth_hz", "x_R"),
    ("bandwidth_hz", "x_p"),
    ("peak_db", "x_R"),
    ("peak_hz", "x_R"),
    ("peak_db", "x_p"),
    ("peak_hz", "x_p"),
    ("phase_margin_deg", None),
    ("gain_margin_db", None),
    ("sine_flow_l_per_min", None),
    ("sine_spool_opening_m", None),
    ("sine_piston_travel_m", None),
)
"""(metric, output) every gain table carries, in column order; constraint metrics are added."""

_SWEEP_ORDER: tuple[Source, ...] = ("poles", "frequency", "phase", "margin", "usage")
"""Order of the sweep's metric columns by source (``step`` metrics are exact-only)."""


@dataclass(frozen=True)
class Registry:
    """An ordered set of :class:`Metric` and the views every consumer derives from it."""

    metrics: tuple[Metric, ...]
    table: tuple[tuple[str, str | None], ...] = ()

    def __post_init__(self) -> None:
        names = [m.name for m in self.metrics]
        if len(set(names)) != len(names):
            raise ValueError(f"metric names must be unique: {names}")

    def __getitem__(self, name: str) -> Metric:
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[Metric]:
        return iter(self.metrics)

    def get(self, name: str) -> Metric | None:
        return self._by_name.get(name)

    @functools.cached_property
    def _by_name(self) -> dict[str, Metric]:
        return {m.name: m for m in self.metrics}

    def add(self, *metrics: Metric, table: Sequence[tuple[str, str | None]] = ()) -> Registry:
        """A copy with ``metrics`` (and gain-table columns ``table``) appended."""
        return dataclasses.replace(
            self, metrics=self.metrics + metrics, table=self.table + tuple(table)
        )

    # ---- study files --------------------------------------------------------------------

    @property
    def constraint_metrics(self) -> tuple[str, ...]:
        """Names a study's ``[[constraints]]`` accept, in declaration order."""
        return tuple(m.name for m in self.metrics if m.study is not None)

    @property
    def objective_metrics(self) -> tuple[str, ...]:
        """Names a study's ``[[objectives]]`` accept."""
        return tuple(m.name for m in self.metrics if m.study == "objective")

    # ---- evaluators ---------------------------------------------------------------------

    def batch_key(self, metric: str, output: str | None) -> str | None:
        """The batched evaluators' key of a metric, or None if only the exact path has it."""
        m = self.get(metric)
        if m is None or m.batch is None:
            return None
        return f"{output}.{m.batch}" if m.scope == "channel" else m.batch

    def exact_value(self, ev: Any, metric: str, output: str | None) -> float:
        """A metric from an exact ``Evaluation`` in its unit (nan when the design is unstable).

        ``stable`` is 1.0 or 0.0; a usage peak the design has no signal for is nan.
        """
        if metric == "stable":
            return 1.0 if ev.stable else 0.0
        m = self[metric]
        if not ev.stable and m.source != "poles":
            return math.nan
        if m.exact is None:
            raise ValueError(f"{metric} is not computed by the exact evaluation")
        value: Any = ev
        for part in m.exact.format(output=output).split("."):
            if value is None:
                return math.nan
            if isinstance(value, Mapping):
                value = value.get(part, math.nan)
            else:
                value = getattr(value, part)
        return float(value) if m.scope == "channel" else value

    @property
    def channel_keys(self) -> tuple[str, ...]:
        """The certified frequency metrics every channel gets (``<output>.<key>``)."""
        return tuple(
            m.batch for m in self.metrics if m.source == "frequency" and m.batch is not None
        )

    @property
    def phase_keys(self) -> tuple[str, ...]:
        """The phase metrics a channel gets when asked (``<output>.phase_deg``)."""
        return tuple(m.batch for m in self.metrics if m.source == "phase" and m.batch is not None)

    def _sine(self) -> list[Metric]:
        return [m for m in self.metrics if m.test == "sine" and m.batch is not None]

    @property
    def usage(self) -> dict[str, str]:
        """Usage signal -> its batched pilot-sine key (``sine.<key>``)."""
        return {m.signal: m.batch.removeprefix("sine.") for m in self._sine()}  # type: ignore[misc,union-attr]

    @property
    def usage_signals(self) -> tuple[str, ...]:
        """The output signals whose peaks the usage metrics read, in order."""
        return tuple(dict.fromkeys(m.signal for m in self.metrics if m.signal))  # type: ignore[misc]

    # ---- sweeps -------------------------------------------------------------------------

    def sweep_key(self, metric: str, output: str | None) -> str | None:
        """The sweep's column of a metric, or None when the sweep does not compute it (the
        exact-only metrics and the ``load`` metrics)."""
        m = self.get(metric)
        return None if m is None or m.source == "load" else self.batch_key(metric, output)

    def sweep_outputs(self, metric: str) -> Source | None:
        """``frequency`` or ``phase`` when a constraint on ``metric`` needs its own channel."""
        m = self.get(metric)
        return m.source if m and m.scope == "channel" and m.study and m.batch else None

    def sweep_columns(
        self, channels: Sequence[str], phase: Sequence[str], signals: Sequence[str] | set[str]
    ) -> tuple[str, ...]:
        """The sweep's metric columns: sample-wide, per channel, phase, margin, sine usage.

        ``channels`` get every frequency metric, ``phase`` the phase metric; usage columns come
        for the model's output ``signals`` only.
        """
        keys: list[str] = []
        for source in _SWEEP_ORDER:
            group = [m for m in self.metrics if m.source == source and m.batch is not None]
            if source == "frequency":
                keys += [f"{ch}.{m.batch}" for ch in dict.fromkeys(channels) for m in group]
            elif source == "phase":
                keys += [f"{o}.{m.batch}" for o in phase for m in group]
            elif source == "usage":
                keys += [m.batch for m in group if m.signal in signals]  # type: ignore[misc]
            else:
                keys += [m.batch for m in group]  # type: ignore[misc]
        return tuple(keys)

    def metric_of_key(self, key: str) -> tuple[Metric | None, str | None]:
        """(metric, output) of a batched key such as ``x_R.peak_db`` or ``sine.flow_l_per_min``."""
        for m in self.metrics:
            if m.batch is None:
                continue
            if m.scope == "channel":
                output, _, rest = key.partition(".")
                if rest == m.batch:
                    return m, output
            elif key == m.batch:
                return m, None
        return None, None

    def is_flag(self, key: str) -> bool:
        """Whether the batched column ``key`` holds booleans (``stable``, ``<output>.has_peak``)."""
        m, _ = self.metric_of_key(key)
        return m is not None and m.flag

    def label(self, key: str) -> str:
        """A batched key as printed: ``x_R.peak_db`` -> ``x_R peak [dB]``."""
        m, output = self.metric_of_key(key)
        if m is None:
            return key
        text = f"{output} {m.label}" if output else m.label
        return f"{text} [{m.unit}]" if m.unit != "-" else text

    # ---- gain tables --------------------------------------------------------------------

    @staticmethod
    def column(metric: str, output: str | None) -> str:
        """A gain table's column name of a metric: ``x_R_bandwidth_hz``, ``phase_margin_deg``."""
        return f"{output}_{metric}" if output else metric

    def table_metrics(self) -> list[dict[str, str | None]]:
        """The metric columns every gain table carries: column, metric, output."""
        return [{"column": self.column(m, o), "metric": m, "output": o} for m, o in self.table]


REGISTRY = Registry(_METRICS, _TABLE)
"""The metrics of swashlab."""

HARDWARE_LIMITS: dict[str, tuple[str, Callable[[PlantParameters], float]]] = {
    "valve_max_opening": ("m", lambda p: p.valve_max_opening),
    "pump_share": ("L/min", lambda p: p.pump_flow / p.fca_count * M3_PER_S_TO_L_PER_MIN),
    "piston_half_stroke": ("m", lambda p: p.piston_half_stroke),
}
"""String upper limits of constraints: name -> (unit, value from the plant parameters)."""
