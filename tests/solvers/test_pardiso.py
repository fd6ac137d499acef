"""NewtonOptions.direct_solver = "pardiso" (solvers/pardiso.py): MKL PARDISO's factorisations
against numpy's solves (SPD, symmetric indefinite with its inertia, non-symmetric, a pattern
without some diagonal entries), the analysis once per pattern, failures (a singular matrix,
a non-finite entry, a failed factorisation inside Newton) handled, the cube's Newton iterates
equal to MUMPS's, the key's errors, and MUMPS with the reason on two ranks."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.solvers import pardiso
from lambdamuscle.solvers.linear import FullSolve, diagnose_failure
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS, NewtonOptions
from lambdamuscle.solvers.pardiso import (
    NOT_FINITE,
    REASON_FAILED,
    MKLNotFoundError,
    PardisoError,
    PardisoFactor,
    choose_direct_solver,
)
from petsc_dense import dense_matrix  # noqa: E402

needs_mkl = pytest.mark.skipif(not pardiso.mkl_available(),
                               reason="MKL is not installed (the 'pardiso' extra)")
_prefixes = iter(range(10**6))


def _full_solve(M: PETSc.Mat, factorisation: str = "auto", options: dict | None = None,
                report=None) -> FullSolve:
    prefix = f"lm_test_pardiso_{next(_prefixes)}_"
    opts = PETSc.Options()
    for k, v in (DEFAULT_PETSC_OPTIONS if options is None else options).items():
        opts[prefix + k] = v
    return FullSolve(M, prefix, factorisation=factorisation, direct_solver="pardiso",
                     report=report)


def _with_eigenvalues(eigenvalues, seed: int = 5) -> np.ndarray:
    n = len(eigenvalues)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, n)))
    return (Q * np.asarray(eigenvalues, dtype=float)) @ Q.T


def _solve(solver: FullSolve, rhs: np.ndarray) -> tuple[np.ndarray, int]:
    b = solver.A.createVecLeft()
    b.array[:] = rhs
    x = b.duplicate()
    solver.factorise()
    reason = solver.solve(b, x)
    return x.array.copy(), reason


def _sparse(rows, cols, vals, n) -> PETSc.Mat:
    """A sequential AIJ matrix holding exactly the given entries (its pattern)."""
    import scipy.sparse as sp

    A = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    A.sort_indices()
    M = PETSc.Mat().createAIJ((n, n), csr=(A.indptr.astype(PETSc.IntType),
                                           A.indices.astype(PETSc.IntType), A.data),
                              comm=MPI.COMM_SELF)
    M.assemble()
    return M


@needs_mkl
def test_mkl_is_found_and_named():
    assert "libmkl_rt" in pardiso.find_mkl_rt()
    assert "Math Kernel Library" in pardiso.mkl_version()


@needs_mkl
def test_spd_matrix_is_factorised_by_cholesky():
    M = _with_eigenvalues(np.linspace(0.5, 9.0, 10), seed=2)
    solver = _full_solve(dense_matrix(M))
    rhs = np.cos(np.arange(10.0))
    x, reason = _solve(solver, rhs)
    choice = solver.factor_choice
    assert isinstance(choice, PardisoFactor)
    assert reason > 0
    assert (choice.used, choice.negative_pivots, choice.fallbacks) == ("cholesky", 0, 0)
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-12)
    solver.destroy()


@pytest.mark.parametrize("factorisation", ["auto", "ldlt"])
@needs_mkl
def test_indefinite_matrix_ldlt_and_its_inertia(factorisation):
    """3 negative eigenvalues of 10: "auto" meets a non-positive pivot in the SPD factor and
    falls back to the pivoted L D L^T (mtype -2), whose negative pivots are the negative
    eigenvalues (Sylvester); "ldlt" goes there at once. The answer is numpy's."""
    lam = [-2.0, -0.5, -0.1, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0]
    M = _with_eigenvalues(lam)
    solver = _full_solve(dense_matrix(M), factorisation)
    rhs = np.sin(np.arange(10) + 1.0)
    x, reason = _solve(solver, rhs)
    choice = solver.factor_choice
    assert reason > 0
    assert (choice.used, choice.negative_pivots) == ("ldlt", 3)
    assert choice.fallbacks == (1 if factorisation == "auto" else 0)
    assert choice.report()["inertia_positive_negative"] == [7, 3]
    assert choice.report()["factors_kept"] == 1  # (the failed SPD one was freed)
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-10, atol=1e-12)
    solver.destroy()


