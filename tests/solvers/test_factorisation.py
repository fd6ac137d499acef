"""NewtonOptions.factorisation (solvers/linear.py FactorChoice): Cholesky (MUMPS SYM = 1) for a
symmetric matrix, LDL^T with pivoting (SYM = 2) where it fails, the inertia from the negative
pivots, the symbolic factorisation done once, and Newton's iterates equal either way."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.solvers.linear import FACTORISATIONS, FactorChoice, FullSolve
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS, NewtonOptions
from petsc_dense import dense_matrix as _matrix  # noqa: E402
from petsc_dense import factorise_and_solve as _solve  # noqa: E402

_prefixes = iter(range(10**6))


def _full_solve(dense: np.ndarray, factorisation: str = "auto") -> FullSolve:
    prefix = f"lm_test_factorisation_{next(_prefixes)}_"
    opts = PETSc.Options()
    for k, v in DEFAULT_PETSC_OPTIONS.items():
        opts[prefix + k] = v
    return FullSolve(_matrix(dense), prefix, factorisation=factorisation)


def _with_eigenvalues(eigenvalues, seed: int = 5) -> np.ndarray:
    """Q diag(eigenvalues) Q^T, Q a random orthogonal matrix: a symmetric matrix of known
    inertia."""
    n = len(eigenvalues)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, n)))
    return (Q * np.asarray(eigenvalues, dtype=float)) @ Q.T


@pytest.mark.parametrize("factorisation", ["auto", "ldlt"])
def test_negative_pivots_are_the_number_of_negative_eigenvalues(factorisation):
    """Sylvester's law of inertia: an LDL^T factorisation's negative pivots are the matrix's
    negative eigenvalues (3 of 10 here), pivoted (SYM = 2) or not (SYM = 1, which completes
    here and whose solves pass the residual check); the answer is numpy's."""
    lam = [-2.0, -0.5, -0.1, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0]
    M = _with_eigenvalues(lam)
    solver = _full_solve(M, factorisation)
    rhs = np.sin(np.arange(len(lam)) + 1.0)
    x = _solve(solver, rhs)
    choice = solver.factor_choice
    assert choice.negative_pivots == 3
    assert choice.used == ("cholesky" if factorisation == "auto" else "ldlt")
    assert choice.fallbacks == 0
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-10, atol=1e-12)
    solver.destroy()


def test_spd_matrix_is_factorised_by_cholesky_without_fallback():
    lam = np.linspace(0.5, 9.0, 10)
    M = _with_eigenvalues(lam, seed=2)
    solver = _full_solve(M)
    rhs = np.cos(np.arange(10.0))
    x = _solve(solver, rhs)
    choice = solver.factor_choice
    assert (choice.used, choice.negative_pivots, choice.fallbacks) == ("cholesky", 0, 0)
    assert solver.ksp.getPC().getType() == "cholesky"
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-12)
    solver.destroy()


def test_a_null_pivot_without_pivoting_falls_back_to_pivoted_ldlt():
    """Zeros on the diagonal (a saddle point, nonsingular): the unpivoted factorisation meets a
    null pivot and fails; the pivoted LDL^T is used instead, with the right answer and the
    inertia (two negative eigenvalues)."""
    M = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 2.0, 0.0]])
    solver = _full_solve(M)
    rhs = np.array([1.0, 2.0, 3.0, 4.0])
    x = _solve(solver, rhs)
    choice = solver.factor_choice
    assert (choice.used, choice.fallbacks, choice.negative_pivots) == ("ldlt", 1, 2)
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-12)
    # a second factorisation tries Cholesky again and falls back again (the count grows)
    x = _solve(solver, rhs)
    assert (choice.used, choice.fallbacks) == ("ldlt", 2)
    np.testing.assert_allclose(x, np.linalg.solve(M, rhs), rtol=1e-12)
    solver.destroy()


def test_cholesky_is_used_again_after_a_failed_one():
    """A failed SYM = 1 factorisation (a null pivot) leaves PETSc's factor unusable (it skips
    every later numeric factorisation while INFOG(1) < 0): the factor is made afresh, so new
    values with the same pattern, SPD now, are factorised by Cholesky again."""
    saddle = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                       [0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 2.0, 0.0]])
    spd = _with_eigenvalues([1.0, 2.0, 3.0, 4.0])
    solver = _full_solve(saddle)
    rhs = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(_solve(solver, rhs), np.linalg.solve(saddle, rhs), rtol=1e-12)
    choice = solver.factor_choice
    assert (choice.used, choice.fallbacks) == ("ldlt", 1)
    idx = np.arange(4, dtype=PETSc.IntType)
    solver.A.setValues(idx, idx, spd.ravel())
    solver.A.assemble()
    np.testing.assert_allclose(_solve(solver, rhs), np.linalg.solve(spd, rhs), rtol=1e-12)
    assert (choice.used, choice.fallbacks, choice.negative_pivots) == ("cholesky", 1, 0)
    solver.destroy()


