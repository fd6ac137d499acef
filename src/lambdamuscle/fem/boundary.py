"""Boundary conditions and loads: where they act (node sets or coordinate predicates) and
what they prescribe, as functions of time t.

    Dirichlet:   u_i = g(t) (optionally g(x, t)) on the dofs of a node set / predicate
    NodalForce:  f(t) summed into the residual at the nodes of a set (N, per node)
    Traction:    dead first-Piola traction t0(t) on a reference surface (Pa): -int t0 . v dA
    Pressure:    follower pressure p(t) on a surface: -int -p J F^-T N . v dA
    UnilateralSupport: a frictionless one-sided rigid support of a reference surface, by a
                 penalty: Pi = int 1/2 k [g]_+^2 dA, g = u . n (- clearance), R += dPi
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


@dataclass
class UnilateralSupport:
    """A rigid, frictionless, one-sided support of the boundary facets of ``where``.

    The obstacle is either the reference surface itself (``origin`` None: the body rests on
    it, g = u . n) or the plane through ``origin`` with normal ``n`` (g = (X + u - origin) . n,
    X the reference position). ``n`` points into the obstacle: g > 0 is penetration. It is
    the facet's reference outward normal N (``normal = "facet"``) or a fixed vector. The
    penalty energy Pi = int 1/2 k [g]_+^2 dA (reference area) enters R_u as
    int k [g]_+ (dg/du . v) dA: pushing into the obstacle meets a traction k g, moving away
    is free; its tangent k H(g) (n x n) is UFL's exact derivative.

    Penalty k (Pa/m): ``penalty``, or ``factor * modulus / h`` with h = sqrt(mean facet
    area) of the supported facets (a penetration about h / factor times the strain of the
    tissue beside the support). ``facing = (d, c)`` keeps only the facets whose reference
    outward normal N has N . d > c (the node set may also hold facets of other surfaces).

    A moving obstacle (``motion``, a :class:`~lambdamuscle.fem.rigid_motion.RigidMotion`:
    e.g. the lower teeth, which ride on the jaw): the obstacle is carried by the rigid
    motion y(P, t) = R(t) (P - X0) + X0 + c(t), its normal turned to R n, so

        g = (X + u - y(X)) . R n = (u - u_m(X, t)) . R n     (the reference surface)
        g = (X + u - y(origin)) . R n                        (the plane)

    with u_m = y(X) - X the motion's displacement field; without a motion R = I, c = 0,
    X0 = 0 and the two lines above are the static ones. R and c are the motion's at the
    problem's time; dg/du = R n, so the tangent stays exact.

    ``smoothing`` = delta (m, default 0: the plain kink): the traction k [g]_+, whose
    tangent jumps from 0 to k at g = 0 (a stiff support can make Newton cycle as vertices
    switch), becomes the C1 ramp

        p(g) = 0 (g <= 0),   k g^2 / (2 delta) (0 < g < delta),   k (g - delta / 2) (g >= delta)

    (the energy's derivative: Pi = int pi(g) dA with pi' = p), so the tangent k g / delta
    grows continuously; the force is still zero off the obstacle, and a pressure p needs
    delta / 2 more penetration than the plain penalty's p / k.
    """

    where: Where
    normal: str | tuple[float, float, float] = "facet"
    penalty: float | None = None
    modulus: float | None = None
    factor: float = 100.0
    origin: tuple[float, float, float] | None = None
    facing: tuple[tuple[float, float, float], float] | None = None
    name: str = "support"
    #: a RigidMotion that carries the obstacle (None: the obstacle is fixed)
    motion: object | None = None
    #: width (m) of the C1 ramp of the penalty traction at g = 0 (0: the plain kink)
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0.0):
            raise BoundaryError(f"{self.name}: smoothing = {self.smoothing} m must be finite "
                                "and >= 0")
        if self.motion is not None and not all(
                callable(getattr(self.motion, a, None)) for a in ("rotation", "displacement")):
            raise BoundaryError(f"{self.name}: motion must be a RigidMotion (rotation(t), "
                                f"displacement(x, t)), got {type(self.motion).__name__}")
        if isinstance(self.normal, str):
            if self.normal != "facet":
                raise BoundaryError(f"{self.name}: normal = {self.normal!r}: 'facet' or a "
                                    "3-vector")
            if self.origin is not None:
                raise BoundaryError(f"{self.name}: a plane obstacle (origin) needs a fixed "
                                    "normal vector")
        else:
            n = np.asarray(self.normal, dtype=float).reshape(3)
            if not np.linalg.norm(n) > 0:
                raise BoundaryError(f"{self.name}: the normal must be nonzero")
            self.normal = tuple(float(c) for c in n / np.linalg.norm(n))
        if self.penalty is None:
            if self.modulus is None or not self.modulus > 0:
                raise BoundaryError(f"{self.name}: give penalty (Pa/m) or modulus (Pa) > 0")
        elif not self.penalty > 0:
            raise BoundaryError(f"{self.name}: penalty = {self.penalty} must be > 0")
        if not self.factor > 0:
            raise BoundaryError(f"{self.name}: factor = {self.factor} must be > 0")
