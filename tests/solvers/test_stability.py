"""The smallest eigenvalues of the condensed tangent (solvers/stability.py) against a dense
eigen-decomposition of the same matrix, and S's symmetry for a hyperelastic body."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stability import condensed_tangent, smallest_eigenpairs


def _block(t: float):
    md = box_mesh(1e-3, 1e-3, 3e-3, 2, 2, 4)
    mat = make_material("neo-hookean", mu=1e4, kappa=1e7)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 1e-3 * t), Dirichlet("zmax", 1, 0.0),
        Dirichlet("zmax", 2, lambda t: 0.6e-3 * t)]
    pr = SolidProblem(create_fe_mesh(md), [MaterialRegion("all", mat)], dirichlet=bcs,
                      newton=NewtonOptions(rtol=1e-12, atol=1e-16))
    pr.set_time(t)
    res = pr.solve()
    assert res.converged, res.reason
    return pr


def test_smallest_eigenvalues_match_a_dense_solve():
    pr = _block(0.5)
    sp = smallest_eigenpairs(pr.solver, k=3)
    S, rows = condensed_tangent(pr.solver)
    dense = np.sort(sla.eigvalsh(S.toarray()))
    # S is the condensed second variation of the energy: symmetric, and positive definite at
    # this (stable) equilibrium
    assert sp.asymmetry < 1e-12
    assert dense[0] > 0.0
    assert np.allclose(sp.eigenvalues, dense[:3], rtol=1e-8, atol=0.0), (sp.eigenvalues,
                                                                         dense[:3])
    # the vectors are eigenvectors of S, zero off its rows (Dirichlet, p, J dofs)
    v = sp.vectors[0]
    off = np.ones(len(v), dtype=bool)
    off[rows] = False
    assert np.all(v[off] == 0.0)
    r = S @ v[rows] - sp.eigenvalues[0] * v[rows]
    assert np.linalg.norm(r) < 1e-8 * abs(sp.eigenvalues[0]) * np.linalg.norm(v[rows])


def test_shifted_eigenvalues_nearest_to_sigma():
    pr = _block(0.0)
    S, _ = condensed_tangent(pr.solver)
    dense = np.sort(sla.eigvalsh(S.toarray()))
    sigma = 0.5 * (dense[10] + dense[11])
    sp = smallest_eigenpairs(pr.solver, k=2, sigma=sigma)
    assert np.allclose(sp.eigenvalues, dense[10:12], rtol=1e-8)
