"""Valve and cylinder physics shared by the linear and nonlinear models (SI units).

Valve: a four-edge spool, critically lapped, with a small equivalent null-leakage opening
``x_0`` on every metering edge (thesis 2.5.2.1: "slight amount of leakage"). Edge P->A and B->T
open for x_v > 0, P->B and A->T for x_v < 0. Each edge passes the turbulent orifice flow
``C_d·w·(x_0 + max(±x_v, 0))·sqrt(2·dP/rho)`` (Merritt 3.2).

Linearised at null (x_v = 0, P_A = P_B = (P_S + P_R)/2) this gives Merritt's

    Q_L = K_q·x_v − K_c·P_L,  K_q = C_d·w·sqrt((P_S − P_R)/rho),
                              K_c = C_d·w·x_0 / sqrt(rho·(P_S − P_R)),

and the cylinder ``(V_t/(4·beta))·dP_L/dt = Q_L − A_P·v_p − C_ip·P_L`` with V_t = 2·V_0.
The two smoothings below are exact at null (slope 1/2 of the edge opening, value 0) so the
Jacobian of the nonlinear model equals these coefficients; they only round off the corners
that a variable-step integrator cannot step over.
"""

from __future__ import annotations

import casadi as ca

__all__ = [
    "OPENING_SMOOTHING",
    "PRESSURE_SMOOTHING",
    "edge_opening",
    "flow_gain",
    "flow_pressure_coefficient",
    "orifice_flow",
    "signed_sqrt",
]

OPENING_SMOOTHING = 1e-8
"""Width [m] of the rounded corner of an edge opening max(x, 0); far below x_0 = 1 µm."""

PRESSURE_SMOOTHING = 1e2
"""Pressure [Pa] below which sqrt(dP) is rounded to a linear law (laminar-like); 1e-5 of P_S."""


def edge_opening(x: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """Smooth max(x, 0) [m]: value 0 and slope 1/2 at x = 0, error < 5e-9 m elsewhere."""
    return 0.5 * (x + ca.sqrt(x**2 + OPENING_SMOOTHING**2) - OPENING_SMOOTHING)


def signed_sqrt(dp: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """sign(dp)·sqrt(|dp|) [Pa^0.5], smooth through 0; relative error ~(eps/dp)² at large dp."""
    return dp / (dp**2 + PRESSURE_SMOOTHING**2) ** 0.25


def orifice_flow(
    opening: ca.SX | ca.MX, dp: ca.SX | ca.MX, cd: ca.SX | ca.MX, width, density
) -> ca.SX | ca.MX:
    """Turbulent orifice flow [m³/s] through area width·opening under pressure drop dp."""
    return cd * width * opening * ca.sqrt(2.0 / density) * signed_sqrt(dp)


def flow_gain(p) -> ca.SX | ca.MX:
    """K_q [m²/s] of the critically lapped valve at null (symbolic in the parameters p)."""
    return (
        p.discharge_coefficient
        * p.valve_area_gradient
        * ca.sqrt((p.supply_pressure - p.tank_pressure) / p.fluid_density)
    )


def flow_pressure_coefficient(p) -> ca.SX | ca.MX:
    """K_c [m³/(s·Pa)] at null from the null-leakage opening x_0 (derivation in module doc)."""
    return (
        p.discharge_coefficient
        * p.valve_area_gradient
        * p.valve_null_opening
        / ca.sqrt(p.fluid_density * (p.supply_pressure - p.tank_pressure))
    )
