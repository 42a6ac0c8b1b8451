"""Robust stability certificate: one quadratic Lyapunov function for a whole parameter box.

For a design and a box of uncertain parameters this module searches ``P ≻ 0`` with
``AᵀP + P·A ≺ 0`` at every vertex of the box (``A`` is multi-affine in the parameters or their
inverses, read off the CasADi model), checks the solver's answer independently, and compares it
with dense sampling (:func:`validate_by_sampling`). Why the vertices suffice, the two vertex
sets and how to read a result: ``docs/certificate.md``.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any, Literal

import casadi as ca
import numpy as np
import scipy.linalg as sla
from scipy.stats import qmc

from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.stability import is_stable, stable_poles
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.limits import RANGES
from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import (
    DESIGN_ALIASES,
    ControllerParameters,
    ControllerStructure,
)
from swashlab.models import PlantParameters
from swashlab.models.errors import BadInput

__all__ = [
    "AFFINE_RTOL",
    "CHECK_RTOL",
    "MAX_VERTICES",
    "AffineForm",
    "Certificate",
    "LyapunovResult",
    "SamplingCheck",
    "UncertainParameter",
    "affine_form",
    "certify",
    "check_ranges",
    "common_lyapunov",
    "parse_range",
    "validate_by_sampling",
    "vertex_matrices",
]

VertexMode = Literal["corners", "theta-box"]
Ranges = Mapping[str, tuple[float, float]]

AFFINE_RTOL = 1e-9
"""The θ-affine form must reproduce the CasADi ``A`` to this relative (Frobenius) error."""
CHECK_RTOL = 1e-9
"""Independent check: ``λmax(A_vᵀP + P·A_v) < −rtol·‖A_v‖·‖P‖`` and ``λmin(P) > rtol·‖P‖``
(2-norms, balanced coordinates), ``rtol`` = CHECK_RTOL (far above double-precision rounding,
~n·1e-16), or more to cover the affine form's measured error (:func:`common_lyapunov`)."""
MAX_VERTICES = 4096
"""Largest vertex set the SDP is built for (2^12): the count doubles with every parameter."""
_TERM_RTOL = 1e-12  # a θ term whose largest contribution over the box is below this is zero
_PROBE_POINTS = 8  # random box points for the affinity checks
_SOLVERS = ("CLARABEL", "SCS")


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain parameter: its range, and whether ``A`` is affine in it or in 1/it."""

    name: str
    low: float
    high: float
    nominal: float
    inverse: bool

    @property
    def w_bounds(self) -> tuple[float, float]:
        """Bounds of ``w`` (the parameter or its inverse)."""
        if self.inverse:
            return 1.0 / self.high, 1.0 / self.low
        return self.low, self.high

    def w(self, u: np.ndarray) -> np.ndarray:
        """The affine coordinate of the values ``u``: ``1/u`` for an inverse parameter, else u."""
        return 1.0 / u if self.inverse else u


@dataclass(frozen=True)
class AffineForm:
    """``A = A0 + Σ_k θ_k·A_k`` with ``θ_k = ∏_{j ∈ S_k} w_j`` (states scaled, as the model)."""

    parameters: tuple[UncertainParameter, ...]
    monomials: tuple[tuple[int, ...], ...]
    constant: np.ndarray
    coefficients: np.ndarray  # (q, n, n)
    max_error: float  # relative error of the form at the probe points and corners

    @property
    def theta_names(self) -> tuple[str, ...]:
        """A readable name for each monomial of θ."""
        return tuple(_monomial_name(self.parameters, s) for s in self.monomials)

    def theta(self, u: np.ndarray) -> np.ndarray:
        """θ at physical parameter values ``u`` (shape (..., p)) -> (..., q)."""
        u = np.asarray(u, dtype=float)
        w = np.stack([par.w(u[..., j]) for j, par in enumerate(self.parameters)], axis=-1)
        return self._theta_of_w(w)

    def _theta_of_w(self, w: np.ndarray) -> np.ndarray:
        out = [np.prod(w[..., list(s)], axis=-1) for s in self.monomials]
        return np.stack(out, axis=-1) if out else np.zeros((*w.shape[:-1], 0))

    def matrix(self, theta: np.ndarray) -> np.ndarray:
        """``A0 + Σ θ_k·A_k`` for θ of shape (..., q) -> (..., n, n)."""
        return self.constant + np.einsum("...k,kij->...ij", theta, self.coefficients)

    def theta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Each θ component's interval over the box (the interval product of its factors)."""
        lows, highs = [], []
        for s in self.monomials:
            values = [
                math.prod(c) for c in itertools.product(*(self.parameters[j].w_bounds for j in s))
            ]
            lows.append(min(values))
            highs.append(max(values))
        return np.array(lows), np.array(highs)


