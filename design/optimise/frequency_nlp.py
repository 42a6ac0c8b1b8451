"""The bandwidth NLP's constraints and their exact Jacobian, evaluated in numpy.

IPOPT's constraints (:mod:`swashlab.design.optimise.ipopt`) are levels |G(jω)|²/|G(0)|² of
the closed loop at a few hundred frequencies. As an MX expression graph every level carries its
own LU of the 2n-real system and its own DC solve, and the Jacobian (seven forward sweeps)
re-factorises each one, so one Jacobian took ~0.2 s (idle) and building the graph ~4 s per plant
sample. Here the matrices and their derivatives in the design come from one compiled SX
function of (design, parameter vector), built once per (model, structure, variables) and reused
by every start, every plant sample and every exchange round; the frequency responses are batched
complex solves, and the derivatives follow from the adjoint identity

    dG/dz = dc·x + yᵀ(dA·x + db) + dd,   dG/dω = −j·yᵀx,   x = (jωI − A)⁻¹b, yᵀ = c(jωI − A)⁻¹,

exact to rounding (tests compare values and Jacobian with the MX formulation), and with one
eigendecomposition per loop, (jωI − A)⁻¹ = V·diag(1/(jω − λ))·V⁻¹, each frequency costs O(n²)
(an LU per frequency when V is ill-conditioned). The constraint vector is the MX
formulation's, in its order, so IPOPT sees the same problem.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from functools import cache

import casadi as ca
import numpy as np

from swashlab.design.analysis.compiled import batch_function
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters, thesis
from swashlab.models.errors import BadInput
from swashlab.models.plants import PlantKind
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "ConstraintCallback",
    "MatrixFunction",
    "SampleConstraints",
    "matrix_function",
    "usage_scales",
]

HALF = 10 ** (-3.0 / 10.0)  # −3 dB exactly (MATLAB bandwidth)


class MatrixFunction:
    """(z, p) → A, B, C, D of the controlled loop and of the loop broken at the valve, with
    their derivatives in the design variables z (physical units); p is the full parameter
    vector (plant, then controller), whose entries at the variables' positions are ignored."""

    def __init__(self, kind: PlantKind, structure: ControllerStructure, variables: tuple) -> None:
        model = controlled_linear_model(kind, structure)
        broken = controlled_linear_model(kind, structure, break_at_valve=True)
        names = model.parameter_names
        unknown = [v for v in variables if v not in names]
        if unknown:
            raise BadInput(f"design variable {unknown[0]}: not a parameter of the model")
        self.model, self.broken = model, broken
        self.index = [names.index(v) for v in variables]
        z = ca.SX.sym("z", len(variables))
        p = ca.SX.sym("p", len(names))
        entries = [p[i] for i in range(len(names))]
        for k, i in enumerate(self.index):
            entries[i] = z[k]
        pv = ca.vertcat(*entries)
        mats = [*model.abcd(pv), *broken.abcd(pv)]
        self.shapes = [m.shape for m in mats]
        jacs = [ca.jacobian(ca.vec(m), z) for m in mats]
        self.function = ca.Function("fca_matrices", [z, p], [*mats, *jacs])
        # the same outputs as one dense row of one input (z, p), compiled to C: converting the
        # 16 outputs from DM cost ~9x the evaluation itself
        zp = ca.SX.sym("zp", len(variables) + len(names))
        parts = [
            ca.densify(ca.vec(m)) for m in self.function(zp[: len(variables)], zp[len(variables) :])
        ]
        sizes = np.cumsum([0, *(part.numel() for part in parts)])
        self._slices = [slice(a, b) for a, b in itertools.pairwise(sizes)]
        flat = ca.Function("fca_matrices_rows", [zp], [ca.vertcat(*parts)])
        p_thesis = model.parameter_vector(thesis(), ControllerParameters.default().vector())
        self.rows = batch_function(flat, check=np.r_[p_thesis[self.index], p_thesis])
        self.outputs = [s.name for s in model.outputs]
        self.inputs = [s.name for s in model.inputs]
        self.broken_outputs = [s.name for s in broken.outputs]
        self.broken_inputs = [s.name for s in broken.inputs]
        self.n_z = len(variables)

    def parameter_vector(self, params: PlantParameters, controller: ControllerParameters):
        """The numeric parameter vector of ``params`` and ``controller``."""
        return self.model.parameter_vector(params, controller.vector())

    def __call__(self, z: np.ndarray, p: np.ndarray) -> tuple[list, list]:
        """([A, B, C, D, A_b, B_b, C_b, D_b], their derivatives shaped (n_z, rows, cols))."""
        y = self.rows(np.concatenate([np.ravel(z), np.ravel(p)])[None, :])[0]
        vecs = [y[sl] for sl in self._slices]  # vec is column-major; the layouts of np.array(DM)
        mats, ders = [], []
        for (rows, cols), m, jac in zip(self.shapes, vecs[:8], vecs[8:], strict=True):
            mats.append(np.ascontiguousarray(m.reshape(cols, rows).T))
            j = np.ascontiguousarray(jac.reshape(self.n_z, rows * cols).T)
            ders.append(j.reshape(cols, rows, self.n_z).transpose(2, 1, 0))
        return mats, ders


