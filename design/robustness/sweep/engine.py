"""One call for either evaluator: sample values in, the sweep's metric columns out.

``"fast"`` is :class:`~swashlab.design.analysis.fast.SweepEvaluator`; ``"batch"`` is
:class:`~swashlab.design.analysis.batch.BatchEvaluator` (every contract key on the same engine:
slower, the same numbers).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from swashlab.design.analysis.fast import SweepEvaluator
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.study.validation import unknown_choice
from swashlab.models.errors import BadInput

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = ["Engine", "extra_outputs", "metric_columns"]


def extra_outputs(sweep: Sweep) -> tuple[list[str], list[str]]:
    """Channels and phase outputs the constraints need beyond the rotor channel."""
    channels, phase = [], []
    for c in sweep.constraints:
        needs = REGISTRY.sweep_outputs(c.metric)
        if c.output and needs == "frequency":
            channels.append(c.output)
        if needs == "phase":
            phase.append(c.output)
    return list(dict.fromkeys(channels)), list(dict.fromkeys(phase))


def metric_columns(sweep: Sweep) -> tuple[str, ...]:
    """The metric columns every engine stores for ``sweep`` (the registry's, in its order)."""
    from swashlab.design.loop.architecture import controlled_linear_model

    channels, phase = extra_outputs(sweep)
    model = controlled_linear_model(sweep.design.kind, sweep.design.structure)
    outputs = {s.name for s in model.outputs}
    return REGISTRY.sweep_columns(("x_R", *channels), phase, outputs)


class Engine:
    """Either evaluator behind one call: values -> metric arrays (and the time split).

    ``Engine(sweep, "fast" | "batch")(values)`` evaluates rows of swept-parameter values
    (N × len(sweep.variables)) and returns every column of :func:`metric_columns`; the
    runner and the tests call both engines through it.
    """

    def __init__(self, sweep: Sweep, engine: str) -> None:
        channels, phase = extra_outputs(sweep)
        d = sweep.design
        self.kind = engine
        if engine == "fast":
            self.fast = SweepEvaluator(
                d,
                sweep.variables,
                channels=channels,
                phase=phase,
                usage_frequency_hz=sweep.usage_frequency_hz,
            )
            self.compiled = self.fast.compiled
            self.reason = self.fast.function.reason
        elif engine == "batch":
            from swashlab.design.analysis.batch import BatchEvaluator

            self.batch = BatchEvaluator(
                d.kind, d.structure, d.params, d.controller, sweep.variables
            )
            self.compiled = self.batch.fast.compiled
            self.reason = self.batch.fast.function.reason
        else:
            raise BadInput(f"engine: {unknown_choice(engine, ('fast', 'batch'))}")
        self.columns = list(metric_columns(sweep))
        self.usage_frequency_hz = sweep.usage_frequency_hz
        self.seconds = {"matrices": 0.0, "metrics": 0.0}

    def __call__(self, values: np.ndarray) -> dict[str, np.ndarray]:
        return self.evaluate(values)[0]

    def evaluate(self, values: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, int]]:
        """The metric arrays and this call's own fallback counts (safe with threads)."""
        fallbacks: dict[str, int] = {}
        if self.kind == "fast":
            out = self.fast.evaluate(values, chunk=values.shape[0])
            fallbacks = self.fast.last_fallbacks
            self.seconds = dict(self.fast.seconds)
        else:
            t = time.perf_counter()
            out = self.batch.evaluate(values, chunk=values.shape[0])
            if self.usage_frequency_hz is not None:
                usage = self.batch.usage(values, self.usage_frequency_hz, chunk=values.shape[0])
                out.update({k: np.where(out["stable"], v, np.nan) for k, v in usage.items()})
            self.seconds["metrics"] += time.perf_counter() - t
        missing = [k for k in self.columns if k not in out]
        if missing:
            raise RuntimeError(f"engine {self.kind} did not compute {missing[0]}")
        return out, fallbacks
