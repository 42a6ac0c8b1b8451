"""The quadratic-stability certificate against closed forms, the CasADi model and sampling."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.analysis.evaluation import Design
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.strategies import strategies
from swashlab.design.robustness.certificate import (
    affine_form,
    certify,
    check_ranges,
    common_lyapunov,
    parse_range,
    validate_by_sampling,
    vertex_matrices,
)
from swashlab.design.study.run import design_dict
from swashlab.models import thesis

P = thesis()
MECHANICAL = ["blade_mass", "blade_stiffness", "blade_damping"]
MECHANICAL += ["swashplate_mass", "swashplate_stiffness", "swashplate_damping"]
SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent)) or shutil.which(
    "swashlab"
)


def _box(design, names, pct):
    values = {**design.params.as_dict(), **design.controller.as_dict()}
    return {n: (values[n] * (1 - pct / 100), values[n] * (1 + pct / 100)) for n in names}


def _no_control():
    (strategy,) = [s for s in strategies("3mass", P) if s.sca == "none" and s.f2_f1 == 0]
    return strategy.design


def _rotor_feedback(f2_f1=1.0):
    """2-mass, ideal rotor feedback actuator: stable nominally, limit f2/f1 ≈ 1.25."""
    structure = ControllerStructure(feedback_actuator="ideal")
    return Design("2mass", P, structure, ControllerParameters.default(f2_f1=f2_f1))


def _extended_optimum():
    """The max-bandwidth-extended optimum (values copied from a shipped result)."""
    structure = ControllerStructure(
        sca="PI", feedback_actuator="servo", rotor_velocity_feedback=True, pressure_feedback=True
    )
    controller = ControllerParameters.default(
        sca_kp=0.07617495847444049,
        sca_ki=0.10314151270147054,
        f2_f1=0.7729421435748076,
        rotor_velocity_gain=0.017295275855905123,
        pressure_feedback_gain=3.296901966819846e-10,
    )
    return Design("3mass", P.replace(layshaft_ratio=0.5934355998706183), structure, controller)


def _a_at(design, values):
    plant = {k: v for k, v in values.items() if k in P.names()}
    control = {k: v for k, v in values.items() if k not in plant}
    changed = Design(
        design.kind,
        design.params.replace(**plant),
        design.structure,
        design.controller.replace(**control),
    )
    return changed.state_space().A


@pytest.mark.parametrize("gap, certified", [(0.9, True), (1.1, False)])
def test_lmi_matches_the_oscillator_closed_form(gap, certified):
    # x'' + c x' + k x = 0, k in [k1, k2]: a common quadratic Lyapunov function exists iff
    # sqrt(k2) - sqrt(k1) < c (the Lyapunov inequality's 2x2 determinant, optimised).
    c, k1 = 1.0, 4.0
    k2 = (np.sqrt(k1) + gap * c) ** 2
    mats = np.array([[[0.0, 1.0], [-k, -c]] for k in (k1, k2)])
    result = common_lyapunov(mats, decay_steps=0)
    assert result.found is certified
    assert result.status == ("optimal" if certified else "infeasible")


def test_uncontrolled_3mass_is_certified_over_a_modest_box_and_sampling_agrees():
    design = _no_control()
    cert = certify(design, _box(design, MECHANICAL, 5), samples=4096, decay_steps=2)
    assert cert.certified, cert.message
    assert cert.solver_status == "optimal" and cert.solver == "CLARABEL"
    assert cert.n_vertices == 2**6
    assert 0 < cert.margin <= -cert.vertex_max_real_part
    assert cert.sampled_unstable_fraction == 0.0 and cert.worst_real_part < 0
    assert cert.n_samples == 4096 + 64
    # the returned P is a Lyapunov matrix for the model's own (scaled) state matrix
    a = design.state_space().A
    assert np.linalg.eigvalsh(cert.P)[0] > 0
    assert np.linalg.eigvalsh(a.T @ cert.P + cert.P @ a)[-1] < 0


def test_theta_box_vertices_are_conservative_but_certify_a_small_box():
    design = _no_control()
    box = _box(design, MECHANICAL, 2)
    cert = certify(design, box, vertices="theta-box", decay_steps=0)
    form = affine_form(design, box)
    assert cert.certified and cert.solver_status == "optimal"
    assert cert.n_vertices == 2 ** len(form.theta_names) > 2**6


def test_sampling_unstable_design_is_refused():
    design = _rotor_feedback(1.0)
    box = _box(design, ["rotor_damping", "rotor_stiffness"], 30)
    cert = certify(design, box, samples=4096)
    assert cert.nominal_max_real_part < 0  # stable at the design point
    assert not cert.certified
    assert cert.solver_status == "infeasible"
    assert cert.margin is None and "no certificate" in cert.message
    check = validate_by_sampling(design, box, 4096, seed=1)
    assert check.unstable_fraction > 0.05 and check.worst_real_part > 0
    assert cert.sampled_unstable_fraction > 0.05


def test_shipped_extended_optimum_is_certified_over_a_modest_box():
    design = _extended_optimum()
    cert = certify(design, _box(design, MECHANICAL, 5), samples=2048, decay_steps=0)
    assert cert.certified, cert.message
    assert cert.solver_status == "optimal"
    assert cert.sampled_unstable_fraction == 0.0


def test_nominal_integrator_pole_is_not_certified():
    # a PI SCA with K_I = 0 leaves its integrator as an uncontrollable pole at 0
    design = Design("3mass", P, ControllerStructure(sca="PI"), ControllerParameters.default())
    cert = certify(design, _box(design, ["blade_damping"], 10))
    assert not cert.certified and cert.solver_status == "not run"
    assert "not strictly stable" in cert.message


@pytest.mark.parametrize(
    "design, names",
    [
        (_no_control(), MECHANICAL),
        (_extended_optimum(), [*MECHANICAL, "bulk_modulus", "sca_kp"]),
        (
            _rotor_feedback(0.5),
            ["piston_mass", "rotor_mass", "rotor_stiffness", "chamber_volume", "piston_area"],
        ),
    ],
)
def test_state_matrix_is_affine_in_theta(design, names):
    box = _box(design, names, 20)
    form = affine_form(design, box)
    rng = np.random.default_rng(7)
    low = np.array([box[n][0] for n in names])
    high = np.array([box[n][1] for n in names])
    for u in low + rng.random((12, len(names))) * (high - low):
        exact = _a_at(design, dict(zip(names, u, strict=True)))
        affine = form.matrix(form.theta(u))
        assert np.linalg.norm(affine - exact) <= 1e-10 * np.linalg.norm(exact)
    inverse = {p.name for p in form.parameters if p.inverse}
    assert inverse == {n for n in names if n.endswith(("_mass", "_volume"))}


def test_affine_form_names_the_quantities_of_the_mass_chain():
    design = _no_control()
    form = affine_form(design, _box(design, MECHANICAL, 20))
    names = set(form.theta_names)
    assert {"blade_stiffness/blade_mass", "blade_damping/blade_mass"} <= names
    assert {"swashplate_stiffness/swashplate_mass", "blade_stiffness/swashplate_mass"} <= names
    assert "swashplate_stiffness" in names  # the piston row: its mass is not uncertain
    assert "blade_stiffness" not in names  # the blade spring does not act on the piston


@pytest.mark.parametrize("mode", ["corners", "theta-box"])
def test_vertex_matrices_are_the_model_at_attainable_corners(mode):
    design = _no_control()
    names = ["blade_mass", "blade_stiffness", "swashplate_damping"]
    box = _box(design, names, 20)
    mats, form = vertex_matrices(design, box, mode)
    low, high = form.theta_bounds()
    lows = np.array([box[n][0] for n in names])
    highs = np.array([box[n][1] for n in names])
    matched = 0
    for bits in np.ndindex(*(2,) * len(names)):
        u = np.where(np.array(bits, dtype=bool), highs, lows)
        exact = _a_at(design, dict(zip(names, u, strict=True)))
        if mode == "corners":
            vertex = mats[int("".join(map(str, bits)), 2)]
        else:  # the θ-box vertex this corner maps to, if it is one
            theta = form.theta(u)
            at_high = np.isclose(theta, high, rtol=1e-12)
            if not np.all(at_high | np.isclose(theta, low, rtol=1e-12)):
                continue
            vertex = mats[int("".join("1" if h else "0" for h in at_high), 2)]
        assert np.linalg.norm(vertex - exact) <= 1e-12 * np.linalg.norm(exact)
        matched += 1
    assert matched >= 2


@pytest.mark.parametrize(
    "ranges, fragment",
    [
        ({"blade_mass": (50.0, 40.0)}, "lower bound exceeds upper bound"),
        ({"blade_mass": (-1.0, 40.0)}, "must be > 0"),
        ({"blade_mas": (1.0, 2.0)}, "unknown parameter name"),
        ({"blade_mass": (float("nan"), 40.0)}, "finite"),
        ({"supply_pressure": (2e7, 2.1e7)}, "affine neither"),
        ({"rotor_mass": (40.0, 60.0)}, "does not depend"),
    ],
)
def test_bad_ranges_raise_naming_the_range(ranges, fragment):
    with pytest.raises(ValueError, match=fragment) as info:
        certify(_no_control(), ranges)
    assert str(info.value).startswith(f"range {next(iter(ranges))}")


def test_parse_range_forms():
    design = _no_control()
    assert parse_range("blade_mass=30:50", design) == ("blade_mass", (30.0, 50.0))
    name, (low, high) = parse_range("K_ls=±10%", design)
    assert name == "layshaft_ratio"
    assert (low, high) == pytest.approx((0.9 * P.layshaft_ratio, 1.1 * P.layshaft_ratio))
    assert parse_range("blade_damping=+-5%", design)[1][1] == pytest.approx(1.05 * P.blade_damping)
    assert check_ranges(design, {"K_ls": (0.1, 0.2)}) == {"layshaft_ratio": (0.1, 0.2)}


def _cli(*args):
    assert SWASHLAB, "the swashlab console script is not installed"
    return subprocess.run([SWASHLAB, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "spec, name",
    [
        ("blade_mass=50:40", "blade_mass"),
        ("blade_mass=-1:40", "blade_mass"),
        ("blade_mass=±150%", "blade_mass"),
        ("blade_mas=1:2", "blade_mas"),
        ("blade_damping=nan:200", "blade_damping"),
        ("blade_stiffness=1e4", "blade_stiffness"),
    ],
)
def test_cli_bad_range_is_one_line_and_exit_2(spec, name):
    proc = _cli("certify", "3mass", "--range", spec, "--samples", "0")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "range" in lines[0] and name in lines[0]


def test_cli_certifies_a_study_record(tmp_path):
    record = tmp_path / "result.json"
    record.write_text(json.dumps({"best": {"design": design_dict(_no_control())}}))
    proc = _cli(
        "certify",
        "3mass",
        "--study",
        str(record),
        "--range",
        "blade_damping=±20%",
        "--range",
        "swashplate_damping=150:400",
        "--samples",
        "512",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["certified"] is True and data["solver_status"] == "optimal"
    assert data["n_vertices"] == 4 and data["sampled_unstable_fraction"] == 0.0
    assert data["ranges"]["swashplate_damping"] == [150.0, 400.0]


def test_cli_table_reports_a_refusal():
    proc = _cli(
        "certify",
        "2mass",
        "--design",
        "f2_f1=1",
        "--feedback-actuator",
        "ideal",
        "--range",
        "rotor_damping=±30%",
        "--range",
        "rotor_stiffness=±30%",
        "--samples",
        "1024",
    )
    assert proc.returncode == 0, proc.stderr
    assert "NOT CERTIFIED" in proc.stdout and "infeasible" in proc.stdout
    assert "unstable" in proc.stdout
