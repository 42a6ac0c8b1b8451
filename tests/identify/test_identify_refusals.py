"""What identification refuses: unidentifiable requests and bad data or files. Each is one line
on stderr naming the file and the field (or the parameters), exit code 2, nothing written."""

import subprocess
import sys
from pathlib import Path

import pytest

from swashlab.design.cli import main

BODE = """# test data
test,frequency_hz,amplitude_db,phase_lag_deg
LOW_F,0.217,-0.05,1.96
MID_F,0.868,-0.19,7.51
HIGH_F,6.944,-1.28,63.64
"""

SPEC = """[identify]
name = "t"
seed = 1
starts = 1
[model]
kind = "1mass"
[data]
{data}
[[free]]
name = "layshaft_ratio"
low = 0.05
high = 1.0
{free}
[additions]
candidates = {candidates}
"""


def _write(tmp_path, bode=BODE, data="", free="", candidates='["delay"]', extra=None):
    (tmp_path / "bode.csv").write_text(bode)
    for name, text in (extra or {}).items():
        (tmp_path / name).write_text(text)
    spec = tmp_path / "id.toml"
    data = data or 'fit = "bode.csv"'
    spec.write_text(SPEC.format(data=data, free=free, candidates=candidates))
    return spec


def _refused(capsys, spec, *needles):
    out = spec.parent / "out"
    code = main(["identify", str(spec), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, captured
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not out.exists()
    return lines[0]


def test_a_valid_file_runs_and_writes_its_outputs(tmp_path, capsys):
    spec = _write(tmp_path)
    out = tmp_path / "out"
    assert main(["identify", str(spec), "--out", str(out), "--next-tests", "1"]) == 0
    assert {p.name for p in out.iterdir()} == {
        "parameters.toml",
        "record.json",
        "report.md",
        "bode.png",
    }
    assert "selected (validation): delay" in capsys.readouterr().out


def test_two_parameters_entering_only_as_a_ratio_are_refused(tmp_path, capsys):
    # the lever law and the steady-state gain see a and b only through b/a
    free = '[[free]]\nname = "lever_a"\nlow = 0.5\nhigh = 2\n[[free]]\nname = "lever_b"\n'
    free += "low = 0.5\nhigh = 3\n"
    line = _refused(capsys, _write(tmp_path, free=free), "not identifiable", "lever_a", "lever_b")
    assert "layshaft_ratio" not in line


def test_two_parameters_entering_only_as_a_product_are_refused(tmp_path, capsys):
    # K_v = K_ls·K_q·a/((a + b)·A_P): the bench sees K_ls and the slot width w only as K_ls·w
    # (w's other effect, through K_c at a 1 µm null opening, is a million times weaker)
    free = '[[free]]\nname = "valve_area_gradient"\nlow = 1e-3\nhigh = 2e-2\n'
    _refused(
        capsys,
        _write(tmp_path, free=free),
        "not identifiable",
        "valve_area_gradient",
        "layshaft_ratio",
    )


def test_more_free_parameters_than_data_are_refused(tmp_path, capsys):
    bode = "test,frequency_hz,amplitude_db,phase_lag_deg\nHIGH_F,6.944,-1.28,63.64\n"
    free = '[[free]]\nname = "lever_b"\nlow = 1.3\nhigh = 1.7\n'
    _refused(
        capsys,
        _write(tmp_path, bode=bode, free=free),
        "3 free parameters",
        "layshaft_ratio, lever_b, delay_s",
        "2 data values",
    )


@pytest.mark.parametrize(
    ("bode", "field"),
    [
        (BODE.replace("-0.19", "nan"), "amplitude_db (row 2)"),
        (BODE.replace("0.868", "-0.868"), "frequency_hz (row 2)"),
        (BODE.replace("6.944", "0.217"), "frequency_hz (row 3): repeats row 1"),
        (
            BODE.replace(",phase_lag_deg", "")
            .replace(",1.96", "")
            .replace(",7.51", "")
            .replace(",63.64", ""),
            "phase_lag_deg: missing column",
        ),
        (BODE.replace("frequency_hz", "frequency_khz"), "frequency_khz: unit 'khz' cannot"),
        (BODE.replace("phase_lag_deg", "phase_lag"), "phase_lag: no unit"),
    ],
)
def test_bad_bode_data_name_the_file_and_field(tmp_path, capsys, bode, field):
    line = _refused(capsys, _write(tmp_path, bode=bode), "bode.csv", field)
    assert line.startswith("swashlab: error: ")


@pytest.mark.parametrize(
    ("free", "field"),
    [
        (
            '[[free]]\nname = "layshaft_ration"\nlow = 0\nhigh = 1\n',
            "free[1].name: unknown parameter 'layshaft_ration'",
        ),
        ('[[free]]\nname = "lever_b"\nlow = 1.7\nhigh = 1.3\n', "free[1]: low must be below high"),
    ],
)
def test_bad_free_parameters_name_the_field(tmp_path, capsys, free, field):
    _refused(capsys, _write(tmp_path, free=free), "id.toml", field)


def test_a_time_log_that_does_not_increase_is_named(tmp_path, capsys):
    log = "t_s,x_i_m,x_p_m\n0,0,0\n0.001,0.01,0\n0.001,0.01,0.001\n"
    spec = _write(tmp_path, data='log = "log.csv"', extra={"log.csv": log}, candidates='["none"]')
    _refused(capsys, spec, "log.csv", "t_s (row 3): must increase")


def test_a_non_uniform_time_log_is_named(tmp_path, capsys):
    log = "t_s,x_i_mm,x_p_mm\n0,0,0\n0.001,10,0\n0.003,10,1\n0.004,10,1\n"
    spec = _write(tmp_path, data='log = "log.csv"', extra={"log.csv": log}, candidates='["none"]')
    _refused(capsys, spec, "log.csv", "t (row 3): sampling must be uniform")


def test_a_time_log_too_short_for_its_free_parameters_is_refused_naming_them(tmp_path, capsys):
    # two samples after the first, two free parameters (K_ls and the delay): no residual left
    log = "t_s,x_i_mm,x_p_mm\n0,0,0\n0.001,10,0\n0.002,10,1\n"
    spec = _write(tmp_path, data='log = "log.csv"', extra={"log.csv": log})
    _refused(capsys, spec, "layshaft_ratio, delay_s", "2 samples")


def test_a_validation_log_sampled_otherwise_is_named(tmp_path, capsys):
    log = "t_s,x_i_mm,x_p_mm\n" + "".join(f"{k / 1000},0,0\n" for k in range(60))
    val = "t_s,x_i_mm,x_p_mm\n" + "".join(f"{k / 500},0,0\n" for k in range(60))
    spec = _write(
        tmp_path,
        data='log = "log.csv"\nvalidation = "val.csv"',
        extra={"log.csv": log, "val.csv": val},
        candidates='["none"]',
    )
    _refused(capsys, spec, "val.csv", "t: the validation log must be sampled at 0.001 s")


def test_the_command_line_exits_2_from_outside(tmp_path):
    spec = _write(tmp_path, bode=BODE.replace("-0.19", "nan"))
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "swashlab.design.cli", "identify", str(spec), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
        cwd=Path(tmp_path),
    )
    assert result.returncode == 2, result.stderr
    assert result.stdout == "" and len(result.stderr.strip().splitlines()) == 1
    assert "bode.csv: amplitude_db (row 2)" in result.stderr
    assert not out.exists()