@dataclass(frozen=True)
class SamplingCheck:
    """Dense sampling of the box: Sobol points plus the 2^p corners."""

    unstable_fraction: float
    """Share of the samples that are not stable (:mod:`~swashlab.design.analysis.stability`)."""
    worst_real_part: float
    """Largest real part of a pole over the samples [rad/s]."""
    worst_point: dict[str, float]
    """The parameter values where it is reached."""
    n_samples: int


@dataclass(frozen=True)
class Certificate:
    """The verdict for one design over one box (margins in 1/s; ``P`` in the model's states)."""

    certified: bool
    message: str
    solver_status: str
    solver: str | None
    margin: float | None
    n_vertices: int
    theta_names: tuple[str, ...]
    vertices: VertexMode
    ranges: dict[str, tuple[float, float]]
    nominal_max_real_part: float
    vertex_max_real_part: float | None
    condition_number: float | None = None
    solve_seconds: float | None = None
    sampled_unstable_fraction: float | None = None
    worst_real_part: float | None = None
    n_samples: int | None = None
    worst_point: dict[str, float] | None = None
    P: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self, *, with_p: bool = False) -> dict[str, Any]:
        """The certificate as JSON-able data, with the Lyapunov matrix P if ``with_p``."""
        data = {
            k: getattr(self, k)
            for k in self.__dataclass_fields__
            if k != "P" and not k.startswith("_")
        }
        data["theta_names"] = list(self.theta_names)
        data["ranges"] = {k: list(v) for k, v in self.ranges.items()}
        if with_p:
            data["P"] = None if self.P is None else self.P.tolist()
        return data


# --- ranges ---------------------------------------------------------------------------------


def _canonical(name: str) -> str:
    return DESIGN_ALIASES.get(name, name)


def _nominal(design: Design, name: str) -> float:
    if name in PlantParameters.names():
        return float(getattr(design.params, name))
    return float(getattr(design.controller, name))


def parse_range(text: str, design: Design) -> tuple[str, tuple[float, float]]:
    """``NAME=LO:HI`` or ``NAME=±PCT%`` (also ``+-PCT%``, relative to the design's value)."""
    name, sep, spec = text.partition("=")
    name, spec = _canonical(name.strip()), spec.strip()
    if not sep or not name:
        raise BadInput(f"range {text!r}: expected NAME=LO:HI or NAME=±PCT%")
    _known(name, text)
    if spec.startswith(("±", "+-")) and spec.endswith("%"):
        number = spec.removeprefix("±").removeprefix("+-")[:-1]
        pct = _number(number, text)
        RANGES["percent"].check(f"range {text}", pct)
        value = _nominal(design, name)
        low, high = sorted((value * (1 - pct / 100), value * (1 + pct / 100)))
        _check_one(design, name, low, high, f"{text} ({low:g}:{high:g})")
        return name, (low, high)
    low_text, colon, high_text = spec.partition(":")
    if not colon:
        raise BadInput(f"range {text!r}: expected NAME=LO:HI or NAME=±PCT%")
    low, high = _number(low_text, text), _number(high_text, text)
    _check_one(design, name, low, high, text)
    return name, (low, high)


