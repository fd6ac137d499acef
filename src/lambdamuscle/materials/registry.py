"""Materials by name, with clear errors for unknown names and parameters."""

from __future__ import annotations

import difflib

from lambdamuscle.materials.base import MaterialError, UncoupledMaterial
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.materials.isotropic import MooneyRivlin, NeoHookean
from lambdamuscle.materials.trans_iso import TransIsoMooneyRivlin

MATERIALS: dict[str, type[UncoupledMaterial]] = {
    cls.name: cls for cls in (NeoHookean, MooneyRivlin, TransIsoMooneyRivlin, Blemker)
}


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def material_class(name: str) -> type[UncoupledMaterial]:
    try:
        return MATERIALS[name]
    except KeyError:
        raise MaterialError(
            f"unknown material {name!r}{_suggest(name, MATERIALS)}; known: {', '.join(MATERIALS)}"
        ) from None


def make_material(name: str, **params) -> UncoupledMaterial:
    """Build a law from its name and parameters, e.g. make_material("neo-hookean", mu=1e3,
    kappa=1e6). Unknown or missing parameters raise MaterialError naming them."""
    cls = material_class(name)
    allowed = cls.parameter_names()
    for key in params:
        if key not in allowed:
            raise MaterialError(
                f"{name}: unknown parameter {key!r}{_suggest(key, allowed)}; "
                f"allowed: {', '.join(allowed)}"
            )
    try:
        return cls(**params)
    except TypeError as exc:
        raise MaterialError(f"{name}: {exc}") from None
