"""Point masses: a mass m (kg) on a node set, shared equally by its n nodes (m / n each),
with translational inertia only (no rotary inertia), for tip loads and attached bodies.

In the dynamic residual of :class:`~lambdamuscle.fem.dynamics.Dynamics` the masses add to the
consistent mass matrix M, hence to the inertia and to the mass-proportional Rayleigh damping:

    sum_j (m_j / n_j) sum_{i in set j} (a_m(X_i) + alpha_R v_{n+1}(X_i)) . v(X_i)

and to the kinetic energy 1/2 sum_j (m_j / n_j) sum_i |v(X_i)|^2. The sums are vertex
integrals (UFL's ``dP`` over vertex tags), so the nodes must be mesh vertices (every node of
hexahedra and tet4; the vertices, not the mid-edge nodes, of tet10). In parallel each vertex
counts once, on its owning rank.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx, ufl
from lambdamuscle.fem.boundary import BoundaryError, point_marker

__all__ = ["PointMass", "PointMassTerms"]


@dataclass(frozen=True)
class PointMass:
    """A mass ``mass`` (kg) on the node set ``node_set``, m / n on each of its n nodes."""

    node_set: str
    mass: float
    name: str = "point mass"

    def __post_init__(self) -> None:
        if not (isinstance(self.mass, int | float) and math.isfinite(self.mass)
                and self.mass > 0.0):
            raise ValueError(f"{self.name} on {self.node_set!r}: mass = {self.mass!r} kg; "
                             "allowed: a finite number > 0")


class PointMassTerms:
    """The vertex measure and the per-node masses of some point masses on a problem."""

    def __init__(self, problem, masses: Sequence[PointMass] = ()):
        self.masses = list(masses)
        mesh = problem.mesh
        self.nodes: list[int] = []
        self.per_node = []
        if not self.masses:
            self.dP = None
            return
        vmap = mesh.topology.index_map(0)
        owned = vmap.size_local
        entities, values = [], []
        for j, pm in enumerate(self.masses):
            marker = point_marker(problem.fm, pm.node_set)
            found = dolfinx.mesh.locate_entities(mesh, 0, marker)
            found = found[found < owned]
            n = mesh.comm.allreduce(len(found), op=MPI.SUM)
            expected = len(problem.fm.node_sets[pm.node_set])
            if n != expected:
                raise BoundaryError(f"{pm.name} on {pm.node_set!r}: {expected - n} of its "
                                    f"{expected} nodes are not mesh vertices (mid-edge nodes "
                                    "of quadratic cells carry no point mass)")
            self.nodes.append(n)
            self.per_node.append(dolfinx.fem.Constant(mesh, PETSc.ScalarType(pm.mass / n)))
            entities.append(found)
            values.append(np.full(len(found), j + 1, dtype=np.int32))
        ent = np.concatenate(entities).astype(np.int32)
        val = np.concatenate(values)
        order = np.argsort(ent, kind="stable")
        ent, val = ent[order], val[order]
        if len(np.unique(ent)) != len(ent):
            raise BoundaryError("two point masses share a node; give each node one mass")
        tags = dolfinx.mesh.meshtags(mesh, 0, ent, val)
        self.dP = ufl.Measure("dP", domain=mesh, subdomain_data=tags)

    def __bool__(self) -> bool:
        return bool(self.masses)

    @property
    def total(self) -> float:
        return float(sum(pm.mass for pm in self.masses))

    def inner(self, a, v):
        """sum_j (m_j / n_j) sum_i a(X_i) . v(X_i) as a UFL form (0 without masses)."""
        if not self.masses:
            return 0
        return sum(m * ufl.inner(a, v) * self.dP(j + 1) for j, m in enumerate(self.per_node))