def _number(text: str, label: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise BadInput(f"range {label}: {text.strip()!r} is not a number") from None


def _known(name: str, label: str) -> None:
    if name not in PlantParameters.names() and name not in ControllerParameters.names():
        raise BadInput(f"range {label}: unknown parameter name {name!r}")


def check_ranges(design: Design, ranges: Ranges) -> dict[str, tuple[float, float]]:
    """Canonical names -> (lo, hi); ValueError naming the range when one is unusable."""
    out: dict[str, tuple[float, float]] = {}
    if not ranges:
        raise BadInput("ranges: give at least one uncertain parameter")
    for raw, bounds in ranges.items():
        name = _canonical(raw)
        try:
            low, high = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise BadInput(f"range {raw}: expected (lo, hi), got {bounds!r}") from None
        label = f"{raw}={low:g}:{high:g}"
        if name in out:
            raise BadInput(f"range {label}: {name} is given twice")
        _check_one(design, name, low, high, label)
        out[name] = (low, high)
    return out


def _check_one(design: Design, name: str, low: float, high: float, label: str) -> None:
    _known(name, label)
    if not (math.isfinite(low) and math.isfinite(high)):
        raise BadInput(f"range {label}: bounds must be finite numbers")
    if low > high:
        raise BadInput(f"range {label}: lower bound exceeds upper bound")
    for value in (low, high):  # the datasheet's sign rules are intervals: the ends suffice
        try:
            if name in PlantParameters.names():
                design.params.replace(**{name: value})
            else:
                design.controller.replace(**{name: value})
        except ValueError as exc:
            raise BadInput(f"range {label}: {exc}") from None


# --- the affine form from the CasADi model ---------------------------------------------------


@cache
def _a_function(kind: str, structure: ControllerStructure) -> tuple[ca.Function, tuple[str, ...]]:
    model = controlled_linear_model(kind, structure)
    p = ca.SX.sym("p", len(model.parameter_names))
    return ca.Function("A", [p], [model.abcd(p)[0]]), model.parameter_names


def _base_vector(design: Design) -> np.ndarray:
    model = controlled_linear_model(design.kind, design.structure)
    return model.parameter_vector(design.params, design.controller.vector())


def _matrices_at(design: Design, names: Sequence[str], u: np.ndarray) -> np.ndarray:
    """The model's A at parameter values ``u`` (N, p) -> (N, n, n), batched."""
    function, all_names = _a_function(design.kind, design.structure)
    u = np.atleast_2d(np.asarray(u, dtype=float))
    p = np.repeat(_base_vector(design)[:, None], u.shape[0], axis=1)
    for j, name in enumerate(names):
        p[all_names.index(name), :] = u[:, j]
    out = np.array(function.map(u.shape[0])(p), dtype=float)
    n = out.shape[0]
    return out.reshape(n, u.shape[0], n).transpose(1, 0, 2)


def _symbolic_a(design: Design, names: Sequence[str], values: Sequence[ca.SX]) -> ca.SX:
    function, all_names = _a_function(design.kind, design.structure)
    p = ca.SX(ca.DM(_base_vector(design)))
    for name, value in zip(names, values, strict=True):
        p[all_names.index(name)] = value
    return ca.vec(function(p))


def _rel(x: np.ndarray, scale: float) -> float:
    return float(np.linalg.norm(x) / max(scale, np.finfo(float).tiny))


def _classify(design: Design, ranges: dict[str, tuple[float, float]]) -> list[UncertainParameter]:
    """Is A affine in each parameter, or in its inverse? Exact CasADi second derivatives."""
    names = list(ranges)
    u = ca.SX.sym("u", len(names))
    vec_a = _symbolic_a(design, names, [u[j] for j in range(len(names))])
    rng = np.random.default_rng(0)
    low = np.array([ranges[n][0] for n in names])
    high = np.array([ranges[n][1] for n in names])
    probes = low + rng.random((_PROBE_POINTS, len(names))) * (high - low)
    a_probe = ca.Function("a", [u], [vec_a])
    scales = [float(np.linalg.norm(np.array(a_probe(x)))) for x in probes]
    out = []
    for j, name in enumerate(names):
        lo, hi = ranges[name]
        label = f"range {name}={lo:g}:{hi:g}"
        slope = ca.Function("g", [u], [ca.jacobian(vec_a, u[j])])
        if all(
            _rel(np.array(slope(x)) * (hi - lo), s) < _TERM_RTOL
            for x, s in zip(probes, scales, strict=True)
        ):
            raise BadInput(
                f"{label}: the {design.kind} closed loop does not depend on {name} "
                f"(structure {design.structure.key})"
            )
        # the curvature term over the range, relative to A: 0 for the right choice of w
        curvature = ca.Function("h", [u], [ca.jacobian(ca.jacobian(vec_a, u[j]), u[j])])
        linear = max(
            _rel(np.array(curvature(x)) * (hi - lo) ** 2 / 8, s)
            for x, s in zip(probes, scales, strict=True)
        )
        inverse = math.inf
        if lo > 0:
            s_sym = ca.SX.sym("s")
            vec_s = ca.substitute(vec_a, u[j], 1 / s_sym)
            curv_s = ca.Function("hs", [u, s_sym], [ca.jacobian(ca.jacobian(vec_s, s_sym), s_sym)])
            inverse = max(
                _rel(np.array(curv_s(x, 1 / x[j])) * (1 / lo - 1 / hi) ** 2 / 8, sc)
                for x, sc in zip(probes, scales, strict=True)
            )
        if min(linear, inverse) < AFFINE_RTOL:
            out.append(UncertainParameter(name, lo, hi, _nominal(design, name), inverse < linear))
            continue
        raise BadInput(
            f"{label}: the closed-loop A is affine neither in {name} nor in 1/{name}; "
            "the vertex certificate cannot take this parameter"
        )
    return out


def _monomial_name(parameters: Sequence[UncertainParameter], subset: Sequence[int]) -> str:
    num = [parameters[j].name for j in subset if not parameters[j].inverse]
    den = [parameters[j].name for j in subset if parameters[j].inverse]
    top = "·".join(num) or "1"
    if not den:
        return top
    return f"{top}/{den[0]}" if len(den) == 1 else f"{top}/({'·'.join(den)})"


def affine_form(design: Design, ranges: Ranges) -> AffineForm:
    """``A`` written affine in θ (monomials of w), from the model's exact mixed derivatives.

    A multi-affine ``A(w)`` equals its Taylor expansion at the box centre ``c`` with only the
    square-free terms, ``Σ_S ∂_S A(c)·∏_{j∈S}(w_j − c_j)``; expanding the products gives the
    coefficient of each monomial ``∏_{j∈T} w_j``. The form is verified against the model at
    random points and at the corners; ValueError names the ranges when it does not hold.
    """
    checked = check_ranges(design, ranges)
    varying = {k: v for k, v in checked.items() if v[1] > v[0]}
    fixed = {k: v[0] for k, v in checked.items() if v[1] == v[0]}
    design = _with_values(design, fixed)
    params = _classify(design, varying) if varying else []
    p = len(params)
    names = [par.name for par in params]
    w = ca.SX.sym("w", p)
    vec_a = _symbolic_a(
        design, names, [1 / w[j] if par.inverse else w[j] for j, par in enumerate(params)]
    )
    derivatives: dict[int, ca.SX] = {0: vec_a}
    for mask in range(1, 2**p):
        top = mask.bit_length() - 1
        parent = derivatives.get(mask & ~(1 << top))
        if parent is None:
            continue
        child = ca.jacobian(parent, w[top])
        if child.nnz() > 0:
            derivatives[mask] = child
    masks = sorted(derivatives)
    center = np.array([0.5 * sum(par.w_bounds) for par in params])
    values = ca.Function("d", [w], [derivatives[m] for m in masks])(center)
    values = [values] if len(masks) == 1 else values
    n_sq = vec_a.shape[0]
    d = {
        m: np.array(ca.densify(v), dtype=float).reshape(n_sq)
        for m, v in zip(masks, values, strict=True)
    }
    coefficients: dict[int, np.ndarray] = {}
    for mask, dm in d.items():  # expand ∏_{j∈S}(w_j − c_j) into monomials ∏_{j∈T} w_j
        bits = [j for j in range(p) if mask >> j & 1]
        for r in range(len(bits) + 1):
            for kept in itertools.combinations(bits, r):
                t = sum(1 << j for j in kept)
                factor = math.prod(-center[j] for j in bits if j not in kept)
                coefficients[t] = coefficients.get(t, 0.0) + factor * dm
    n = math.isqrt(n_sq)
    a_center = np.linalg.norm(d[0])

    def contribution(mask: int) -> float:
        bound = math.prod(
            max(abs(b) for b in params[j].w_bounds) for j in range(p) if mask >> j & 1
        )
        return float(np.linalg.norm(coefficients[mask]) * bound)

    kept_masks = [m for m in sorted(coefficients) if m and contribution(m) > _TERM_RTOL * a_center]
    form = AffineForm(
        parameters=tuple(params),
        monomials=tuple(tuple(j for j in range(p) if m >> j & 1) for m in kept_masks),
        constant=coefficients.get(0, np.zeros(n_sq)).reshape(n, n, order="F"),
        coefficients=np.array(
            [coefficients[m].reshape(n, n, order="F") for m in kept_masks]
        ).reshape(len(kept_masks), n, n),
        max_error=0.0,
    )
    error = _form_error(design, form)
    if error > AFFINE_RTOL:
        raise BadInput(
            "ranges "
            + ", ".join(f"{k}={v[0]:g}:{v[1]:g}" for k, v in varying.items())
            + f": the closed-loop A is not affine in θ (relative error {error:.2g})"
        )
    return AffineForm(form.parameters, form.monomials, form.constant, form.coefficients, error)


def _form_error(design: Design, form: AffineForm) -> float:
    params = form.parameters
    if not params:
        return 0.0
    rng = np.random.default_rng(1)
    low = np.array([par.low for par in params])
    high = np.array([par.high for par in params])
    points = np.vstack(
        [low + rng.random((4 * _PROBE_POINTS, len(params))) * (high - low), _corners(params)]
    )
    exact = _matrices_at(design, [par.name for par in params], points)
    approx = form.matrix(form.theta(points))
    err = np.linalg.norm(exact - approx, axis=(1, 2)) / np.linalg.norm(exact, axis=(1, 2))
    return float(err.max())


def _corners(params: Sequence[UncertainParameter]) -> np.ndarray:
    return np.array(list(itertools.product(*((par.low, par.high) for par in params)))).reshape(
        -1, len(params)
    )


def _with_values(design: Design, values: Mapping[str, float]) -> Design:
    plant = {k: v for k, v in values.items() if k in PlantParameters.names()}
    control = {k: v for k, v in values.items() if k not in plant}
    return Design(
        design.kind,
        design.params.replace(**plant) if plant else design.params,
        design.structure,
        design.controller.replace(**control) if control else design.controller,
    )


def vertex_matrices(
    design: Design, ranges: Ranges, vertices: VertexMode = "corners"
) -> tuple[np.ndarray, AffineForm]:
    """The vertex state matrices (N, n, n) whose convex hull contains every ``A`` of the box.

    ``"corners"``: the model's A at the 2^p corners of the physical box; ``"theta-box"``: the
    affine form at the 2^q corners of the θ box.
    """
    form = affine_form(design, ranges)
    if vertices == "corners":
        count = 2 ** len(form.parameters)
        _check_count(count, "corners", f"{len(form.parameters)} uncertain parameters")
        fixed = {k: v[0] for k, v in check_ranges(design, ranges).items() if v[0] == v[1]}
        names = [par.name for par in form.parameters]
        return _matrices_at(_with_values(design, fixed), names, _corners(form.parameters)), form
    if vertices == "theta-box":
        q = len(form.monomials)
        _check_count(2**q, "theta-box", f"{q} θ components ({', '.join(form.theta_names)})")
        low, high = form.theta_bounds()
        corners = np.array(list(itertools.product(*zip(low, high, strict=True)))).reshape(-1, q)
        return form.matrix(corners), form
    raise BadInput(f"vertices: unknown {vertices!r}; expected 'corners' or 'theta-box'")


def _check_count(count: int, mode: str, what: str) -> None:
    if count > MAX_VERTICES:
        raise BadInput(
            f"vertices {mode}: {what} give {count} vertices, more than {MAX_VERTICES}; "
            "narrow the uncertain set"
            + (" or use vertices='corners'" if mode == "theta-box" else "")
        )


# --- the SDP ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class LyapunovResult:
    """A common quadratic Lyapunov function for given vertex matrices, or why there is none."""

    found: bool
    status: str
    solver: str | None
    attempts: tuple[str, ...]
    P: np.ndarray | None = field(repr=False)
    margin: float | None
    condition_number: float | None
    seconds: float
    reason: str = ""


def _max_real(a: np.ndarray) -> np.ndarray:
    return np.linalg.eigvals(a).real.max(axis=-1)


_SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {},
    "SCS": {"max_iters": 5000, "eps_abs": 1e-6, "eps_rel": 1e-6},
}


