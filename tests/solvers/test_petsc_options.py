"""PETSc options pass through to the linear solver: an iterative solve gives the direct
solver's answer."""

from __future__ import annotations

import warnings

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions


def _solve(petsc_options):
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 2e-3, 2, 2, 4))
    with warnings.catch_warnings():  # kappa / mu = 50 on purpose: the iterative solver's case
        warnings.filterwarnings("ignore", "neo-hookean: kappa .* times the shear modulus",
                                UserWarning)
        mat = make_material("neo-hookean", mu=1e3, kappa=5e4)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 2e-4 * t), Dirichlet("zmax", 2, lambda t: 3e-4 * t)]
    opts = NewtonOptions(petsc_options=petsc_options) if petsc_options else NewtonOptions()
    pr = SolidProblem(fm, [MaterialRegion("all", mat)], formulation="displacement",
                      dirichlet=bcs, newton=opts)
    pr.set_time(1.0)
    res = pr.solve()
    assert res.converged, res.reason
    return pr, res


def test_iterative_solver_matches_mumps():
    direct, _ = _solve(None)
    iterative, res = _solve({"ksp_type": "gmres", "pc_type": "jacobi", "ksp_rtol": 1e-13,
                             "ksp_atol": 1e-30, "ksp_max_it": 5000})
    assert iterative._solver.ksp.getType() == "gmres"
    assert iterative._solver.ksp.getPC().getType() == "jacobi"
    np.testing.assert_allclose(iterative.w.x.array, direct.w.x.array, rtol=1e-7, atol=1e-13)