@cache
def matrix_function(
    kind: PlantKind, structure: ControllerStructure, variables: tuple[str, ...]
) -> MatrixFunction:
    """The compiled :class:`MatrixFunction`, built once per model, structure and variables."""
    return MatrixFunction(kind, structure, variables)


MODAL_COND_MAX = 1e6
"""Largest condition number of the eigenvector matrix for the modal responses (their rounding
error is about this times the machine epsilon); above it, one LU per frequency instead."""


def _modes(a: np.ndarray):
    """(λ, V, V⁻¹) of ``a``, or None when V is too ill-conditioned to use."""
    lam, v = np.linalg.eig(a)
    if not np.all(np.isfinite(lam)) or np.linalg.cond(v) > MODAL_COND_MAX:
        return None
    return lam, v, np.linalg.inv(v)


def _response(a, b, c, d, da, db, dc, dd, w, modes=None):
    """G(jw) (K,), dG/dz (K, n_z), dG/dw (K,) for a SISO path; w [rad/s] of shape (K,).

    With ``modes`` (:func:`_modes` of ``a``) x and y cost O(n²) a frequency, as
    (jωI − A)⁻¹ = V·diag(1/(jω − λ))·V⁻¹; without, one inverse (LU) a frequency.
    """
    n, nz = a.shape[0], da.shape[0]
    if modes is not None:
        lam, v, vinv = modes
        r = 1.0 / (1j * w[:, None] - lam[None, :])  # (K, n)
        x = (r * (vinv @ b)[None, :]) @ v.T  # x = (jωI − A)⁻¹ b
        y = (r * (c @ v)[None, :]) @ vinv  # yᵀ = c (jωI − A)⁻¹
    else:
        inv = np.linalg.inv(1j * w[:, None, None] * np.eye(n) - a)  # one LU for x and y
        x = inv @ b  # (K, n)
        y = c @ inv  # (K, n)
    g = x @ c + d
    da_x = (da.reshape(nz * n, n) @ x.T).reshape(nz, n, w.size)  # dA_k·x, (n_z, n, K)
    dg = x @ dc.T + np.einsum("Ki,kiK->Kk", y, da_x, optimize=False) + y @ db.T + dd[None, :]
    dw = -1j * np.sum(y * x, axis=1)
    return g, dg, dw


def _dc(a, b, c, d, da, db, dc, dd):
    """Signed DC gain d − c A⁻¹ b and its derivative in z."""
    x0 = np.linalg.solve(a, b)
    y0 = np.linalg.solve(a.T, c)
    g0 = d - c @ x0
    dg0 = dd - dc @ x0 - (db - da @ x0) @ y0
    return g0, dg0