@needs_mkl
def test_cholesky_only_fails_on_an_indefinite_matrix_with_the_pivot_named():
    M = _with_eigenvalues([-1.0, 1.0, 2.0, 3.0])
    solver = _full_solve(dense_matrix(M), "cholesky")
    with pytest.raises(PETSc.Error) as info:  # (a PardisoError: Newton's failed iteration)
        solver.factorise()
    assert isinstance(info.value, PardisoError) and info.value.code == -4
    assert "PARDISO phase 22: error -4" in solver.failure_stage
    assert "at equation" in solver.failure_stage
    solver.destroy()


@pytest.mark.parametrize("factorisation", ["auto", "lu"])
@needs_mkl
def test_nonsymmetric_matrix_is_factorised_lu(factorisation):
    rng = np.random.default_rng(3)
    M = rng.standard_normal((12, 12)) + 6.0 * np.eye(12)
    solver = _full_solve(dense_matrix(M), factorisation)
    rhs = rng.standard_normal(12)
    x, reason = _solve(solver, rhs)
    choice = solver.factor_choice
    assert reason > 0 and choice.used == "lu"
    assert (choice.asymmetry is None) == (factorisation == "lu")
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-11)
    solver.destroy()


@needs_mkl
def test_sparse_saddle_point_without_diagonal_entries():
    """A 2D Laplacian (SPD block) coupled to a constraint block with no diagonal entries in
    the pattern: PARDISO's symmetric types need every diagonal entry, which is inserted (as
    0); the matrix is indefinite (the constraints' rows), "auto" falls back to L D L^T with
    as many negative pivots as constraints; the answer is numpy's."""
    m = 8
    n_u = m * m
    rows, cols, vals = [], [], []
    for i in range(m):
        for j in range(m):
            k = i * m + j
            rows.append(k), cols.append(k), vals.append(4.0)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                if 0 <= i + di < m and 0 <= j + dj < m:
                    rows.append(k), cols.append((i + di) * m + j + dj), vals.append(-1.0)
    n_c = 5
    for c in range(n_c):  # constraint c ties u at 3 points
        for k in (7 * c, 7 * c + 3, 7 * c + 11):
            rows += [n_u + c, k]
            cols += [k, n_u + c]
            vals += [1.0 + 0.1 * c, 1.0 + 0.1 * c]
    n = n_u + n_c
    M = _sparse(rows, cols, vals, n)
    dense = np.zeros((n, n))
    np.add.at(dense, (np.array(rows), np.array(cols)), np.array(vals))
    solver = _full_solve(M)
    rhs = np.sin(np.arange(n) + 0.5)
    x, reason = _solve(solver, rhs)
    choice = solver.factor_choice
    assert reason > 0
    assert (choice.used, choice.negative_pivots, choice.fallbacks) == ("ldlt", n_c, 1)
    np.testing.assert_allclose(x, np.linalg.solve(dense, rhs), rtol=1e-10, atol=1e-12)
    solver.destroy()