def _solve(
    mats: np.ndarray, solver: str, *, fallback: bool = True
) -> tuple[str, str, list[str], np.ndarray | None]:
    """min γ s.t. I ⪯ P ⪯ γI, A_vᵀP + P·A_v ⪯ −I; the other solver if the first one fails."""
    import cvxpy as cp

    n = mats.shape[1]
    eye = np.eye(n)
    p = cp.Variable((n, n), symmetric=True)
    gamma = cp.Variable()
    constraints = [p >> eye, p << gamma * eye]
    for a in mats:
        product = a.T @ p
        constraints.append(product + product.T << -eye)
    problem = cp.Problem(cp.Minimize(gamma), constraints)
    status, used, attempts = "solver_error", solver, []
    order = [solver] + [s for s in _SOLVERS if s != solver and fallback]
    for name in order:
        used = name
        try:
            with warnings.catch_warnings():  # the status says it: "optimal_inaccurate"
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=name, **_SOLVER_OPTIONS[name])
            status = str(problem.status)
        except cp.error.SolverError as exc:
            status = "solver_error: " + str(exc).splitlines()[0]
        attempts.append(f"{name}: {status}")
        if status in (cp.OPTIMAL, cp.INFEASIBLE):
            break
    value = p.value if status == cp.OPTIMAL else None
    return status, used, attempts, None if value is None else 0.5 * (value + value.T)