def test_an_inaccurate_unpivoted_solve_falls_back_to_pivoted_ldlt():
    """A tiny pivot (1e-13 next to O(1) couplings): the unpivoted factor completes with a
    negative pivot but its solve misses ||M x - b|| <= SOLVE_RTOL ||b|| (element growth);
    the check factorises M with pivoting and the solve is numpy's."""
    eps = 1e-13
    M = np.array([[eps, 1.0, 1.0], [1.0, 1.0, 2.0], [1.0, 2.0, 1.0]])
    solver = _full_solve(M)
    rhs = np.array([1.0, -1.0, 0.5])
    b = solver.A.createVecLeft()
    b.array[:] = rhs
    x = b.duplicate()
    solver.factorise()
    choice = solver.factor_choice
    # the unpivoted factor on its own: how far its answer is (the check's reason)
    choice.ksp.solve(b, x)
    r = np.linalg.norm(M @ x.array - rhs) / np.linalg.norm(rhs)
    assert solver.solve(b, x) > 0
    if r > 1e-6:
        assert (choice.used, choice.fallbacks) == ("ldlt", 1)
    else:  # MUMPS's scaling made the unpivoted factor accurate after all: kept
        assert (choice.used, choice.fallbacks) == ("cholesky", 0)
    np.testing.assert_allclose(x.array, np.linalg.solve(M, rhs), rtol=1e-9)
    solver.destroy()


def test_cholesky_only_fails_on_an_indefinite_matrix():
    """factorisation = "cholesky": a null pivot fails the factorisation (PETSc.Error, a failed
    Newton iteration); the next one, SPD values on the same pattern, succeeds (the failed
    factor was dropped)."""
    saddle = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                       [0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 2.0, 0.0]])
    solver = _full_solve(saddle, "cholesky")
    with pytest.raises(PETSc.Error):
        solver.factorise()
    spd = _with_eigenvalues([1.0, 2.0, 3.0, 4.0])
    idx = np.arange(4, dtype=PETSc.IntType)
    solver.A.setValues(idx, idx, spd.ravel())
    solver.A.assemble()
    rhs = np.ones(4)
    np.testing.assert_allclose(_solve(solver, rhs), np.linalg.solve(spd, rhs), rtol=1e-12)
    assert solver.factor_choice.used == "cholesky"
    solver.destroy()


def test_cholesky_only_refuses_negative_pivots():
    solver = _full_solve(_with_eigenvalues([-1.0, 1.0, 2.0, 3.0]), "cholesky")
    with pytest.raises(PETSc.Error):
        solver.factorise()
    solver.destroy()


def test_lu_keeps_lu_for_a_symmetric_matrix():
    M = _with_eigenvalues([1.0, 2.0, 3.0, 4.0])
    solver = _full_solve(M, "lu")
    rhs = np.ones(4)
    np.testing.assert_allclose(_solve(solver, rhs), np.linalg.solve(M, rhs), rtol=1e-12)
    assert solver.ksp.getPC().getType() == "lu" and not solver.factor_choice.symmetric
    solver.destroy()


def test_bad_factorisation_values_are_refused():
    with pytest.raises(ValueError, match="NewtonOptions.factorisation = 'qr'.*auto, cholesky, "
                       "ldlt, lu"):
        NewtonOptions(factorisation="qr")
    ksp = PETSc.KSP().create(MPI.COMM_SELF)
    with pytest.raises(ValueError, match="factorisation = 'LDLT'"):
        FactorChoice(ksp, factorisation="LDLT")
    ksp.destroy()
    assert FACTORISATIONS == ("auto", "cholesky", "ldlt", "lu")


def test_model_file_factorisation_key():
    from pydantic import ValidationError

    from lambdamuscle.modelfile.schema import NewtonSpec

    assert NewtonSpec(factorisation="ldlt").factorisation == "ldlt"
    with pytest.raises(ValidationError, match="factorisation"):
        NewtonSpec(factorisation="pardiso")


