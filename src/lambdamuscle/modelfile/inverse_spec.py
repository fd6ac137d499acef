"""The ``[inverse]`` table of a model file (``lambdamuscle inverse``)::

    [inverse]
    targets = { "upper_lip.protrusion" = "2 mm" }    # NAME = value, or { value, weight, scale }
    controls = ["orbicularis_oris:0.4:1.0"]          # MUSCLE[:lo:hi], or r / c of a pair
    regularisation = "none"                           # "activation", "coactivation"
    regularisation_weight = 1e-3
    preferred_coactivation = 0.0
    tolerance = 1e-6                                  # reached: |achieved - wanted| <= tol s
    max_evaluations = 60

Target names are ``PROBE.COMPONENT`` (or ``NODE_SET.COMPONENT``): ``x``, ``y``, ``z`` (the
mean displacement of a displacement probe or node set, m; the reaction force of a reaction
probe, N), ``kx``, ``ky``, ``kz`` (the stiffness dF/dx of the node set, N/m) or
``protrusion`` (-u_x: forward on the face models, whose anterior is -x); ``A-B.x|y|z`` is the
mean displacement of A minus that of B (``upper_lip-lower_lip.z``: the change of the lips'
vertical distance, the aperture).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from lambdamuscle.modelfile.errors import ModelFileError, suggest
from lambdamuscle.modelfile.units import UnitError, parse_quantity

__all__ = ["COMPONENTS", "ControlSpec", "InverseSpec", "TargetSpec", "parse_control",
           "parse_inverse", "parse_target_name"]

COMPONENTS = ("x", "y", "z", "kx", "ky", "kz", "protrusion")
KEYS = ("targets", "controls", "regularisation", "regularisation_weight",
        "preferred_coactivation", "tolerance", "max_evaluations")
_NAME = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:-([A-Za-z_][A-Za-z0-9_]*))?\.([A-Za-z]+)$")


@dataclass
class TargetSpec:
    name: str
    where: str        # probe or node set
    component: str    # one of COMPONENTS
    value: float
    weight: float = 1.0
    scale: float | None = None
    #: ``A-B.z``: the mean displacement of A minus that of B (a lip aperture's change)
    minus: str | None = None


@dataclass
class ControlSpec:
    name: str
    lower: float | None = None
    upper: float | None = None


@dataclass
class InverseSpec:
    targets: list[TargetSpec] = field(default_factory=list)
    controls: list[ControlSpec] = field(default_factory=list)
    regularisation: str = "none"
    regularisation_weight: float = 1e-3
    preferred_coactivation: float = 0.0
    tolerance: float = 1e-6
    max_evaluations: int = 60


def parse_target_name(name: str, path=("inverse", "targets")) -> tuple[str, str, str | None]:
    """'junction.x' -> ('junction', 'x', None); 'upper_lip-lower_lip.z' -> ('upper_lip',
    'z', 'lower_lip') (a difference of mean displacements)."""
    m = _NAME.match(name) if isinstance(name, str) else None
    if m is None or m.group(3) not in COMPONENTS:
        raise ModelFileError(f"a target is named PROBE.COMPONENT with COMPONENT one of "
                             f"{', '.join(COMPONENTS)} (e.g. junction.x), or A-B.x|y|z (the "
                             "displacement of A relative to B)", path=path, value=name)
    if m.group(2) is not None and m.group(3) not in ("x", "y", "z"):
        raise ModelFileError("a difference A-B takes the components x, y, z", path=path,
                             value=name)
    return m.group(1), m.group(3), m.group(2)


def _dimension(component: str) -> str:
    return "length" if component in ("x", "y", "z", "protrusion") else "dimensionless"


def _target_value(value, component: str, path) -> float:
    try:
        return parse_quantity(value, _dimension(component))
    except UnitError as exc:
        raise ModelFileError(str(exc), path=path, value=value) from None


def parse_target(name: str, value, path=("inverse", "targets")) -> TargetSpec:
    """``NAME = value`` or ``NAME = { value, weight, scale }`` (value: a number in SI, or a
    length such as "2 mm"; the unit of a reaction probe's x, y, z is N, of kx.. N/m)."""
    where, comp, minus = parse_target_name(name, (*path, name))
    p = (*path, name)
    weight, scale = 1.0, None
    if isinstance(value, dict):
        unknown = set(value) - {"value", "weight", "scale"}
        if unknown or "value" not in value:
            raise ModelFileError("a target table takes value (required), weight and scale",
                                 path=p, value=value)
        weight = _positive(value.get("weight", 1.0), (*p, "weight"))
        if "scale" in value:
            scale = _positive(_target_value(value["scale"], comp, (*p, "scale")), (*p, "scale"))
        value = value["value"]
    return TargetSpec(name, where, comp, _target_value(value, comp, p), weight, scale, minus)


def _positive(v, path) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
        raise ModelFileError("must be a number > 0", path=path, value=v)
    return float(v)


def parse_control(text, path=("inverse", "controls")) -> ControlSpec:
    """``MUSCLE``, ``MUSCLE:lo:hi`` (or ``r``, ``c`` of a pair), or a table
    ``{ name, lower, upper }``."""
    if isinstance(text, dict):
        unknown = set(text) - {"name", "lower", "upper"}
        if unknown or "name" not in text:
            raise ModelFileError("a control table takes name (required), lower and upper",
                                 path=path, value=text)
        lo, hi = text.get("lower"), text.get("upper")
        for nm, v in (("lower", lo), ("upper", hi)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise ModelFileError("must be a number", path=(*path, nm), value=v)
        return ControlSpec(str(text["name"]), lo, hi)
    if not isinstance(text, str) or not text:
        raise ModelFileError("a control is MUSCLE or MUSCLE:lo:hi (a string) or a table",
                             path=path, value=text)
    parts = text.split(":")
    if len(parts) not in (1, 3) or not parts[0]:
        raise ModelFileError("a control is MUSCLE or MUSCLE:lo:hi, e.g. "
                             "orbicularis_oris:0.4:1.0", path=path, value=text)
    if len(parts) == 1:
        return ControlSpec(parts[0])
    try:
        lo, hi = float(parts[1]), float(parts[2])
    except ValueError:
        raise ModelFileError("the bounds of MUSCLE:lo:hi must be numbers", path=path,
                             value=text) from None
    if not lo < hi:
        raise ModelFileError("the bounds of MUSCLE:lo:hi need lo < hi", path=path, value=text)
    return ControlSpec(parts[0], lo, hi)


def parse_inverse(table: dict | None) -> InverseSpec:
    """The checked ``[inverse]`` table (an empty spec when there is none)."""
    spec = InverseSpec()
    if table is None:
        return spec
    if not isinstance(table, dict):
        raise ModelFileError("must be a table", path=("inverse",), value=table)
    for key in table:
        if key not in KEYS:
            raise ModelFileError(f"unknown key{suggest(key, KEYS)}; allowed: {', '.join(KEYS)}",
                                 path=("inverse", key))
    targets = table.get("targets", {})
    if not isinstance(targets, dict):
        raise ModelFileError("must be a table NAME = value", path=("inverse", "targets"),
                             value=targets)
    spec.targets = [parse_target(k, v) for k, v in targets.items()]
    controls = table.get("controls", [])
    if not isinstance(controls, list):
        raise ModelFileError("must be a list of MUSCLE[:lo:hi]", path=("inverse", "controls"),
                             value=controls)
    spec.controls = [parse_control(c, ("inverse", "controls", i))
                     for i, c in enumerate(controls)]
    reg = table.get("regularisation", "none")
    if reg not in ("none", "activation", "coactivation"):
        raise ModelFileError(f"not allowed{suggest(str(reg), ('activation', 'coactivation'))}; "
                             "allowed: none, activation, coactivation",
                             path=("inverse", "regularisation"), value=reg)
    spec.regularisation = reg
    for key in ("regularisation_weight", "tolerance"):
        if key in table:
            setattr(spec, key, _positive(table[key], ("inverse", key)))
    if "preferred_coactivation" in table:
        v = table["preferred_coactivation"]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ModelFileError("must be a number", path=("inverse", "preferred_coactivation"),
                                 value=v)
        spec.preferred_coactivation = float(v)
    if "max_evaluations" in table:
        v = table["max_evaluations"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ModelFileError("must be an integer >= 1", path=("inverse", "max_evaluations"),
                                 value=v)
        spec.max_evaluations = v
    return spec
