"""The symmetric (LDL^T) factorisation of NewtonOptions.symmetric = "auto": chosen where the
matrix is symmetric, LU where it is not, the LU answer to round-off, half the factor."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.linear import SYMMETRY_RTOL, FullSolve, asymmetry
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS, NewtonOptions
from petsc_dense import dense_matrix as _matrix  # noqa: E402
from petsc_dense import factorise_and_solve as _solve  # noqa: E402

_prefixes = iter(range(10**6))


def test_factor_choice_follows_the_symmetry_of_the_matrix():
    """An indefinite symmetric matrix: LDL^T (MUMPS Cholesky, SYM = 2), the answer of
    numpy's solve; made non-symmetric: back to LU, again numpy's answer."""
    rng = np.random.default_rng(3)
    n = 12
    Q = rng.standard_normal((n, n))
    sym = Q + Q.T + np.diag(np.linspace(-3.0, 3.0, n))  # indefinite
    A = _matrix(sym)
    prefix = f"lm_test_sym_{next(_prefixes)}_"
    opts = PETSc.Options()
    for k, v in DEFAULT_PETSC_OPTIONS.items():
        opts[prefix + k] = v
    solver = FullSolve(A, prefix)
    rhs = rng.standard_normal(n)
    x = _solve(solver, rhs)
    assert solver.ksp.getPC().getType() == "cholesky"
    assert solver.factor_choice.symmetric
    assert solver.factor_choice.asymmetry <= 1e-15
    np.testing.assert_allclose(x, np.linalg.solve(sym, rhs), rtol=1e-10)
    skew = sym.copy()
    skew[0, 1] += 0.5
    A.setValues(0, 1, skew[0, 1])
    A.assemble()
    assert asymmetry(A) > SYMMETRY_RTOL
    x = _solve(solver, rhs)
    assert solver.ksp.getPC().getType() == "lu" and not solver.factor_choice.symmetric
    np.testing.assert_allclose(x, np.linalg.solve(skew, rhs), rtol=1e-10)
    opts_off = f"lm_test_sym_{next(_prefixes)}_"
    for k, v in DEFAULT_PETSC_OPTIONS.items():
        opts[opts_off + k] = v
    off = FullSolve(_matrix(sym), opts_off, symmetric="off")
    _solve(off, rhs)
    assert off.ksp.getPC().getType() == "lu"
    solver.destroy()
    off.destroy()


def _cube(newton):
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 3, 3, 3))
    mat = make_material("blemker", g1=500.0, g2=500.0, kappa=1e7, activation=0.3)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [
        Dirichlet("xmax", 0, lambda t: 4e-4 * t), Dirichlet("xmax", 1, lambda t: 1e-4 * t)]
    return SolidProblem(fm, [MaterialRegion("all", mat)], fibres=(1.0, 0.2, 0.0),
                        dirichlet=bcs, newton=newton)


@pytest.mark.parametrize("system", ["condensed", "full"])
def test_ldlt_newton_gives_the_lu_answer_and_half_the_factor(system):
    """Newton on an active Blemker block: with "auto" the tangent (or the condensed S) is
    found symmetric and factorised LDL^T; the residual history and the solution are LU's to
    round-off; MUMPS stores about half the factor entries (INFOG(29))."""
    runs = {}
    for mode in ("off", "auto"):
        pr = _cube(NewtonOptions(rtol=1e-12, atol=1e-20, symmetric=mode,
                                 linear_system=system))
        pr.set_time(1.0)
        res = pr.solve()
        assert res.converged, res.reason
        pc = pr._solver.ksp.getPC()
        runs[mode] = (res.residual_norms, pr.w.x.array.copy(), pc.getType(),
                      int(pc.getFactorMatrix().getMumpsInfog(29)))
    norms_lu, w_lu, kind_lu, entries_lu = runs["off"]
    norms_ldl, w_ldl, kind_ldl, entries_ldl = runs["auto"]
    assert (kind_lu, kind_ldl) == ("lu", "cholesky")
    assert len(norms_lu) == len(norms_ldl)
    np.testing.assert_allclose(w_ldl, w_lu, rtol=1e-10, atol=1e-13 * np.abs(w_lu).max())
    assert entries_ldl < 0.65 * entries_lu, (entries_ldl, entries_lu)


def test_bad_symmetric_mode_names_the_field():
    with pytest.raises(ValueError, match="NewtonOptions.symmetric"):
        NewtonOptions(symmetric="yes")
