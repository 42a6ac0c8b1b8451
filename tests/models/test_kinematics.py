"""Tests of swashplate kinematics against thesis tables 1.3 and 3.7 and the eq. 2.137/2.138 errata.

Tolerances: 1e-12 m on displacements and round trips is a few hundred ulps of the cm-scale
values (only a handful of float operations and one 3×3 solve are involved). The ±0.05° on angles
reflects that the thesis reports them to two decimals read off section 3.2 (4.95°, 2.86°) while
the exact values are 4.968° and 2.866°.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swashlab.models.kinematics import (
    BENCH_STEP_TESTS,
    MIXING,
    SwashplateGeometry,
    fca_displacements_to_pilot,
    fca_inputs_to_displacements,
    pilot_to_fca_displacements,
    pilot_to_fca_inputs,
    swashplate_attitude,
)

MM = 1e-3
ATOL = 1e-12  # m, see module docstring
ANGLE_TOL_DEG = 0.05  # thesis angles are quoted to two decimals

# Expected FCA cylinder displacements (F, L, R) of table 3.7 for b/a = 1.5.
EXPECTED_D = {
    "FWD_CYC": (-30 * MM, 15 * MM, 15 * MM),
    "AFT_CYC": (30 * MM, -15 * MM, -15 * MM),
    "LEFT_CYC": (0.0, -15 * MM, 15 * MM),
    "RIGHT_CYC": (0.0, 15 * MM, -15 * MM),
    "UP_COL": (15 * MM, 15 * MM, 15 * MM),
    "DOWN_COL": (-15 * MM, -15 * MM, -15 * MM),
}


def test_mixing_is_table_1_3() -> None:
    np.testing.assert_array_equal(MIXING, [[1, -2, 0], [1, 1, 1], [1, 1, -1]])
    with pytest.raises(ValueError):
        MIXING[0, 0] = 2.0  # module constant is read-only


def test_table_1_3_unit_lon_input() -> None:
    np.testing.assert_allclose(
        pilot_to_fca_displacements(0.0, 15 * MM, 0.0), [-30 * MM, 15 * MM, 15 * MM], atol=ATOL
    )


@pytest.mark.parametrize("name", sorted(BENCH_STEP_TESTS))
def test_table_3_7_fca_displacements(name: str) -> None:
    d = fca_inputs_to_displacements(BENCH_STEP_TESTS[name])
    np.testing.assert_allclose(d, EXPECTED_D[name], rtol=0, atol=ATOL)


def test_fwd_cyc_attitude() -> None:
    d = fca_inputs_to_displacements(BENCH_STEP_TESTS["FWD_CYC"])
    np.testing.assert_allclose(d, [-30 * MM, 15 * MM, 15 * MM], rtol=0, atol=ATOL)
    att = swashplate_attitude(d)
    assert att.pitch_deg == pytest.approx(4.95, abs=ANGLE_TOL_DEG)
    assert att.pitch_rad == pytest.approx(math.asin(0.045 / (1.5 * 0.6 / math.sqrt(3))), abs=1e-14)
    assert att.pitch_rad > 0  # forward LON retracts the forward FCA → positive pitch (fig. 1.5)
    assert att.roll_rad == pytest.approx(0.0, abs=1e-14)
    assert att.heave_m == pytest.approx(0.0, abs=ATOL)


def test_right_cyc_attitude() -> None:
    d = fca_inputs_to_displacements(BENCH_STEP_TESTS["RIGHT_CYC"])
    assert d[1] == pytest.approx(15 * MM, abs=ATOL)  # left extends
    assert d[2] == pytest.approx(-15 * MM, abs=ATOL)  # right retracts
    att = swashplate_attitude(d)
    assert att.roll_deg == pytest.approx(2.86, abs=ANGLE_TOL_DEG)
    assert att.roll_rad == pytest.approx(math.asin(0.030 / 0.600), abs=1e-14)
    assert att.pitch_rad == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("name", sorted(BENCH_STEP_TESTS))
def test_table_3_7_round_trip(name: str) -> None:
    x = np.array(BENCH_STEP_TESTS[name])
    col, lon, lat = fca_displacements_to_pilot(fca_inputs_to_displacements(x))
    # each bench test is a pure ±15 mm "d" on one axis
    assert sorted(abs(v) for v in (col, lon, lat)) == pytest.approx([0, 0, 15 * MM], abs=ATOL)
    np.testing.assert_allclose(pilot_to_fca_inputs(col, lon, lat), x, rtol=0, atol=ATOL)


def test_random_round_trip_broadcast() -> None:
    rng = np.random.default_rng(20240617)
    d = rng.uniform(-0.04, 0.04, size=(3, 50))
    col, lon, lat = fca_displacements_to_pilot(d)
    assert np.shape(col) == (50,)
    np.testing.assert_allclose(pilot_to_fca_displacements(col, lon, lat), d, rtol=0, atol=ATOL)


def test_pilot_inputs_broadcast_with_scalars() -> None:
    lon = np.linspace(-10 * MM, 10 * MM, 5)
    d = pilot_to_fca_displacements(0.0, lon, 0.0)
    assert d.shape == (3, 5)
    att = swashplate_attitude(d)
    assert np.shape(att.pitch_rad) == (5,)
    assert np.all(np.diff(att.pitch_rad) > 0)  # monotonic in LON


@pytest.mark.parametrize("col", [-20 * MM, 0.0, 7 * MM, 25 * MM])
def test_collective_is_pure_heave(col: float) -> None:
    d = pilot_to_fca_displacements(col, 0.0, 0.0)
    np.testing.assert_allclose(d, [col, col, col], rtol=0, atol=ATOL)
    att = swashplate_attitude(d)
    assert att.pitch_rad == pytest.approx(0.0, abs=1e-14)
    assert att.roll_rad == pytest.approx(0.0, abs=1e-14)
    assert att.heave_m == pytest.approx(col, abs=ATOL)


def test_custom_geometry_lever_ratio() -> None:
    geo = SwashplateGeometry(side_length=0.5, lever_ratio_b_over_a=2.0)
    np.testing.assert_allclose(
        fca_inputs_to_displacements([0.01, 0.0, -0.01], geo), [-0.02, 0.0, 0.02], atol=ATOL
    )
    assert swashplate_attitude([0.0, 0.01, -0.01], geo).roll_rad == pytest.approx(
        math.asin(0.02 / 0.5), abs=1e-14
    )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"side_length": -1.0}, "side_length"),
        ({"side_length": 0.0}, "side_length"),
        ({"side_length": math.nan}, "side_length"),
        ({"lever_ratio_b_over_a": -1.5}, "lever_ratio_b_over_a"),
        ({"lever_ratio_b_over_a": math.inf}, "lever_ratio_b_over_a"),
    ],
)
def test_geometry_validation(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=f"parameter {field}:"):
        SwashplateGeometry(**kwargs)


def test_geometry_message_format() -> None:
    with pytest.raises(ValueError, match=r"^parameter side_length: must be > 0 m, got -1\.0$"):
        SwashplateGeometry(side_length=-1.0)


def test_nan_inputs_rejected() -> None:
    with pytest.raises(ValueError, match="input lon: must be finite"):
        pilot_to_fca_displacements(0.0, math.nan, 0.0)
    with pytest.raises(ValueError, match="input displacements: must be finite"):
        swashplate_attitude([0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="input x_i: must be finite"):
        fca_inputs_to_displacements([0.0, 0.0, math.inf])
    with pytest.raises(ValueError, match="input displacements: first axis"):
        swashplate_attitude([0.0, 0.0])


def test_impossible_geometry_rejected() -> None:
    # 0.6 m roll arm: a 0.7 m L-R difference cannot be reached by a rigid plate
    with pytest.raises(ValueError, match=r"roll_rad: .*side_length 0\.6 m"):
        swashplate_attitude([0.0, 0.35, -0.35])
    # pitch arm 3R/2 = 0.52 m
    with pytest.raises(ValueError, match=r"pitch_rad: .*side_length"):
        swashplate_attitude([-0.6, 0.0, 0.0])


def test_thesis_eq_2_138_erratum() -> None:
    """Thesis eq. 2.138 as printed, 2|D2 − D3|/(√3·R) with R = s/√3, doubles the roll angle."""
    s = 0.600
    r = s / math.sqrt(3)
    d = fca_inputs_to_displacements(BENCH_STEP_TESTS["RIGHT_CYC"])
    printed = math.degrees(math.asin(2 * abs(d[1] - d[2]) / (math.sqrt(3) * r)))
    assert printed == pytest.approx(math.degrees(math.asin(2 * 0.030 / 0.600)), abs=1e-12)
    assert printed == pytest.approx(5.74, abs=0.005)
    corrected = swashplate_attitude(d).roll_deg
    assert corrected == pytest.approx(2.86, abs=ANGLE_TOL_DEG)  # thesis's reported value
    assert printed > 1.99 * corrected  # ≈ 2× (asin is slightly super-linear)


def test_thesis_eq_2_137_sign_erratum() -> None:
    """Eq. 2.137's sign D1 − (D2+D3)/2 would make forward LON negative pitch, against fig. 1.5."""
    d = pilot_to_fca_displacements(0.0, 15 * MM, 0.0)
    assert d[0] - (d[1] + d[2]) / 2 < 0
    assert swashplate_attitude(d).pitch_rad > 0
