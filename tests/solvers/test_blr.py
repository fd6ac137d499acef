"""MUMPS's block low-rank (BLR) factorisation through ``NewtonOptions.petsc_options``
(``mat_mumps_icntl_35``, ``mat_mumps_cntl_7``; allowed in model files too): the controls
reach the factor Newton uses, also after the switch to LDL^T (symmetric = "auto"), and
Newton's answer is the exact factor's to its tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS, NewtonOptions
from lambdamuscle.solvers.petsc_options import check_petsc_options

BLR = {"mat_mumps_icntl_35": 2, "mat_mumps_cntl_7": 1e-6}


def _solve(extra: dict, system: str):
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 4, 3, 3))
    mat = make_material("blemker", g1=500.0, g2=500.0, kappa=1e7, activation=0.3)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [
        Dirichlet("xmax", 0, lambda t: 4e-4 * t), Dirichlet("xmax", 1, lambda t: 1e-4 * t)]
    opts = NewtonOptions(rtol=1e-10, atol=1e-20, linear_system=system,
                         petsc_options=dict(DEFAULT_PETSC_OPTIONS) | extra)
    pr = SolidProblem(fm, [MaterialRegion("all", mat)], fibres=(1.0, 0.2, 0.0),
                      dirichlet=bcs, newton=opts)
    pr.set_time(1.0)
    res = pr.solve()
    assert res.converged, res.reason
    pc = pr._solver.ksp.getPC()
    F = pc.getFactorMatrix()
    return (pr.w.x.array.copy(), pc.getType(), int(F.getMumpsIcntl(35)),
            float(F.getMumpsCntl(7)), len(res.residual_norms))


@pytest.mark.parametrize("system", ["condensed", "full"])
def test_blr_controls_reach_mumps_and_the_answer_is_the_exact_factors(system):
    w_exact, kind_exact, icntl_exact, _, its_exact = _solve({}, system)
    w_blr, kind_blr, icntl_blr, cntl_blr, its_blr = _solve(BLR, system)
    assert icntl_exact == 0                       # full-rank by default
    assert kind_exact == kind_blr == "cholesky"   # the LDL^T switch keeps the controls
    assert icntl_blr == 2
    assert cntl_blr == pytest.approx(1e-6)
    assert abs(its_blr - its_exact) <= 1
    scale = np.abs(w_exact).max()
    np.testing.assert_allclose(w_blr, w_exact, rtol=0.0, atol=1e-8 * scale)


def test_model_file_allows_the_blr_controls():
    out = check_petsc_options({"mat_mumps_icntl_35": 2, "mat_mumps_cntl_7": 1e-6,
                               "mat_mumps_icntl_36": 1, "mat_mumps_icntl_37": 1})
    assert out == {"mat_mumps_icntl_35": 2, "mat_mumps_cntl_7": 1e-6,
                   "mat_mumps_icntl_36": 1, "mat_mumps_icntl_37": 1}
