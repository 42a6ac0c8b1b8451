"""The metric registry: one declaration that the evaluators, schema, sweeps and tables follow."""

import math
from pathlib import Path

import control
import numpy as np
import pytest

from swashlab.design.analysis import registry as registry_module
from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.analysis.load import LOAD_KEYS
from swashlab.design.analysis.registry import REGISTRY, Metric
from swashlab.design.gaintable import table as gain_table
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.robustness.sweep import SweepEvaluator, engine, load_sweep
from swashlab.design.robustness.sweep import accumulate as sweep_accumulate
from swashlab.design.study.schema import METRICS, Study, StudyError
from swashlab.models import thesis

STRUCTURE = ControllerStructure(sca="PI", feedback_actuator="servo")
CONTROLLER = ControllerParameters.default().replace(sca_kp=0.5, sca_ki=2.0)
DESIGN = Design("3mass", thesis(), STRUCTURE, CONTROLLER)
L_PER_MIN = 1000.0 * 60.0  # (L/min) per (m³/s): 1000 L in a m³, 60 s in a minute
AMPLITUDE_M = 0.01  # the 1 cm pilot input of the usage metrics


def _outputs(metric: str) -> tuple[str | None, ...]:
    return ("x_p", "x_R") if REGISTRY[metric].scope == "channel" else (None,)


def _response(ss, output: str, frequency_hz: float) -> complex:
    """G(j2πf) of x_i -> output by a direct solve (independent of the evaluators' paths)."""
    a, b, c, d = ss.channel(output, "x_i")
    w = 2 * np.pi * frequency_hz
    return complex(c @ np.linalg.solve(1j * w * np.eye(a.shape[0]) - a, b) + d)


@pytest.fixture(scope="module")
def exact():
    return evaluate(DESIGN)


@pytest.fixture(scope="module")
def batched():
    batch = BatchEvaluator("3mass", STRUCTURE, thesis(), CONTROLLER, ("sca_kp",), load=True)
    return {k: v[0] for k, v in batch.evaluate(np.array([[0.5]])).items()}


def test_every_study_metric_is_computed_exactly_and_batched_under_the_registry_keys(exact, batched):
    assert exact.stable
    without_batch = []
    for name in REGISTRY.constraint_metrics:
        for output in _outputs(name):
            value = REGISTRY.exact_value(exact, name, output)
            assert math.isfinite(value), (name, output)
            key = REGISTRY.batch_key(name, output)
            if key is None:
                without_batch.append(name)
                continue
            # same key, same unit: the two paths agree to 1e-9 (the phase margin 1e-8)
            assert float(batched[key]) == pytest.approx(value, rel=1e-8, abs=1e-12), key
    # the step-response and gain-margin metrics are exact-only, and nothing else is
    exact_only = {"rise_time_s", "settling_time_s", "overshoot_pct", "gain_margin_db"}
    exact_only |= {"step_spool_opening_m", "step_flow_l_per_min", "step_piston_travel_m"}
    assert set(without_batch) == exact_only
    # the batched dict holds exactly the registry's keys for both outputs (with the load
    # metrics, which the sweep does not compute)
    expected = set(REGISTRY.sweep_columns(("x_p", "x_R"), ("x_p", "x_R"), REGISTRY.usage))
    assert set(batched) == expected | {f"{o}.{k}" for o in ("x_p", "x_R") for k in LOAD_KEYS}


def test_frequency_metrics_are_in_the_registry_units(exact):
    ss = DESIGN.state_space()
    for output in ("x_p", "x_R"):
        dc = _response(ss, output, 0.0)
        f_b = REGISTRY.exact_value(exact, "bandwidth_hz", output)  # Hz: -3 dB there
        assert REGISTRY["bandwidth_hz"].unit == "Hz"
        drop_db = 20 * math.log10(abs(_response(ss, output, f_b) / dc))
        assert drop_db == pytest.approx(-3, abs=1e-6)
        f_p = REGISTRY.exact_value(exact, "peak_hz", output)
        peak = REGISTRY.exact_value(exact, "peak_db", output)  # dB re |G(0)|
        peak_reference = 20 * math.log10(abs(_response(ss, output, f_p) / dc))
        assert peak == pytest.approx(peak_reference, abs=1e-6)
        phase = REGISTRY.exact_value(exact, "phase_deg_at_10hz", output)  # deg re the DC sign
        assert REGISTRY["phase_deg_at_10hz"].unit == "deg"
        reference = math.degrees(np.angle(_response(ss, output, 10.0) / np.sign(dc.real)))
        assert (phase - reference + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)


