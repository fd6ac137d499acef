"""A law's numbers as UFL constants.

Forms are built on a *symbolic copy* of a parameter dataclass: the same object with every
float field replaced by a ``dolfinx.fem.Constant``. A law that reads ``self.mu`` or
``c.mu`` (or ``c["mu"]``) then always reads the constant, whose value can change between
steps without recompiling; no number compiles into a form as a fixed value.
"""

from __future__ import annotations

import copy
from dataclasses import fields, is_dataclass

from lambdamuscle._dolfinx import PETSc, dolfinx


class Parameters:
    """A law's numbers as UFL constants, read as attributes (``p.sigma_max``); the
    constants' values may change between steps without recompiling (``p.set(name, v)``)."""

    def __init__(self, mesh, values: dict[str, float]):
        object.__setattr__(self, "_c", {
            k: dolfinx.fem.Constant(mesh, PETSc.ScalarType(float(v))) for k, v in values.items()})

    def __getattr__(self, name: str):
        try:
            return self._c[name]
        except KeyError:
            raise AttributeError(f"no numeric parameter {name!r} (have: "
                                 f"{', '.join(sorted(self._c))})") from None

    def __getitem__(self, name: str):
        return self._c[name]

    def __contains__(self, name: str) -> bool:
        return name in self._c

    def __setattr__(self, name, value):
        raise AttributeError("Parameters are read-only; use set(name, value)")

    def set(self, name: str, value: float) -> None:
        self._c[name].value = float(value)

    def names(self) -> list[str]:
        return list(self._c)


def numeric_fields(obj) -> dict[str, float]:
    """The float-valued init fields of a dataclass (the numbers a form may use)."""
    if not is_dataclass(obj):
        raise TypeError(f"{type(obj).__name__} is not a dataclass")
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.init and isinstance(value, float) and not isinstance(value, bool):
            out[f.name] = value
    return out


def symbolic_copy(obj, params: Parameters):
    """A shallow copy of the dataclass ``obj`` whose numeric fields are the UFL constants of
    ``params``: methods that read ``self.x`` then build forms on constants, not numbers."""
    sym = copy.copy(obj)
    for name in params.names():
        if hasattr(sym, name):
            object.__setattr__(sym, name, params[name])
    return sym