@needs_mkl
def test_the_analysis_is_made_once_per_pattern_and_the_values_are_followed():
    """New values in the same pattern: a numeric factorisation only, with the new answer; a
    matrix with another pattern: analysed again."""
    M0 = _with_eigenvalues(np.linspace(1.0, 4.0, 6), seed=7)
    A = dense_matrix(M0)
    f = PardisoFactor(MPI.COMM_SELF)
    b = A.createVecLeft()
    b.array[:] = 1.0
    x = b.duplicate()
    for scale in (1.0, 3.0, 0.5):
        A.scale(scale)
        f.factorise(A)
        assert f.solve(b, x) > 0
        dense = A.getValues(range(6), range(6))
        np.testing.assert_allclose(x.array, np.linalg.solve(dense, b.array), rtol=1e-12)
    assert f.analyses == 1
    tri = np.diag(np.full(6, 4.0)) + np.diag(np.full(5, -1.0), 1) + np.diag(np.full(5, -1.0),
                                                                               -1)
    rows, cols = np.nonzero(tri)
    B = _sparse(rows, cols, tri[rows, cols], 6)
    f.factorise(B)
    assert f.solve(b, x) > 0
    np.testing.assert_allclose(x.array, np.linalg.solve(tri, b.array), rtol=1e-12)
    assert f.analyses == 2
    f.destroy()
    assert f._handles == {}
    with pytest.raises(PardisoError, match="no factorisation"):
        f.solve(b, x)


@needs_mkl
def test_a_singular_matrix_gives_a_failed_solve_not_a_wrong_answer():
    """A rank-1 matrix: PARDISO perturbs the null pivots and completes; the solve misses the
    residual check and reports a failure (KSP reason -11), which Newton takes as a failed
    iteration, with PARDISO's account in the diagnosis."""
    solver = _full_solve(dense_matrix(np.ones((4, 4))))
    failed = False
    try:
        _, reason = _solve(solver, np.arange(4.0))
    except PETSc.Error:
        failed = True  # (a factorisation that refuses it is as good)
    if not failed:
        assert reason == REASON_FAILED
        assert solver.factor_choice.perturbed_pivots > 0
        assert "perturbed pivots" in diagnose_failure(solver.ksp)
    solver.destroy()


@needs_mkl
def test_a_non_finite_entry_fails_the_factorisation():
    M = np.eye(4)
    M[2, 2] = np.nan
    solver = _full_solve(dense_matrix(M))
    with pytest.raises(PardisoError) as info:
        solver.factorise()
    assert info.value.code == NOT_FINITE
    assert "non-finite" in solver.failure_stage
    solver.destroy()


def _cube(direct_solver: str, n: int = 4, t_end: float = 0.3) -> dict:
    from lambdamuscle.bench.cube import cube_control, cube_problem
    from lambdamuscle.solvers.stepping import run_steps

    pr = cube_problem(n, MPI.COMM_WORLD, direct_solver=direct_solver)
    summary = run_steps(pr, cube_control(t_end))
    choice = pr._solver.linear.factor_choice
    return {"iterations": [s.iterations for s in summary.steps],
            "norms": [list(map(float, s.residual_norms)) for s in summary.steps],
            "factor": type(choice).__name__, "used": choice.used,
            "fallbacks": int(choice.fallbacks),
            "analyses": int(getattr(choice, "analyses", -1)),
            "w": pr.w.x.array.copy(), "failed_attempts": summary.failed_attempts}


@needs_mkl
def test_cube_iterates_equal_mumps():
    """The cube (3 of its 10 steps) with PARDISO and with MUMPS (both "auto"): the same
    iterations, residual norms to 1e-6 (those above 1e-6 of the step's largest: the first
    step starts at |R| ~ 1e-11, before its Dirichlet increment acts), final w to 1e-10;
    PARDISO analysed each of its two matrix types once (the first iterate of a step has an
    indefinite S: the SPD factor fails there and the L D L^T one is used)."""
    p, m = _cube("pardiso"), _cube("mumps")
    assert (p["factor"], m["factor"]) == ("PardisoFactor", "FactorChoice")
    assert p["iterations"] == m["iterations"]
    for rp, rm in zip(p["norms"], m["norms"], strict=True):
        for x, y in zip(rp, rm, strict=True):
            if y > 1e-6 * max(rm):
                assert abs(x - y) <= 1e-6 * y, (x, y)
    assert np.abs(p["w"] - m["w"]).max() <= 1e-10 * np.abs(m["w"]).max()
    assert p["fallbacks"] >= 1 and p["analyses"] == 2


