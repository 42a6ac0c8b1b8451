"""Which plant parameters each model kind reads, and the refusal of an override it would ignore.

A 3-mass model has no ``rotor_mass`` (it splits the rotor into swashplate and blades), so an
override of it would change nothing but the printed datasheet row. The set a kind reads is
derived from the model itself: the parameter symbols its linear and nonlinear CasADi
expressions (``rhs`` and outputs) depend on, plus the hardware limits every usage check reads
(:data:`LIMIT_PARAMETERS`). An override outside that set is refused with one line that names it,
says what it means for this kind and lists what the kind reads.

>>> check_overrides("3mass", ["blade_mass"])
>>> unread("3mass", ["rotor_mass"])[1].split(";")[:2]
['not read by the 3mass model', ' its 3mass counterpart is swashplate_mass + blade_mass']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from functools import cache

from .errors import BadInput
from .parameters import PlantParameters, suggest, thesis
from .plants import KINDS, PlantKind

__all__ = [
    "LIMIT_PARAMETERS",
    "check_overrides",
    "check_parameters",
    "parameters_read",
    "unread",
]

LIMIT_PARAMETERS: frozenset[str] = frozenset(
    {"valve_max_opening", "pump_flow", "fca_count", "piston_half_stroke"}
)
"""Parameters the usage checks read for every kind (spool, pump share, stroke limits)."""

_COUNTERPARTS: dict[PlantKind, dict[str, str]] = {
    "3mass": {
        "rotor_mass": "swashplate_mass + blade_mass",
        "rotor_stiffness": "blade_stiffness (the 2.4 Hz rotor mode is the blade mode)",
        "rotor_damping": "blade_damping",
        "one_mass_total_mass": "piston_mass + swashplate_mass + blade_mass",
    },
    "2mass": {
        "swashplate_mass": "rotor_mass (swashplate and blades lumped: M_R = M_S + M_B)",
        "blade_mass": "rotor_mass (swashplate and blades lumped: M_R = M_S + M_B)",
        "blade_stiffness": "rotor_stiffness",
        "blade_damping": "rotor_damping",
        "swashplate_stiffness": "none: the 2-mass model has no swashplate mode",
        "swashplate_damping": "none: the 2-mass model has no swashplate mode",
        "one_mass_total_mass": "piston_mass + rotor_mass",
    },
    "1mass": {
        "piston_mass": "one_mass_total_mass (M_1 = M_P + M_R)",
        "rotor_mass": "one_mass_total_mass (M_1 = M_P + M_R)",
        "piston_viscous_friction": "one_mass_load_damping",
    },
}


@cache
def parameters_read(kind: PlantKind) -> frozenset[str]:
    """The plant parameters the ``kind`` model reads: its CasADi symbols (linear and nonlinear
    hydraulics, open and closed loop) and :data:`LIMIT_PARAMETERS`."""
    import casadi as ca

    from .plants import build

    names = PlantParameters.names()
    used: set[str] = set(LIMIT_PARAMETERS)
    for hydraulics in ("linear", "nonlinear"):
        for loop in ("open", "closed"):
            system = build(kind, loop=loop, hydraulics=hydraulics)  # type: ignore[arg-type]
            expr = ca.vertcat(system.rhs, system.y)
            used.update(n for i, n in enumerate(names) if ca.depends_on(expr, system.p[i]))
    return frozenset(used)


def _shared() -> frozenset[str]:
    return frozenset.intersection(*(parameters_read(k) for k in KINDS))


def unread(kind: PlantKind, names: Iterable[str]) -> tuple[str, str] | None:
    """(name, why) for the first (datasheet order) of ``names`` that ``kind`` does not read:
    its counterpart in this kind where it has one, a did-you-mean, and what the kind reads."""
    names = set(names)
    if kind not in KINDS or not names:
        return None  # the model builder names an unknown kind
    read = parameters_read(kind)
    order = {n: i for i, n in enumerate(PlantParameters.names())}
    bad = sorted(names - read, key=lambda n: (order.get(n, len(order)), n))
    if not bad:
        return None
    name = bad[0]
    shared = _shared()
    own = [n for n in PlantParameters.names() if n in read - shared]
    listing = (
        f"the {kind} model reads {', '.join(own)} and the {len(shared)} shared fluid, valve, "
        f"cylinder, lever and limit parameters (swashlab model show {kind})"
    )
    if name not in order:
        return name, f"unknown parameter name{suggest(name, order)}; {listing}"
    meaning = _COUNTERPARTS.get(kind, {}).get(name)
    hint = f"; its {kind} counterpart is {meaning}" if meaning else suggest(name, own)
    return name, f"not read by the {kind} model{hint}; {listing}"


def check_overrides(kind: PlantKind, names: Iterable[str]) -> None:
    """:class:`BadInput` naming the first of ``names`` that ``kind`` ignores (:func:`unread`)."""
    problem = unread(kind, names)
    if problem is not None:
        raise BadInput(f"parameter {problem[0]}: {problem[1]}")


@cache
def _defaults() -> Mapping[str, float]:
    return thesis().as_dict()


def check_parameters(kind: PlantKind, params: PlantParameters) -> None:
    """:class:`BadInput` when ``params`` sets a non-default value that ``kind`` does not read
    (the Python API's ``Design(kind, thesis(...))``: the override would change nothing)."""
    if kind not in KINDS:
        return
    defaults = _defaults()
    changed = [n for n, v in params.as_dict().items() if v != defaults[n]]
    if not changed:
        return
    check_overrides(kind, changed)
