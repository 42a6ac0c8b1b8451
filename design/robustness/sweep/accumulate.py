"""Keeping what the summary needs from the evaluated chunks, and their Parquet rows.

Each chunk's rows go to disk (:mod:`.checkpoint`) and are dropped; only the columns the
percentiles, histograms and heatmap need, the counts and the worst cases stay in memory.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.robustness.sweep.constraints import constraint_rows, meets_constraints
from swashlab.design.robustness.sweep.plots import HISTOGRAMS
from swashlab.design.robustness.sweep.summary import SUMMARY_METRICS

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = ["Accumulator", "WorstCase", "chunk_columns", "parquet_schema", "record_batch"]


class WorstCase:
    """The extreme value of one metric over the stable drawn samples, and where it was."""

    def __init__(self, key: str, mode: Literal["min", "max"]) -> None:
        self.key, self.mode = key, mode
        self.value, self.sample, self.parameters = math.nan, None, {}

    def update(self, values, mask, params, first: int, names: Sequence[str]) -> None:
        """Take in a chunk: ``mask`` marks its stable samples, ``first`` is its first number."""
        idx = np.flatnonzero(mask & ~np.isnan(values))
        if not idx.size:
            return
        j = int(idx[np.argmin(values[idx]) if self.mode == "min" else np.argmax(values[idx])])
        value = float(values[j])
        if self.sample is None or (
            value < self.value if self.mode == "min" else value > self.value
        ):
            self.value, self.sample = value, first + j
            self.parameters = {n: float(params[j, k]) for k, n in enumerate(names)}

    def to_dict(self) -> dict[str, Any]:
        """The worst value, its sample number and parameters, for ``summary.json``."""
        return {"value": self.value, "sample": self.sample, "parameters": self.parameters}


def parquet_schema(columns: Sequence[str], names: Sequence[str], precision: str):
    """``samples.parquet``'s columns: sample, swept parameters (float64), metrics, verdict."""
    import pyarrow as pa

    real = pa.float32() if precision == "float32" else pa.float64()
    fields = [pa.field("sample", pa.int64())]
    fields += [pa.field(n, pa.float64()) for n in names]
    for key in (*columns, "meets_constraints"):
        boolean = key == "meets_constraints" or REGISTRY.is_flag(key)
        fields.append(pa.field(key, pa.bool_() if boolean else real))
    return pa.schema(fields)


def record_batch(schema, columns: Mapping[str, np.ndarray]):
    """One Parquet row group of ``schema`` from arrays by column name (floats cast to its type)."""
    import pyarrow as pa

    arrays = []
    for field in schema:
        v = np.asarray(columns[field.name])
        if pa.types.is_floating(field.type):
            v = v.astype(field.type.to_pandas_dtype(), copy=False)
        arrays.append(pa.array(v))
    return pa.RecordBatch.from_arrays(arrays, schema=schema)


def chunk_columns(done: int, first: bool, m: int, names, values, out, meets) -> dict[str, Any]:
    """A chunk's Parquet columns by name: sample numbers, parameters, metrics, verdicts."""
    columns: dict[str, Any] = {"sample": np.arange(done + (0 if first else 1), done + 1 + m)}
    columns.update({n: values[:, j] for j, n in enumerate(names)})
    columns.update(out)
    columns["meets_constraints"] = meets
    return columns


class Accumulator:
    """Keeps what the summary needs from evaluated chunks (in order, each exactly once)."""

    def __init__(self, sweep: Sweep, columns, n: int, hm) -> None:
        self.sweep, self.columns = sweep, columns
        self.names = sweep.variables
        self.keep_keys = list(dict.fromkeys([*SUMMARY_METRICS, *(k for k, _ in HISTOGRAMS)]))
        if hm is not None and hm[0] not in self.keep_keys:
            self.keep_keys.append(hm[0])
        self.kept = {k: np.empty(n) for k in self.keep_keys}
        self.stable = np.empty(n, dtype=bool)
        self.hm_params = {p: np.empty(n) for p in (hm[1:] if hm else ())}
        self.worst = {
            "min_bandwidth_hz": WorstCase("x_R.bandwidth_hz", "min"),
            "max_peak_db": WorstCase("x_R.peak_db", "max"),
            "min_phase_margin_deg": WorstCase("phase_margin_deg", "min"),
        }
        self.counts = {"stable": 0, "meets": 0}
        self.each = [0] * len(sweep.constraints)
        self.nominal: dict[str, Any] = {}

    def add(self, done: int, first: bool, m: int, values: np.ndarray, out) -> np.ndarray:
        """Take in one chunk (``m`` drawn samples after ``done``, plus the nominal row when
        ``first``); returns its rows' ``meets_constraints``."""
        meets, each = meets_constraints(self.sweep, out, values)
        sl = slice(1, None) if first else slice(None)
        if first:
            self.nominal = {k: _py(out[k][0]) for k in self.columns}
            self.nominal["meets_constraints"] = bool(meets[0])
            self.nominal["constraints"] = constraint_rows(self.sweep, out, values, 0, each)
        stable = np.asarray(out["stable"], dtype=bool)[sl]
        for k in self.keep_keys:
            self.kept[k][done : done + m] = np.asarray(out[k])[sl]
        self.stable[done : done + m] = stable
        for p in self.hm_params:
            self.hm_params[p][done : done + m] = values[sl, self.names.index(p)]
        for w in self.worst.values():
            w.update(np.asarray(out[w.key], float)[sl], stable, values[sl], done + 1, self.names)
        self.counts["stable"] += int(stable.sum())
        self.counts["meets"] += int(meets[sl].sum())
        for i, sat in enumerate(each):
            self.each[i] += int(sat[sl].sum())
        return meets


def _py(value: Any) -> Any:
    """A numpy scalar as a JSON-ready Python bool or float."""
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    return float(value)