@needs_mkl
def test_a_failed_factorisation_is_a_failed_newton_iteration(monkeypatch):
    """PARDISO failing in its numeric phase (made to, here) ends the Newton solve as failed
    with PARDISO's message, no traceback; once it factorises again the same solve
    converges."""
    from lambdamuscle.bench.cube import cube_problem

    failing = {"on": True}
    original = pardiso.PardisoHandle.factorise

    def factorise(self, values):
        if failing["on"]:
            raise PardisoError(-2, 22)
        return original(self, values)

    monkeypatch.setattr(pardiso.PardisoHandle, "factorise", factorise)
    pr = cube_problem(3, MPI.COMM_WORLD, direct_solver="pardiso")
    pr.build()
    pr.set_time(0.1)
    res = pr.solve()
    assert not res.converged
    assert "PARDISO phase 22: error -2, not enough memory" in res.reason, res.reason
    failing["on"] = False
    res = pr.solve()
    assert res.converged, res.reason


def test_threads_from_the_environment(monkeypatch):
    """MKL_NUM_THREADS first, then OMP_NUM_THREADS (a list's first entry), else None."""
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert pardiso.environment_threads() is None
    monkeypatch.setenv("OMP_NUM_THREADS", "3,1")
    assert pardiso.environment_threads() == 3
    monkeypatch.setenv("MKL_NUM_THREADS", "2")
    assert pardiso.environment_threads() == 2


@needs_mkl
def test_threads_given_reach_mkl():
    before = pardiso.pardiso_threads()
    try:
        PardisoFactor(MPI.COMM_SELF, threads=2)
        assert pardiso.pardiso_threads() == 2
        with pytest.raises(ValueError, match="PARDISO threads = 0"):
            pardiso.set_pardiso_threads(0)
    finally:
        pardiso.set_pardiso_threads(before)


def test_direct_solver_values_are_checked():
    with pytest.raises(ValueError, match="NewtonOptions.direct_solver = 'pardso': allowed "
                                         "mumps, pardiso"):
        NewtonOptions(direct_solver="pardso")
    with pytest.raises(ValueError, match="direct_solver = 'superlu'"):
        choose_direct_solver("superlu", 1)


@needs_mkl
def test_pardiso_refuses_petsc_options_that_are_not_a_factorisation():
    M = dense_matrix(np.eye(3))
    with pytest.raises(ValueError, match="pc_type = 'gamg'"):
        _full_solve(M, options={"ksp_type": "gmres", "pc_type": "gamg"})


def test_missing_mkl_names_the_extra(monkeypatch):
    monkeypatch.setattr(pardiso, "_LIB", None)
    monkeypatch.setattr(pardiso, "_candidates", lambda: ["/nonexistent/libmkl_rt.so.3"])
    assert not pardiso.mkl_available() and pardiso.find_mkl_rt() is None
    with pytest.raises(MKLNotFoundError, match=r"pip install 'lambdamuscle\[pardiso\]'"):
        choose_direct_solver("pardiso", 1)
    # several ranks need no MKL: MUMPS is used, with the reason
    said = []
    assert choose_direct_solver("pardiso", 2, said.append) == "mumps"
    assert "one rank" in said[0] and "2 ranks" in said[0]


def two_rank_run() -> dict:
    """The cube (1 step) asking for PARDISO on this communicator: the factorisation used and
    the reason reported."""
    from lambdamuscle.bench.cube import cube_control, cube_problem
    from lambdamuscle.solvers.stepping import run_steps

    said = []
    pr = cube_problem(3, MPI.COMM_WORLD, direct_solver="pardiso")
    pr.newton_options.report = said.append
    summary = run_steps(pr, cube_control(0.1))
    return {"factor": type(pr._solver.linear.factor_choice).__name__,
            "converged": bool(summary.steps and summary.failed_attempts == 0),
            "said": said}


@pytest.mark.mpi
def test_two_ranks_use_mumps_and_say_why(tmp_path):
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    res = run_on_ranks(__file__, 2, tmp_path / "two.json")
    assert res["factor"] == "FactorChoice" and res["converged"]
    assert any("direct_solver = 'pardiso' is for runs on one rank; this run has 2 ranks: "
               "MUMPS factorises instead" in s for s in res["said"]), res["said"]


if __name__ == "__main__":
    result = two_rank_run()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))