class SampleConstraints:
    """The smooth constraints of one plant sample (``ipopt._sample_constraints``'s, in order):
    values and derivatives in z, in the crossing ω_b and in the usage frequency [rad/s]."""

    def __init__(
        self, problem, params: PlantParameters, usage_scale: Sequence, peak_backoff_db: float
    ) -> None:
        self.problem = problem
        self.peak_backoff_db = peak_backoff_db
        self.fun = matrix_function(problem.kind, problem.structure, tuple(problem.variables))
        self.p = self.fun.parameter_vector(params, problem.controller)
        self.usage_scale = list(usage_scale)  # (signal, (amp·scale/limit)²)
        self.grid = 2 * np.pi * np.asarray(problem.grid_hz)
        self.loop_grid = 2 * np.pi * np.asarray(problem.loop_grid_hz)

    def bounds(self, passband: np.ndarray) -> tuple[list, list]:
        """(lbg, ubg) in the order of :meth:`evaluate`."""
        lbg, ubg = [0.0], [0.0]
        lbg += [0.0] * passband.size
        ubg += [math.inf] * passband.size
        for _ in self.problem.peak_max_db:
            lbg += [-math.inf] * self.grid.size
            ubg += [0.0] * self.grid.size
        if self.problem.phase_margin_min_deg is not None:
            lbg += [0.0] * self.loop_grid.size
            ubg += [math.inf] * self.loop_grid.size
        lbg += [-math.inf] * len(self.usage_scale)
        ubg += [0.0] * len(self.usage_scale)
        return lbg, ubg

    def evaluate(self, z: np.ndarray, w_b: float, w_u: float, passband: np.ndarray):
        """(g, dg/dz, dg/dω_b, dg/dω_u) at design z, crossing w_b and usage frequency w_u."""
        problem = self.problem
        (a, bm, cm, dm, ab, bb, cb, dbm), (da, dbz, dcz, ddz, dab, dbb, dcb, ddb) = self.fun(
            np.asarray(z, float), self.p
        )
        i = self.fun.inputs.index("x_i")
        nz = z.size
        modes, broken_modes = _modes(a), _modes(ab)  # one eigendecomposition per loop

        def path(output):
            o = self.fun.outputs.index(output)
            return (a, bm[:, i], cm[o, :], dm[o, i], da, dbz[:, :, i], dcz[:, o, :], ddz[:, o, i])

        def level(output, w):
            args = path(output)
            g0, dg0 = _dc(*args)
            g, dg, dw = _response(*args, w, modes)
            mag = np.abs(g) ** 2
            lvl = mag / g0**2
            dlvl = 2 * np.real(np.conj(g)[:, None] * dg) / g0**2 - 2 * lvl[:, None] * dg0 / g0
            dlw = 2 * np.real(np.conj(g) * dw) / g0**2
            return lvl, dlvl, dlw

        values, dz, dwb, dwu = [], [], [], []
        out = problem.output
        fr = np.r_[1.0, passband]
        lvl, dl, dlw = level(out, fr * w_b)
        values.append(lvl - HALF)
        dz.append(dl)
        dwb.append(dlw * fr)
        dwu.append(np.zeros(fr.size))
        for output, peak_db in problem.peak_max_db.items():
            bound = 10 ** ((peak_db - self.peak_backoff_db) / 10)
            lvl, dl, _ = level(output, self.grid)
            values.append(lvl - bound)
            dz.append(dl)
            dwb.append(np.zeros(self.grid.size))
            dwu.append(np.zeros(self.grid.size))
        if problem.phase_margin_min_deg is not None:
            radius = 2 * math.sin(math.radians(problem.phase_margin_min_deg) / 2)
            o = self.fun.broken_outputs.index("x_v_cmd")
            j = self.fun.broken_inputs.index("x_v_break")
            g, dg, _ = _response(
                ab,
                bb[:, j],
                cb[o, :],
                dbm[o, j],
                dab,
                dbb[:, :, j],
                dcb[:, o, :],
                ddb[:, o, j],
                self.loop_grid,
                broken_modes,
            )
            one = 1 - g  # 1 + L with L = −G_broken
            values.append(np.abs(one) ** 2 - radius**2)
            dz.append(-2 * np.real(np.conj(one)[:, None] * dg))
            dwb.append(np.zeros(self.loop_grid.size))
            dwu.append(np.zeros(self.loop_grid.size))
        for signal, k in self.usage_scale:
            g, dg, dw = _response(*path(signal), np.array([w_u]), modes)
            values.append(k * np.abs(g) ** 2 - 1.0)
            dz.append(k * 2 * np.real(np.conj(g)[:, None] * dg))
            dwb.append(np.zeros(1))
            dwu.append(k * 2 * np.real(np.conj(g) * dw))
        return (
            np.concatenate(values),
            np.concatenate(dz).reshape(-1, nz),
            np.concatenate(dwb),
            np.concatenate(dwu),
        )


def usage_scales(problem) -> list[tuple[str, float]]:
    """(signal, (amplitude·scale/limit)²) of every usage limit the problem sets."""
    amp = problem.usage_amplitude_m
    out = []
    for signal, limit, scale in (
        ("x_v", problem.sine_spool_max_m, 1.0),
        ("Q_L", problem.sine_flow_max_l_per_min, M3_PER_S_TO_L_PER_MIN),
        ("x_p", problem.sine_travel_max_m, 1.0),
    ):
        if limit is not None:
            out.append((signal, (amp * scale / limit) ** 2))
    return out


class ConstraintCallback(ca.Callback):
    """g(x) for CasADi's nlpsol from a numpy function ``fun(x) -> (g, jac)``, with its exact
    Jacobian (the last evaluation is kept, so g and its Jacobian at one x cost one pass)."""

    def __init__(self, name: str, fun, n_x: int, n_g: int) -> None:
        ca.Callback.__init__(self)
        self.fun, self.n_x, self.n_g = fun, n_x, n_g
        self._last: tuple[bytes, tuple] | None = None
        self._jacobian = None
        self.construct(name, {"enable_fd": False})

    def values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g, dg/dx) at x, reusing the last call's when x is the same."""
        key = np.asarray(x, float).tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.fun(np.asarray(x, float)))
        return self._last[1]

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n_x, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n_g, 1)

    def eval(self, arg):
        return [self.values(np.array(arg[0]).ravel())[0]]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _JacobianCallback(name, self, opts)
        return self._jacobian


class _JacobianCallback(ca.Callback):
    """dg/dx of a :class:`ConstraintCallback` (inputs: x and the nominal g)."""

    def __init__(self, name: str, parent: ConstraintCallback, opts) -> None:
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, {"enable_fd": False})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.parent.n_x if i == 0 else self.parent.n_g, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.parent.n_g, self.parent.n_x)

    def eval(self, arg):
        return [self.parent.values(np.array(arg[0]).ravel())[1]]