def test_model_file_key_reaches_newton_options():
    from types import SimpleNamespace

    from lambdamuscle.modelfile.build import newton_options
    from lambdamuscle.modelfile.schema import NewtonSpec

    for value in FACTORISATIONS:
        spec = NewtonSpec(factorisation=value)
        model = SimpleNamespace(spec=SimpleNamespace(analysis=SimpleNamespace(newton=spec)))
        assert newton_options(model).factorisation == value


def _events() -> dict[str, int]:
    return {name: int(PETSc.Log.Event(name).getPerfInfo()["count"])
            for name in ("MatCholFctrSym", "MatCholFctrNum", "MatLUFactorSym")}


def cube_run(factorisation: str, n: int = 4) -> dict:
    """The muscle cube (bench.cube), 3 of its 10 steps: Newton's iterations, residual norms,
    the factorisations' counts in PETSc's log, the fallbacks and the final w."""
    from lambdamuscle.bench.cube import cube_control, cube_problem
    from lambdamuscle.solvers.stepping import run_steps

    PETSc.Log.begin()
    pr = cube_problem(n, MPI.COMM_WORLD)
    pr.newton_options.factorisation = factorisation
    before = _events()
    summary = run_steps(pr, cube_control(0.3))
    after = _events()
    choice = pr._solver.linear.factor_choice
    w = pr.w.x.petsc_vec
    out = {"iterations": [s.iterations for s in summary.steps],
           "norms": [list(map(float, s.residual_norms)) for s in summary.steps],
           "fallbacks": sum(s.newton.spd_fallbacks for s in summary.steps),
           "fallbacks_choice": choice.fallbacks, "used": choice.used,
           "indefinite": choice.indefinite,
           "events": {k: after[k] - before[k] for k in after},
           "w_norm": float(w.norm())}
    # this rank's values, not a Vec: a Vec copy keeps the mesh's communicator, which is
    # freed with the problem once this returns (seen: "Invalid communicator" in a later copy)
    out["w"] = w.array.copy()
    return out


def compare_cube(n: int = 4) -> dict:
    """The cube by "auto" (Cholesky) and "ldlt": iterations, norms, solutions."""
    a, b = cube_run("auto", n), cube_run("ldlt", n)
    comm = MPI.COMM_WORLD
    diff = np.sqrt(comm.allreduce(float(np.square(a["w"] - b["w"]).sum()), op=MPI.SUM)
                   / comm.allreduce(float(np.square(b["w"]).sum()), op=MPI.SUM))
    pairs = [(x, y) for ra, rb in zip(a["norms"], b["norms"], strict=True)
             for x, y in zip(ra, rb, strict=False) if y > 1e-6 * rb[0]]
    norm_diff = max(abs(x - y) / y for x, y in pairs)
    for r in (a, b):
        r.pop("w")
    return {"auto": a, "ldlt": b, "solution_difference": diff,
            "residual_norm_difference": norm_diff}


def _check_cube(res: dict) -> None:
    a, b = res["auto"], res["ldlt"]
    assert a["used"] == "cholesky" and b["used"] == "ldlt"
    assert a["iterations"] == b["iterations"]
    assert a["fallbacks"] == a["fallbacks_choice"] == 0
    # the first iterate of a step has an indefinite S: its unpivoted factor passed the check
    assert a["indefinite"] >= 1
    assert res["residual_norm_difference"] < 1e-5
    assert res["solution_difference"] < 1e-10
    its = sum(a["iterations"])
    for r in (a, b):  # the analysis once, a numeric factorisation at each iteration
        assert r["events"] == {"MatCholFctrSym": 1, "MatCholFctrNum": its,
                               "MatLUFactorSym": 0}, r["events"]


def test_cube_iterates_equal_ldlt_and_symbolic_once():
    """The cube (3 quasi-static steps) by Cholesky and by LDL^T with pivoting: the same
    iterations, residual norms to 1e-5 (relative, those above 1e-6 of the first), solutions
    to 1e-10; each run makes MUMPS's analysis once (PETSc's log: one MatCholFctrSym) and one numeric
    factorisation per Newton iteration."""
    _check_cube(compare_cube())


@pytest.mark.mpi
def test_cube_iterates_equal_ldlt_on_two_ranks(tmp_path):
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    _check_cube(run_on_ranks(__file__, 2, tmp_path / "two.json"))


if __name__ == "__main__":
    result = compare_cube()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))
