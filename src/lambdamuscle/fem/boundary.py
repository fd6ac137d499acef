"""Boundary conditions and loads: where they act (node sets or coordinate predicates) and
what they prescribe, as functions of time t.

    Dirichlet:   u_i = g(t) (optionally g(x, t)) on the dofs of a node set / predicate
    NodalForce:  f(t) summed into the residual at the nodes of a set (N, per node)
    Traction:    dead first-Piola traction t0(t) on a reference surface (Pa): -int t0 . v dA
    Pressure:    follower pressure p(t) on a surface: -int -p J F^-T N . v dA
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from lambdamuscle.fem.fe_mesh import FEMesh

Where = str | Callable[[np.ndarray], np.ndarray]
TimeValue = float | Callable[[float], float]


class BoundaryError(ValueError):
    """A boundary condition refers to something that does not exist or selects nothing."""


def value_at(value: TimeValue, t: float) -> float:
    return float(value(t)) if callable(value) else float(value)


@dataclass
class Dirichlet:
    """u[component] = value(t) on ``where``; ``field(x, t)`` (x: (3, n)) for a varying value."""

    where: Where
    component: int
    value: TimeValue = 0.0
    field: Callable[[np.ndarray, float], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if self.component not in (0, 1, 2):
            raise BoundaryError(f"Dirichlet component = {self.component!r}: allowed 0, 1, 2")


def fixed(where: Where, components=(0, 1, 2)) -> list[Dirichlet]:
    """u = 0 on ``where`` for the given components."""
    return [Dirichlet(where, int(c), 0.0) for c in components]


@dataclass
class NodalForce:
    """A force vector per node (N) on every node of ``where``: f(t) = force * scale(t)."""

    where: Where
    force: tuple[float, float, float]
    scale: TimeValue = 1.0


@dataclass
class Traction:
    """Dead traction per reference area (Pa), vector, on the boundary facets of ``where``."""

    where: Where
    traction: tuple[float, float, float]
    scale: TimeValue = 1.0


@dataclass
class Pressure:
    """Follower pressure (Pa, positive pushes inwards) on the boundary facets of ``where``."""

    where: Where
    pressure: float
    scale: TimeValue = 1.0


def point_marker(fm: FEMesh, where: Where, tol: float | None = None
                 ) -> Callable[[np.ndarray], np.ndarray]:
    """A DOLFINx-style marker x (3, n) -> bool (n,) for a node-set name or a predicate."""
    if callable(where):
        return where
    if where not in fm.node_sets:
        import difflib
        close = difflib.get_close_matches(str(where), list(fm.node_sets), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise BoundaryError(
            f"unknown node set {where!r}{hint}; known: {', '.join(sorted(fm.node_sets)) or 'none'}"
        )
    pts = fm.node_sets[where]
    if len(pts) == 0:
        raise BoundaryError(f"node set {where!r} is empty")
    tree = cKDTree(pts)
    h = tol if tol is not None else 1e-8 * max(fm.bounding_box_diagonal(), 1e-300)

    def marker(x: np.ndarray) -> np.ndarray:
        d, _ = tree.query(np.asarray(x).T, distance_upper_bound=h)
        return np.isfinite(d)

    return marker