def _check(mats: np.ndarray, p: np.ndarray, rtol: float) -> tuple[float | None, str]:
    """Independent check of a solver's P: (decay rate it proves [1/s], or None and why not).

    The decay rate is the largest α with A_vᵀP + P·A_v + 2αP ⪯ 0 at every vertex.
    """
    eig_p = np.linalg.eigvalsh(p)
    if eig_p[0] <= rtol * abs(eig_p[-1]):
        return None, f"P is not positive definite (eigenvalues {eig_p[0]:.3g}..{eig_p[-1]:.3g})"
    lyap = np.einsum("vji,jk->vik", mats, p)
    lyap = lyap + lyap.transpose(0, 2, 1)
    worst = np.linalg.eigvalsh(lyap)[:, -1]
    bound = -rtol * np.linalg.norm(mats, 2, axis=(1, 2)) * eig_p[-1]
    if np.any(worst >= bound):
        v = int(np.argmax(worst - bound))
        return None, (
            f"A_vᵀP + P·A_v is not negative definite at vertex {v} (largest eigenvalue "
            f"{worst[v]:.3g}, tolerance {bound[v]:.3g})"
        )
    r_inv = np.linalg.inv(np.linalg.cholesky(p).T)  # P = RᵀR
    reduced = -np.einsum("ji,vjk,kl->vil", r_inv, lyap, r_inv) / 2.0
    return float(np.linalg.eigvalsh(reduced)[:, 0].min()), ""


