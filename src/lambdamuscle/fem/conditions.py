"""Dirichlet conditions and nodal forces of a problem on the dofs of its displacement.

A :class:`~lambdamuscle.fem.boundary.Dirichlet` sets one component on the nodes of a set to a
value (a number or a function of t) or a field (x, t) -> value; a
:class:`~lambdamuscle.fem.rigid_motion.RigidMotion` enters as its three component conditions.
A :class:`~lambdamuscle.fem.boundary.NodalForce` adds s(t) f at each node of a set:
R_u -= s(t) f on those dofs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lambdamuscle._dolfinx import PETSc, dolfinx
from lambdamuscle.fem.boundary import (
    BoundaryError,
    Dirichlet,
    NodalForce,
    point_marker,
    value_at,
)
from lambdamuscle.fem.rigid_motion import expand_rigid_motions


def collapse(sub):
    """(collapsed space, parent dofs of its dofs) for a subspace (DOLFINx 0.11 returns the
    map as a list of blocks)."""
    V, mapping = sub.collapse()
    if isinstance(mapping, list | tuple):
        if len(mapping) != 1:
            raise RuntimeError("collapse: expected one block")
        mapping = mapping[0]
    return V, np.asarray(mapping, dtype=np.int32)


def locate_component_dofs(fm, W, mixed: bool, where, component: int):
    """(dofs in W, dofs in the collapsed component space, that space, subspace) of the
    displacement component on the nodes of ``where``."""
    sub = W.sub(0).sub(component) if mixed else W.sub(component)
    Vi, mapping = collapse(sub)
    marker = point_marker(fm, where)
    coords = Vi.tabulate_dof_coordinates()
    local = np.flatnonzero(marker(coords.T)).astype(np.int32)
    return mapping[local], local, Vi, sub


class Conditions:
    """The DOLFINx Dirichlet conditions (``bcs``) and the nodal forces, with their values at
    a time (:meth:`set_time`)."""

    def __init__(self, problem, dirichlet: Sequence[Dirichlet], loads: Sequence):
        mesh = problem.mesh
        self.time = 0.0
        self._values = []
        self.bcs = []
        for d in expand_rigid_motions(dirichlet):
            wd, vd, Vi, sub = problem.locate_component_dofs(d.where, d.component)
            if mesh.comm.allreduce(len(wd)) == 0:
                raise BoundaryError(f"Dirichlet u{d.component} on {d.where!r}: no node found")
            if d.field is None:
                g = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                self.bcs.append(dolfinx.fem.dirichletbc(g, wd, sub))
            else:
                g = dolfinx.fem.Function(Vi)
                self.bcs.append(dolfinx.fem.dirichletbc(g, [wd, vd], sub))
            self._values.append((g, d))
        self.nodal = []
        W = problem.W
        n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
        for ld in loads:
            if isinstance(ld, NodalForce):
                per_comp = []
                for i in range(3):
                    wd, _, _, _ = problem.locate_component_dofs(ld.where, i)
                    per_comp.append(wd[wd < n_owned])
                if mesh.comm.allreduce(sum(len(x) for x in per_comp)) == 0:
                    raise BoundaryError(f"NodalForce on {ld.where!r}: no node found")
                self.nodal.append((per_comp, ld))

    def set_time(self, t: float) -> None:
        self.time = float(t)
        for g, d in self._values:
            if d.field is None:
                g.value = value_at(d.value, t)
            else:
                g.interpolate(lambda x, d=d: d.field(x, t))

    def add_nodal_forces(self, b: np.ndarray) -> None:
        """Subtract the nodal forces at the current time from a residual array b."""
        for per_comp, ld in self.nodal:
            s = value_at(ld.scale, self.time)
            for i in range(3):
                b[per_comp[i]] -= s * ld.force[i]