def test_usage_and_margin_metrics_are_in_the_registry_units(exact):
    ss = DESIGN.state_space()
    f_b = REGISTRY.exact_value(exact, "bandwidth_hz", "x_R")  # the sine is at the rotor bandwidth
    expected_scale = {"m": 1.0, "L/min": L_PER_MIN}
    for name in ("sine_spool_opening_m", "sine_flow_l_per_min", "sine_sca_travel_m"):
        m = REGISTRY[name]
        reference = abs(_response(ss, m.signal, f_b)) * AMPLITUDE_M * expected_scale[m.unit]
        assert REGISTRY.exact_value(exact, name, None) == pytest.approx(reference, rel=1e-9)
    # the step peaks: python-control's step response of the same channel, 1 cm, in L/min
    a, b, c, d = ss.channel("Q_L", "x_i")
    t = np.linspace(0.0, 3.0, 60001)
    y = control.forced_response(control.ss(a, b[:, None], c[None, :], d), t, AMPLITUDE_M).y[0]
    step = REGISTRY.exact_value(exact, "step_flow_l_per_min", None)
    assert step == pytest.approx(np.max(np.abs(y)) * L_PER_MIN, rel=0.01)
    # the phase margin in degrees: python-control on the loop broken at the valve
    broken = DESIGN.state_space(break_at_valve=True)
    a, b, c, d = broken.channel("x_v_cmd", "x_v_break")
    loop = control.ss(a, -b[:, None], c[None, :], -d)
    pm_all = control.stability_margins(loop, returnall=True)[1]
    pm = REGISTRY.exact_value(exact, "phase_margin_deg", None)
    assert REGISTRY["phase_margin_deg"].unit == "deg"
    assert pm == pytest.approx(min(pm_all, key=abs), abs=1e-4)


def test_unstable_designs_give_nan_and_stable_zero():
    unstable = evaluate(
        Design(
            "2mass",
            thesis(),
            ControllerStructure(sca="P"),
            ControllerParameters.default().replace(sca_kp=-50.0),
        )
    )
    assert not unstable.stable
    assert REGISTRY.exact_value(unstable, "stable", None) == 0.0
    assert math.isnan(REGISTRY.exact_value(unstable, "bandwidth_hz", "x_R"))
    assert math.isnan(REGISTRY.exact_value(unstable, "sine_flow_l_per_min", None))