@one_blas_thread
def common_lyapunov(
    matrices: np.ndarray,
    *,
    solver: str = "CLARABEL",
    decay_steps: int = 6,
    model_error: float = 0.0,
) -> LyapunovResult:
    """Search P ≻ 0 with A_vᵀP + P·A_v ≺ 0 for every ``matrices[v]`` (an SDP, cvxpy).

    The matrices are first balanced by one diagonal similarity D (powers of 2, exact) and a
    time scale. A solution counts only when the solver says ``optimal`` and the eigenvalue
    check passes (in the balanced coordinates, tolerance :data:`CHECK_RTOL`, widened to
    cover matrices within ``model_error`` (relative, Frobenius) of the vertices). Then
    ``decay_steps`` bisection steps on α (the SDP for A_v + αI) raise the proven decay rate;
    the returned P is the best checked one, in the coordinates of ``matrices``.
    """
    solver = solver.upper()
    if solver not in _SOLVERS:
        raise BadInput(f"solver: unknown {solver!r}; expected one of {', '.join(_SOLVERS)}")
    mats = np.asarray(matrices, dtype=float)
    started = time.perf_counter()
    _, (scale, _) = sla.matrix_balance(mats.mean(axis=0), permute=False, separate=True)
    balanced = mats * scale[None, None, :] / scale[None, :, None]
    # and a time scale centres the spectrum on 1 (log scale); the LMI is homogeneous in A
    magnitudes = np.abs(np.linalg.eigvals(mats.mean(axis=0)))
    rate = float(np.sqrt(max(magnitudes.max(), 1e-300) * max(magnitudes.min(), 1e-300)))
    rate = rate if math.isfinite(rate) and rate > 0 else 1.0
    status, used, attempts, p_bal = _solve(balanced / rate, solver)
    # ‖ΔÃ‖₂ ≤ κ(D)²·sqrt(n)·model_error·‖Ã‖₂; 2‖ΔÃ‖‖P̃‖ must not flip the sign of A_vᵀP + PA_v
    kappa = float(scale.max() / scale.min())
    rtol = max(CHECK_RTOL, 2.0 * math.sqrt(mats.shape[1]) * kappa**2 * model_error)

    def result(found: bool, p, margin, reason: str = "") -> LyapunovResult:
        cond = None
        if p is not None:
            p = p / scale[:, None] / scale[None, :]  # V = x̃ᵀP̃x̃ with x̃ = x/scale
            eig = np.linalg.eigvalsh(p)
            cond = float(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
        seconds = time.perf_counter() - started
        return LyapunovResult(
            found, status, used, tuple(attempts), p, margin, cond, seconds, reason
        )

    if p_bal is None:
        return result(False, None, None)
    margin, why = _check(balanced, p_bal, rtol)
    if margin is None:
        return result(False, p_bal, None, f"the independent check failed: {why}")
    low, high = margin, float(-_max_real(balanced).max())
    eye = np.eye(mats.shape[1])
    for _ in range(decay_steps):
        alpha = 0.5 * (low + high)
        shifted = (balanced + alpha * eye) / rate
        shifted_status, _, _, p_try = _solve(shifted, used, fallback=False)
        better = None if p_try is None else _check(balanced, p_try, rtol)[0]
        if shifted_status == "optimal" and better is not None:
            low = alpha
            if better > margin:
                margin, p_bal = better, p_try
        else:
            high = alpha
    return result(True, p_bal, margin)


@one_blas_thread
def certify(
    design: Design,
    ranges: Ranges,
    *,
    solver: str = "CLARABEL",
    vertices: VertexMode = "corners",
    samples: int = 0,
    seed: int = 0,
    decay_steps: int = 6,
) -> Certificate:
    """Quadratic stability of ``design`` over the box ``ranges`` (name -> (lo, hi)).

    ``samples > 0`` adds :func:`validate_by_sampling` with that many Sobol points. The margin
    is the decay rate α [1/s] proven for every A of the box: ``V = xᵀPx`` obeys
    ``dV/dt ≤ −2αV``, so ``‖x(t)‖ ≤ sqrt(cond P)·e^{−αt}·‖x(0)‖``.
    """
    solver = solver.upper()
    if solver not in _SOLVERS:
        raise BadInput(f"solver: unknown {solver!r}; expected one of {', '.join(_SOLVERS)}")
    checked = check_ranges(design, ranges)
    design = _with_values(design, {k: v[0] for k, v in checked.items() if v[0] == v[1]})
    mats, form = vertex_matrices(design, checked, vertices)
    a_nominal = design.state_space().A
    nominal = float(_max_real(a_nominal))
    base: dict[str, Any] = {
        "n_vertices": len(mats),
        "theta_names": form.theta_names,
        "vertices": vertices,
        "ranges": checked,
        "nominal_max_real_part": nominal,
    }
    sampling = validate_by_sampling(design, checked, samples, seed) if samples > 0 else None
    if sampling is not None:
        base |= {
            "sampled_unstable_fraction": sampling.unstable_fraction,
            "worst_real_part": sampling.worst_real_part,
            "n_samples": sampling.n_samples,
            "worst_point": sampling.worst_point,
        }
    if not is_stable(a_nominal):
        return Certificate(
            certified=False,
            message="no certificate: the nominal design is not strictly stable (largest real "
            f"part of a pole {nominal:.4g} 1/s)",
            solver_status="not run",
            solver=None,
            margin=None,
            vertex_max_real_part=None,
            **base,
        )
    vertex_real = _max_real(mats)
    lyap = common_lyapunov(
        mats, solver=solver, decay_steps=decay_steps, model_error=max(form.max_error, 1e-15)
    )
    base |= {
        "solver_status": lyap.status,
        "solver": lyap.solver,
        "vertex_max_real_part": float(vertex_real.max()),
        "solve_seconds": lyap.seconds,
        "condition_number": lyap.condition_number,
        "P": lyap.P,
    }
    solved = "; ".join(lyap.attempts)
    if not lyap.found:
        reason = lyap.reason or solved
        unstable = int(np.sum(vertex_real >= 0.0))
        if unstable:
            which = "attainable" if vertices == "corners" else "θ-box (maybe unattainable)"
            reason += (
                f"; {unstable} of {len(mats)} {which} vertices are unstable themselves "
                f"(largest real part {vertex_real.max():.4g} 1/s)"
            )
        return Certificate(False, f"no certificate found ({reason})", margin=None, **base)
    which = "corners of the box" if vertices == "corners" else "corners of the θ box"
    message = (
        f"quadratically stable over the whole box: one P ≻ 0 with A_vᵀP + P·A_v ≺ 0 at all "
        f"{len(mats)} {which}, decay rate ≥ {lyap.margin:.4g} 1/s ({solved}; independent "
        "eigenvalue check passed)"
    )
    if sampling is not None and sampling.unstable_fraction > 0:  # a bug: say so loudly
        return Certificate(
            False,
            "certificate contradicted by sampling (an unstable sample inside a certified box; "
            "please report): " + message,
            margin=lyap.margin,
            **base,
        )
    return Certificate(True, message, margin=lyap.margin, **base)


# --- sampling --------------------------------------------------------------------------------


@one_blas_thread
def validate_by_sampling(
    design: Design, ranges: Ranges, n: int = 4096, seed: int = 0
) -> SamplingCheck:
    """Eigenvalues of ``A`` at ``n`` scrambled-Sobol points of the box and at its corners."""
    checked = check_ranges(design, ranges)
    if n < 1:
        raise BadInput(f"samples: must be >= 1, got {n}")
    names = list(checked)
    low = np.array([checked[k][0] for k in names])
    high = np.array([checked[k][1] for k in names])
    sobol = qmc.Sobol(len(names), scramble=True, seed=seed)
    m = max(0, math.ceil(math.log2(n)))
    unit = sobol.random_base2(m)[:n]
    corners = np.array(list(itertools.product(*zip(low, high, strict=True))))
    points = np.vstack([low + unit * (high - low), corners])
    real = np.empty(len(points))
    unstable = np.empty(len(points), dtype=bool)
    chunk = 4096
    for start in range(0, len(points), chunk):
        lam = np.linalg.eigvals(_matrices_at(design, names, points[start : start + chunk]))
        real[start : start + chunk] = lam.real.max(axis=-1)
        unstable[start : start + chunk] = ~stable_poles(lam)
    worst = int(np.argmax(real))
    return SamplingCheck(
        n_samples=len(points),
        unstable_fraction=float(np.mean(unstable)),
        worst_real_part=float(real[worst]),
        worst_point={k: float(v) for k, v in zip(names, points[worst], strict=True)},
    )
