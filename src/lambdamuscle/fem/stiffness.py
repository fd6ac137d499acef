"""Tangent stiffness of a node set at an equilibrium of a :class:`SolidProblem`.

At a converged state w* with R(w*) = 0, a small extra load df changes the state by dw with

    K(w*) dw = df,        dw = 0 on the Dirichlet dofs,

K = dR/dw the problem's exact (consistent) tangent (the mixed u/p/J unknowns included). The
load is a unit total force along the unit vector d, split equally over the n nodes of the set S
(each node gets d / n; on one bilinear face of a Q1 mesh this is the work-equivalent load of
a uniform traction). The stiffness of S along d is the
force per unit mean displacement of S along d:

    k_S = 1 / ( (1/n) sum_{a in S} d . dw_a )      (N/m)

the slope dF/dX of the equilibrium force-displacement curve, which a finite difference of two
equilibria (F +- dF) approaches to O(dF^2). Use it on quasi-static problems (a Dynamics
attached must be inactive: its inertia terms would enter K).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.fem.boundary import Where


class StiffnessError(RuntimeError):
    """The tangent system at the equilibrium could not be solved."""


@dataclass
class NodeSetStiffness:
    #: N/m: unit force / mean displacement along the direction
    stiffness: float
    #: m/N: mean displacement along the direction per unit total force
    compliance: float
    nodes: int
    direction: tuple[float, float, float]


def _unit(direction: Sequence[float]) -> np.ndarray:
    d = np.asarray(direction, dtype=float).reshape(-1)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0.0:
        raise ValueError(f"direction = {list(direction)!r} must be a non-zero 3-vector")
    return d / np.linalg.norm(d)


def tangent_stiffness(problem, where: Where, direction: Sequence[float] = (1.0, 0.0, 0.0),
                      petsc_options: dict | None = None) -> NodeSetStiffness:
    """Stiffness of the nodes of ``where`` (a node-set name or predicate) along ``direction``
    at the problem's current state (call after a converged ``solve``), from one solve with the
    problem's tangent (module docstring), factorised apart from the Newton solver's (by
    :class:`~lambdamuscle.fem.sensitivity.EquilibriumSensitivity`, whose kept factorisation
    stays as it was). A failed factorisation or solve raises ``StiffnessError``."""
    from lambdamuscle.fem.sensitivity import EquilibriumSensitivity

    d = _unit(direction)
    problem.build()
    n_owned = problem.W.dofmap.index_map.size_local * problem.W.dofmap.index_map_bs
    comm = problem.mesh.comm
    per_comp = []
    for i in range(3):
        wd, _, _, _ = problem.locate_component_dofs(where, i)
        per_comp.append(np.asarray(wd[wd < n_owned]))
    n_nodes = comm.allreduce(len(per_comp[0]), op=MPI.SUM)
    if n_nodes == 0:
        raise ValueError(f"tangent_stiffness: no node found on {where!r}")
    opts = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
            **(petsc_options or {})}
    sens = EquilibriumSensitivity(problem, [], opts)
    f = sens.new_vector()
    try:
        for i in range(3):
            if d[i] != 0.0:
                f.array_w[per_comp[i]] += d[i] / n_nodes
        try:
            sens.update()
            x = sens.solve(f)  # the Dirichlet rows of f count as zero
        except (PETSc.Error, FloatingPointError) as exc:
            raise StiffnessError(f"tangent_stiffness: the tangent solve failed ({exc}); is "
                                 "the problem restrained at this state?") from exc
        xa = x.array_r
        local = sum(d[i] * float(xa[per_comp[i]].sum()) for i in range(3) if d[i] != 0.0)
        mean = comm.allreduce(local, op=MPI.SUM) / n_nodes
        x.destroy()
    finally:
        f.destroy()
        sens.destroy()
    if not mean > 0.0:
        raise StiffnessError(f"tangent_stiffness: the set moves {mean:g} m per N against the "
                             "force (the tangent is not positive there: an unstable state)")
    return NodeSetStiffness(1.0 / mean, mean, int(n_nodes), tuple(float(v) for v in d))