def test_schema_accepts_the_registry_metrics_and_rejects_others_with_its_list():
    assert list(METRICS) == list(REGISTRY.constraint_metrics)
    assert all(METRICS[n].unit == REGISTRY[n].unit for n in METRICS)
    base = {
        "study": {"name": "r", "seed": 1},
        "model": {"kind": "2mass"},
        "variables": [{"name": "K_ls", "low": 0.05, "high": 0.6}],
        "objectives": [{"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}],
        "optimizer": {"method": "none"},
    }
    for metric in REGISTRY.objective_metrics:
        objective = {"metric": metric, "output": "x_R", "direction": "maximize"}
        Study.from_dict({**base, "objectives": [objective]})
    with pytest.raises(StudyError) as info:
        Study.from_dict({**base, "objectives": [{**base["objectives"][0], "metric": "zzz"}]})
    assert str(info.value) == (
        "<dict>: objectives[0].metric: unknown 'zzz'; expected one of "
        + ", ".join(REGISTRY.objective_metrics)
    )
    # more than eight choices: a near miss names the closest one instead of the list
    with pytest.raises(StudyError) as info:
        Study.from_dict({**base, "objectives": [{**base["objectives"][0], "metric": "notch_hz"}]})
    assert str(info.value) == (
        "<dict>: objectives[0].metric: unknown 'notch_hz'; did you mean 'bandwidth_hz'?"
    )
    # an evaluator-only metric is not a study's to bound
    assert REGISTRY["dc_gain"].study is None
    with pytest.raises(StudyError, match=r"constraints\[0\]\.metric: unknown 'dc_gain'"):
        Study.from_dict({**base, "constraints": [{"metric": "dc_gain", "output": "x_R", "max": 1}]})


NOTCH = Metric(
    "notch_hz", "Hz", "channel", "none", "frequency", "a test metric", "notch",
    "channels.{output}.peak_hz", "notch_hz", study=None,
)  # fmt: skip
FLAG = Metric(
    "saturates", "-", "loop", "none", "poles", "a test flag", "saturates", None, "saturates",
    study=None, flag=True,
)  # fmt: skip


def _sweep(tmp_path: Path):
    text = (
        '[sweep]\nname = "r"\nsamples = 4\n[design]\nkind = "3mass"\n'
        "[design.values]\nK_P = 0.5\nK_I = 2.0\n"
        '[design.structure]\nsca = "PI"\nfeedback_actuator = "servo"\n'
        "[ranges]\nblade_mass = { pct = 10 }\n"
        '[[constraints]]\nmetric = "phase_deg_at_10hz"\noutput = "x_p"\nmin = -170.0\n'
    )
    path = tmp_path / "r.toml"
    path.write_text(text, encoding="utf-8")
    return load_sweep(path)


def test_sweep_columns_come_from_the_registry(tmp_path, monkeypatch):
    sweep = _sweep(tmp_path)
    columns = engine.metric_columns(sweep)
    assert columns[:2] == ("stable", "max_real_pole")
    assert [c.removeprefix("x_R.") for c in columns[2:8]] == list(REGISTRY.channel_keys)
    assert "x_p.phase_deg" in columns
    assert [c for c in columns if c.startswith("sine.")] == [
        f"sine.{k}" for k in REGISTRY.usage.values()
    ]
    # the fast engine computes exactly these columns, the Parquet types them by the registry
    out = SweepEvaluator(sweep.design, sweep.variables, phase=["x_p"]).evaluate(
        np.array([[thesis().blade_mass]])
    )
    assert set(columns) <= set(out)
    schema = sweep_accumulate.parquet_schema(columns, sweep.variables, "float32")
    assert {f.name for f in schema if str(f.type) == "bool"} == {
        "stable",
        "x_R.has_peak",
        "meets_constraints",
    }
    # a metric added to a copy of the registry appears in the columns and their types
    extended = REGISTRY.add(NOTCH, FLAG)
    monkeypatch.setattr(engine, "REGISTRY", extended)
    monkeypatch.setattr(sweep_accumulate, "REGISTRY", extended)
    columns = engine.metric_columns(sweep)
    assert "x_R.notch_hz" in columns and "saturates" in columns
    schema = sweep_accumulate.parquet_schema(columns, sweep.variables, "float32")
    assert str(schema.field("saturates").type) == "bool"
    assert str(schema.field("x_R.notch_hz").type) == "float"


def test_gain_table_columns_come_from_the_registry(monkeypatch):
    study = gain_table.load_schedule(
        Path(__file__).parents[2] / "studies" / "gain-schedule.toml"
    ).study
    layout = gain_table._layout(study, None, {}, {})
    base = [m["column"] for m in REGISTRY.table_metrics()]
    assert [m["column"] for m in layout["metrics"]][: len(base)] == base
    assert all(layout["units"][m["column"]] == REGISTRY[m["metric"]].unit
               for m in layout["metrics"])  # fmt: skip
    extended = REGISTRY.add(NOTCH, table=[("notch_hz", "x_R"), ("rise_time_s", "x_p")])
    monkeypatch.setattr(gain_table, "REGISTRY", extended)
    layout = gain_table._layout(study, None, {}, {})
    columns = [m["column"] for m in layout["metrics"]]
    assert "x_R_notch_hz" in columns and "x_p_rise_time_s" in columns
    assert layout["units"]["x_R_notch_hz"] == "Hz" and layout["units"]["x_p_rise_time_s"] == "s"


def test_printed_labels_and_report_units_follow_the_registry():
    from swashlab.design.report.reading import metric_format, metric_unit
    from swashlab.design.robustness.sweep.summary import SUMMARY_LABELS

    assert SUMMARY_LABELS == {
        "x_R.bandwidth_hz": "x_R bandwidth [Hz]",
        "x_R.peak_db": "x_R peak [dB]",
        "x_R.peak_hz": "x_R peak frequency [Hz]",
        "phase_margin_deg": "phase margin [deg]",
    }
    assert metric_unit("sine_flow_l_per_min") == "L/min"
    assert metric_unit("stable") == "" and metric_unit("nonsense") == ""
    assert metric_format("peak_db") == REGISTRY["peak_db"].format == ".4g"


def test_names_are_unique_and_usage_signals_ordered():
    with pytest.raises(ValueError, match="unique"):
        REGISTRY.add(REGISTRY["peak_db"])
    assert REGISTRY.usage_signals == ("x_v", "Q_L", "x_p", "x_SCA", "x_fbact")
    assert registry_module.HARDWARE_LIMITS["pump_share"][0] == REGISTRY["sine_flow_l_per_min"].unit
