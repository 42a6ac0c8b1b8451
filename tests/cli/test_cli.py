"""The command line, run from outside as a user would (subprocess)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# the installed console script, next to the interpreter running the tests
SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent)) or shutil.which(
    "swashlab"
)


def run(*args, check=True):
    assert SWASHLAB, "the swashlab console script is not installed"
    proc = subprocess.run(
        [SWASHLAB, *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_model_show_json_lists_parameters_modes_and_dc_gain():
    data = json.loads(run("model", "show", "3mass", "--json").stdout)
    names = {p["name"]: p for p in data["parameters"]}
    assert names["rotor_mass"]["unit"] == "kg" and names["rotor_mass"]["source"]
    assert data["dc_gain"]["x_p/x_i"] == pytest.approx(-1.5)
    assert data["stable"] is True
    rotor = next(m for m in data["modes"] if m["oscillatory"])
    assert 2.3 < rotor["natural_frequency_hz"] < 2.5


def test_model_show_table_and_param_override():
    out = run("model", "show", "2mass", "--param", "rotor_mass=80").stdout
    assert "rotor_mass" in out and "80" in out and "stable: yes" in out


@pytest.mark.parametrize(
    "args, field",
    [
        (("model", "show", "3mass", "--param", "rotor_mass=-1"), "rotor_mass"),
        (("model", "show", "3mass", "--param", "rotor_mas=1"), "rotor_mas"),
        (("model", "show", "3mass", "--param", "bulk_modulus=nan"), "bulk_modulus"),
        (("model", "ss", "2mass", "--param", "piston_area=0", "--json"), "piston_area"),
        (("evaluate", "3mass", "--design", "K_P=nan"), "K_P"),
        (("evaluate", "3mass", "--design", "K_Q=1"), "K_Q"),
        (("evaluate", "3mass", "--design", "f2_f1=-1"), "f2_f1"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, field):
    proc = run(*args, check=False)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], proc.stderr


def test_model_ss_round_trips_to_python_control():
    data = json.loads(run("model", "ss", "3mass", "--json").stdout)
    a, b, c, d = (np.array(data[k], dtype=float) for k in "ABCD")
    assert [s["name"] for s in data["inputs"]] == ["x_i", "F_ext", "x_v_aux"]
    i = [s["name"] for s in data["outputs"]].index("x_R")
    dc = d[i, 0] - c[i] @ np.linalg.solve(a, b[:, 0])
    assert dc == pytest.approx(-1.5)


def test_kinematics_both_directions():
    fwd = json.loads(
        run("kinematics", "--col", "0", "--lon", "0.015", "--lat", "0", "--json").stdout
    )
    assert fwd["fca_displacements_m"]["forward"] == pytest.approx(-0.030)
    assert fwd["pitch_alpha_deg"] == pytest.approx(4.95, abs=0.05)
    back = json.loads(run("kinematics", "--fca", "0", "0.015", "-0.015", "--json").stdout)
    assert back["roll_beta_deg"] == pytest.approx(2.86, abs=0.05)
    assert back["pilot"]["lat_m"] == pytest.approx(0.015)


def test_evaluate_json_with_state_space_and_unstable_design():
    data = json.loads(run("evaluate", "3mass", "--design", "K_P=1,K_I=10", "--json", "--ss").stdout)
    assert data["stable"] is True and data["structure"].startswith("sca=PI")
    assert set(data["channels"]) == {"x_p", "x_R"}
    a = np.array(data["state_space"]["A"])
    assert a.shape[0] == len(data["state_space"]["states"])
    unstable = json.loads(run("evaluate", "3mass", "--design", "f2_f1=3", "--json").stdout)
    assert unstable["stable"] is False and unstable["channels"] == {}


def test_strategies_writes_a_bode_plot(tmp_path):
    png = tmp_path / "strategies.png"
    data = json.loads(run("strategies", "2mass", "--json", "--plot", str(png)).stdout)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert len(data["strategies"]) == 12
    assert {s["f2_f1"] for s in data["strategies"]} == {0.0, 0.33, 1.0, 3.0}


def test_strategies_plot_without_a_path_goes_to_a_results_folder(tmp_path):
    # issue 14, finding 5: `--plot` alone writes into results/strategies/ (git-ignored), not
    # into the current folder; --out moves it; an explicit file name is used as given
    proc = subprocess.run(
        [SWASHLAB, "strategies", "2mass", "--plot"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    png = tmp_path / "results" / "strategies" / "strategies-2mass.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["results"]
    assert proc.stdout.rstrip().endswith("results/strategies/strategies-2mass.png")
    out = tmp_path / "elsewhere"
    data = json.loads(run("strategies", "2mass", "--json", "--out", str(out), "--plot").stdout)
    assert data["plot"] == str(out / "strategies-2mass.png")
    umask = os.umask(0)
    os.umask(umask)
    assert (out / "strategies-2mass.png").stat().st_mode & 0o777 == 0o666 & ~umask


def test_simulate_low_f_reports_pressures_within_supply():
    data = json.loads(run("model", "simulate", "LOW_F", "--duration", "10", "--json").stdout)
    assert data["P_A_range_pa"][1] < 20.7e6 and data["P_B_range_pa"][0] > 0.1e6
    assert data["simulated_phase_lag_deg"] == pytest.approx(data["measured_phase_lag_deg"], abs=0.5)


def test_a_closed_pipe_ends_quietly():
    # `swashlab ... | head -1`: the reader has left before anything is written; no traceback
    # and no "Exception ignored" on stderr.
    proc = subprocess.Popen(
        [SWASHLAB, "model", "ss", "3mass", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert proc.returncode == 141
