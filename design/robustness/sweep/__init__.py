"""Parameter-range robustness sweeps: one design, many plants, the spread of its metrics.

A sweep file (TOML, ``docs/sweep-format.md``) names a design (a study's best design, or one
given inline), ranges of plant (or servo) parameters and a sampler. :func:`run_sweep` draws the
samples (the nominal design is always sample 0), evaluates them in chunks, streams every chunk
to ``samples.parquet`` (one row group per chunk) and writes ``summary.json`` / ``summary.md``
(stable fraction, yield against the study's constraints, worst cases, percentiles, the nominal
sample) and plots, all atomically.

Two engines: ``"fast"`` (default) is :class:`SweepEvaluator` (:mod:`swashlab.design.analysis.fast`),
which computes only what a sweep reports, shares one eigen-decomposition of the closed loop per
sample between the rotor channel's metrics (the certified modal algorithm of
:mod:`swashlab.design.analysis.batch_metrics`, so identical numbers), the usage amplitudes and the
phase margin, and builds the matrices with one compiled C function per model structure
(:mod:`swashlab.design.analysis.compiled`); ``"batch"`` is
:class:`~swashlab.design.analysis.batch.BatchEvaluator`, every contract key on the same engine.
They agree to 1e-9 (tests); both bracket every gain crossover of the phase margin with certified
bounds and match :func:`~swashlab.design.analysis.evaluation.evaluate`.

The modules, one job each: :mod:`.schema` (the file's tables), :mod:`.resolve` (design and
ranges from study, gain table, inline values and ``--set``), :mod:`.spec` (:class:`Sweep`,
:func:`load_sweep`), :mod:`.sampling`, :mod:`.channels`, :mod:`.engine` (either engine behind
one call; the fast one is :mod:`swashlab.design.analysis.fast`), :mod:`.constraints` (yield on
arrays), :mod:`.accumulate` (Parquet streaming), :mod:`.run` (:func:`run_sweep`),
:mod:`.summary` (JSON/Markdown records) and :mod:`.plots`.

>>> from swashlab.design.robustness.sweep import StudyError, Sweep
>>> sweep = Sweep.from_dict({
...     "sweep": {"name": "demo", "samples": 64},
...     "design": {"kind": "2mass", "values": {"K_ls": 0.147}},
...     "ranges": {"rotor_mass": {"pct": 30}},
... })
>>> [round(v, 3) for v in sweep.ranges["rotor_mass"]]
[38.538, 71.57]
>>> bad = {**sweep.plan.to_dict(), "ranges": {"rotor_mass": [20.0, 10.0]}}
>>> try:
...     Sweep.from_dict(bad)
... except StudyError as exc:
...     print(exc)
<dict>: ranges.rotor_mass: low must be below high (20.0 >= 10.0)
"""

from __future__ import annotations

from swashlab.design.lazy import lazy_exports

__all__ = [
    "DEFAULT_HEATMAP",
    "HISTOGRAMS",
    "MAX_ROWS",
    "SAMPLERS",
    "SAMPLES_FILE",
    "SUMMARY_FILE",
    "SUMMARY_LABELS",
    "SUMMARY_METRICS",
    "DesignTable",
    "Engine",
    "Range",
    "RangeSpec",
    "Sampler",
    "StudyError",
    "Sweep",
    "SweepEvaluator",
    "SweepFile",
    "SweepInfo",
    "check_heatmap",
    "default_heatmap",
    "format_value",
    "heatmap_from_samples",
    "heatmap_name",
    "json_number",
    "load_summary",
    "load_sweep",
    "matches",
    "metric_columns",
    "plot_files",
    "plot_heatmap",
    "run_sweep",
    "sample_unit",
    "scale_unit",
    "summary_markdown",
    "summary_rows",
    "write_summary",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Engine": "swashlab.design.robustness.sweep.engine",
        "metric_columns": "swashlab.design.robustness.sweep.engine",
        "SweepEvaluator": "swashlab.design.analysis.fast",
        "DEFAULT_HEATMAP": "swashlab.design.robustness.sweep.plots",
        "HISTOGRAMS": "swashlab.design.robustness.sweep.plots",
        "check_heatmap": "swashlab.design.robustness.sweep.plots",
        "default_heatmap": "swashlab.design.robustness.sweep.plots",
        "heatmap_from_samples": "swashlab.design.robustness.sweep.plots",
        "heatmap_name": "swashlab.design.robustness.sweep.plots",
        "plot_heatmap": "swashlab.design.robustness.sweep.plots",
        "run_sweep": "swashlab.design.robustness.sweep.run",
        "sample_unit": "swashlab.design.robustness.sweep.sampling",
        "scale_unit": "swashlab.design.robustness.sweep.sampling",
        "MAX_ROWS": "swashlab.design.robustness.sweep.schema",
        "SAMPLERS": "swashlab.design.robustness.sweep.schema",
        "DesignTable": "swashlab.design.robustness.sweep.schema",
        "Range": "swashlab.design.robustness.sweep.schema",
        "RangeSpec": "swashlab.design.robustness.sweep.schema",
        "Sampler": "swashlab.design.robustness.sweep.schema",
        "SweepFile": "swashlab.design.robustness.sweep.schema",
        "SweepInfo": "swashlab.design.robustness.sweep.schema",
        "Sweep": "swashlab.design.robustness.sweep.spec",
        "load_sweep": "swashlab.design.robustness.sweep.spec",
        "SAMPLES_FILE": "swashlab.design.robustness.sweep.summary",
        "SUMMARY_FILE": "swashlab.design.robustness.sweep.summary",
        "SUMMARY_LABELS": "swashlab.design.robustness.sweep.summary",
        "SUMMARY_METRICS": "swashlab.design.robustness.sweep.summary",
        "format_value": "swashlab.design.robustness.sweep.summary",
        "json_number": "swashlab.design.robustness.sweep.summary",
        "load_summary": "swashlab.design.robustness.sweep.summary",
        "matches": "swashlab.design.robustness.sweep.summary",
        "plot_files": "swashlab.design.robustness.sweep.summary",
        "summary_markdown": "swashlab.design.robustness.sweep.summary",
        "summary_rows": "swashlab.design.robustness.sweep.summary",
        "write_summary": "swashlab.design.robustness.sweep.summary",
        "StudyError": "swashlab.design.study.schema",
    },
)
