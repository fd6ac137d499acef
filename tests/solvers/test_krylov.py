"""The iterative linear solves of Newton (solvers/krylov.py): the direct answer to Newton's
tolerance, the rigid-body near-nullspace, the forcing term, the selection by size, and a
Krylov failure reported as a failed Newton iteration."""

from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.bench.cube import (
    cube_answers,
    cube_control,
    cube_problem,
    cube_uniaxial_state,
)
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers import krylov
from lambdamuscle.solvers.krylov import (
    AUTO_MIN_UNKNOWNS,
    FieldSplitSolve,
    ForcingTerm,
    IterativeSolve,
    choose_iterative,
    iterative_petsc_options,
)
from lambdamuscle.solvers.linear import ReducedSolve, cellwise_pairs
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import run_steps

HERE = Path(__file__).resolve().parent


def _run_cube(n, linear_solver, petsc_options=None):
    pr = cube_problem(n, linear_solver=linear_solver, petsc_options=petsc_options)
    pr.build()
    summary = run_steps(pr, cube_control())
    return pr, summary


@pytest.fixture(scope="module")
def direct_cube():
    pr, summary = _run_cube(3, "direct")
    return cube_answers(pr), pr.w.x.array.copy(), summary


def _u_dofs(pr):
    return krylov.displacement_dofs(pr.W)[0]


@pytest.mark.parametrize("extra, method", [(None, FieldSplitSolve),
                                           ({"pc_type": "gamg"}, IterativeSolve)])
def test_iterative_gives_the_direct_answer(direct_cube, extra, method):
    ref, w_ref, _ = direct_cube
    pr, summary = _run_cube(3, "iterative", extra)
    lin = pr._solver.linear
    assert isinstance(lin, method)
    got = cube_answers(pr)
    # Newton's tolerance: |R| <= 1e-9 |R_ref| on both paths
    for key in ("reaction_x_N", "P11_Pa", "u_nodal_norm_m"):
        assert got[key] == pytest.approx(ref[key], rel=1e-7), key
    u = _u_dofs(pr)
    diff = np.linalg.norm(pr.w.x.array[u] - w_ref[u]) / np.linalg.norm(w_ref[u])
    assert diff < 1e-7
    s = lin.krylov_summary()
    assert s["krylov_iterations"] > 0 and s["solves"] == len(lin.iterations)
    assert min(lin.etas) >= lin.forcing.eta_min and max(lin.etas) <= lin.forcing.eta_max


def test_newton_still_reaches_its_tolerance_with_inexact_solves():
    counts = {}
    for path in ("direct", "iterative"):
        pr = cube_problem(3, linear_solver=path)
        pr.build()
        pr.set_time(0.1)
        res = pr.solve()
        assert res.converged
        norms = res.residual_norms
        assert norms[-1] <= pr.newton_options.rtol * max(norms)
        counts[path] = res.iterations
    # the forcing term in [1e-10, 1e-6]: at most one Newton iteration more than the direct
    # path (3 here); the earlier [1e-6, 1e-3] took 3 more on the cube (module docstring)
    assert counts["iterative"] <= counts["direct"] + 1


def _unconstrained_solve(n=2, method="gamg"):
    """A cube without Dirichlet conditions at the reference state: the tangent is linear
    elasticity (K z = 0 for every rigid-body mode z)."""
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, n, n, n))
    pr = SolidProblem(fm, [MaterialRegion("all", Blemker(g1=500.0, g2=500.0, p1=0.05,
                                                         p2=6.6, lofl=1.0, lam_max=1.4,
                                                         smax=3e5, activation=0.0,
                                                         kappa=1e7))],
                      fibres=(1.0, 0.0, 0.0))
    pr.build()
    s = pr._solver
    s.assemble_residual()
    s.assemble_tangent()
    pairs = cellwise_pairs(pr.W)
    none = np.zeros(0, dtype=np.int64)
    if method == "gamg":
        lin = IterativeSolve(s.A, pr.W, pairs, none, "test_krylov_unconstrained_")
    else:
        lin = FieldSplitSolve(s.A, pr.W, pairs, none, "test_krylov_unconstrained_fs_")
    return pr, lin


def test_rigid_body_modes_are_the_near_nullspace_and_null_vectors_of_S():
    pr, lin = _unconstrained_solve()
    lin.factorise()
    S = lin.S
    assert S.getBlockSize() == 3
    nns = S.getNearNullSpace()
    vecs = nns.getVecs()
    assert len(vecs) == 6
    gram = np.array([[a.dot(b) for b in vecs] for a in vecs])
    assert np.allclose(gram, np.eye(6), atol=1e-12)
    y = vecs[0].duplicate()
    scale = S.norm(PETSc.NormType.INFINITY)
    for z in vecs:
        S.mult(z, y)
        assert y.norm() <= 1e-9 * scale * z.norm()
    # a translation and a rotation about z, as closed forms of the node coordinates
    X = krylov.displacement_dofs(pr.W)[1]
    rot = np.column_stack([-(X[:, 1] - X[:, 1].mean()), X[:, 0] - X[:, 0].mean(),
                           np.zeros(len(X))]).ravel()
    span = np.array([v.array_r for v in vecs]).T
    for mode in (np.tile([1.0, 0.0, 0.0], len(X)), rot):
        coef, *_ = np.linalg.lstsq(span, mode, rcond=None)
        assert np.linalg.norm(span @ coef - mode) <= 1e-10 * np.linalg.norm(mode)
    # a non-rigid field (a stretch) is not a null vector
    stretch = y.duplicate()
    stretch.array[:] = np.column_stack([X[:, 0], 0 * X[:, 0], 0 * X[:, 0]]).ravel()
    S.mult(stretch, y)
    assert y.norm() > 1e-3 * scale * stretch.norm()
    lin.destroy()


def test_fieldsplit_carries_the_modes_on_the_displacement_split():
    pr, lin = _unconstrained_solve(method="fieldsplit")
    nns = lin.is_u.query("nearnullspace")
    assert nns is not None and len(nns.getVecs()) == 6
    assert lin.is_u.getBlockSize() == 3 and lin.is_c.getBlockSize() == 2
    lin.destroy()


def test_the_condensed_tangent_is_symmetric():
    pr = cube_problem(3)
    pr.build()
    pr.set_time(0.3)
    assert pr.solve().converged
    s = pr._solver
    s.assemble_residual()
    s.assemble_tangent()
    assert isinstance(s.linear, ReducedSolve)
    s.linear.factorise()
    S = s.linear.S
    St = S.copy()
    St.transpose()
    St.axpy(-1.0, S)
    assert St.norm() <= 1e-12 * S.norm()


def _krylov_iterations_on_one_tangent(n: int, t: float = 0.1) -> int:
    """GMRES iterations of the default fieldsplit to 1e-6 on the cube-n tangent at its exact
    state of t, for a fixed random right-hand side on the free displacement rows."""
    pr = cube_problem(n, linear_solver="iterative")
    pr.build()
    pr.set_time(t)
    cube_uniaxial_state(pr, t)
    s = pr._solver
    assert s.assemble_residual()[0] < 1e-12  # the homogeneous state is the equilibrium
    s.assemble_tangent()
    b = s.b.duplicate()
    b.array[:] = np.random.default_rng(1).standard_normal(len(b.array))
    b.array[s._bc_dofs] = 0.0
    b.array[cellwise_pairs(pr.W).ravel()] = 0.0
    lin = FieldSplitSolve(s.A, pr.W, cellwise_pairs(pr.W), s._bc_dofs, f"test_krylov_h{n}_",
                          forcing=ForcingTerm(fixed=1e-6))
    lin.factorise()
    x = b.duplicate()
    assert lin.solve(b, x) > 0
    y = b.duplicate()
    s.A.mult(x, y)
    y.axpy(-1.0, b)
    assert y.norm() <= 1.01e-6 * b.norm()
    its = lin.iterations[-1]
    lin.destroy()
    return its


def test_krylov_iterations_are_bounded_and_about_flat_in_n():
    # default (4 Chebyshev / Jacobi steps a level): 36 and 52 iterations; with 2 steps (the
    # earlier default) 47 and 93, which fails the ratio bound
    coarse, fine = (_krylov_iterations_on_one_tangent(n) for n in (6, 12))
    assert fine <= 80
    assert fine <= 1.6 * coarse


def test_forcing_term_eisenstat_walker():
    f = ForcingTerm(eta_max=1e-2, eta_min=1e-8, gamma=0.9, alpha=2.0)
    assert f.next(1.0, None, None) == 1e-2            # a first solve
    assert f.next(2.0, 1.0, 1e-3) == 1e-2             # the residual grew: a new start
    assert f.next(0.01, 1.0, 1e-3) == pytest.approx(0.9 * 1e-4)   # gamma (r_k/r_k-1)^alpha
    assert f.next(1e-9, 1.0, 1e-3) == 1e-8            # floor eta_min
    g = ForcingTerm(eta_max=0.9, eta_min=1e-8)
    # safeguard: gamma eta_{k-1}^alpha = 0.9 * 0.5^2 > 0.1 keeps eta from dropping
    assert g.next(0.01, 1.0, 0.5) == pytest.approx(0.9 * 0.25)
    assert ForcingTerm(fixed=1e-5).next(0.1, 1.0, 1e-3) == 1e-5
    with pytest.raises(ValueError, match="eta_min"):
        ForcingTerm(eta_min=0.0)
    with pytest.raises(ValueError, match="fixed"):
        ForcingTerm(fixed=2.0)


def test_petsc_options_merge_replaces_the_direct_defaults():
    out = iterative_petsc_options({"ksp_type": "preonly", "pc_type": "lu",
                                   "pc_factor_mat_solver_type": "mumps",
                                   "pc_gamg_threshold": 0.05})
    assert out["ksp_type"] == "gmres" and out["pc_type"] == "gamg"
    assert "pc_factor_mat_solver_type" not in out
    assert out["pc_gamg_threshold"] == 0.05


def test_auto_selection_picks_by_size(monkeypatch):
    assert not choose_iterative("auto", AUTO_MIN_UNKNOWNS - 1, True)
    assert choose_iterative("auto", AUTO_MIN_UNKNOWNS, True)
    assert not choose_iterative("auto", 10 * AUTO_MIN_UNKNOWNS, False)
    assert choose_iterative("iterative", 10, True)
    assert not choose_iterative("direct", 10 * AUTO_MIN_UNKNOWNS, True)
    with pytest.raises(ValueError, match="linear_solver = 'iterative' needs"):
        choose_iterative("iterative", 10, False)
    with pytest.raises(ValueError, match="linear_solver = 'bogus'"):
        choose_iterative("bogus", 10, True)
    # through the Newton solver: cube-3 has 4^3 nodes x 3 + 27 cells x 2 = 246 unknowns
    pr = cube_problem(3, linear_solver="auto")
    pr.build()
    assert pr._solver.A.getSize()[0] == 246
    assert isinstance(pr._solver.linear, ReducedSolve)
    assert not getattr(pr._solver.linear, "iterative", False)
    monkeypatch.setattr(krylov, "AUTO_MIN_UNKNOWNS", 246)
    pr = cube_problem(3, linear_solver="auto")
    pr.build()
    assert isinstance(pr._solver.linear, FieldSplitSolve)


def test_bad_linear_solver_names_the_field():
    with pytest.raises(ValueError, match="NewtonOptions.linear_solver = 'krylov'.*direct"):
        NewtonOptions(linear_solver="krylov")


def test_iterative_needs_the_condensed_system():
    pr = cube_problem(3, linear_solver="iterative")
    pr.newton_options.linear_system = "full"
    with pytest.raises(ValueError, match="needs a displacement field"):
        pr.build()


@pytest.mark.parametrize("extra", [{}, {"pc_type": "gamg"}])
def test_krylov_divergence_is_a_failed_newton_iteration(extra):
    pr = cube_problem(3, linear_solver="iterative",
                      petsc_options={"ksp_max_it": 1, "ksp_rtol": 1e-12} | extra)
    pr.build()
    pr.set_time(0.1)
    res = pr.solve()
    assert not res.converged
    assert "linear solver failed" in res.reason
    retry = " (with its retry)" if not extra else ""
    assert f"DIVERGED_MAX_IT after {1 if extra else 2} Krylov iterations{retry}" in res.reason
    assert "required 1.0e-12" in res.reason


@pytest.mark.parametrize("method", ["gamg", "fieldsplit"])
def test_a_nan_right_hand_side_is_a_reported_ksp_failure(method):
    pr, lin = _unconstrained_solve(method=method)
    s = pr._solver
    lin.factorise()
    b = s.b.copy()
    b.array[0] = np.nan
    x = b.duplicate()
    reason = lin.solve(b, x)
    assert reason < 0
    assert "DIVERGED_NAN" in lin.failure_detail
    # a good right-hand side afterwards (in the range of the unconstrained K): solved, and
    # the detail is cleared
    z = b.duplicate()
    z.array[:] = np.random.default_rng(1).standard_normal(len(z.array)) * 1e-6
    s.A.mult(z, b)
    assert lin.solve(b, x) > 0 and lin.failure_detail == ""
    lin.destroy()


def _forced_rhs(pr, lin, seed):
    s = pr._solver
    lin.factorise()
    z = s.b.duplicate()
    z.array[:] = np.random.default_rng(seed).standard_normal(len(z.array)) * 1e-6
    b = s.b.duplicate()
    s.A.mult(z, b)
    return b, b.duplicate()


def test_max_it_with_the_residual_under_eta_max_is_accepted():
    pr, lin = _unconstrained_solve(method="fieldsplit")
    lin.forcing = ForcingTerm(eta_max=0.5, fixed=1e-12)
    lin.ksp.setTolerances(max_it=3)
    b, x = _forced_rhs(pr, lin, 2)
    assert lin.solve(b, x) == PETSc.KSP.ConvergedReason.CONVERGED_ITS
    assert lin.accepted_at_eta_max == 1 and lin.iterations == [3] and lin.retries == 0
    assert lin.ksp.getResidualNorm() <= 0.5 * b.norm()
    lin.destroy()


def test_max_it_far_from_the_tolerance_continues_with_twice_the_basis_then_fails():
    pr, lin = _unconstrained_solve(method="fieldsplit")
    lin.forcing = ForcingTerm(eta_max=1e-9, eta_min=1e-12, fixed=1e-12, max_it_accept=1e-9)
    lin.ksp.setTolerances(max_it=3)
    b, x = _forced_rhs(pr, lin, 2)
    reason = lin.solve(b, x)
    assert reason == PETSc.KSP.ConvergedReason.DIVERGED_MAX_IT
    # 3 iterations, then 3 more from where they stopped: the residual went on falling
    assert lin.retries == 1 and lin.iterations == [6]
    assert "DIVERGED_MAX_IT after 6 Krylov iterations (with its retry)" in lin.failure_detail
    y = b.duplicate()
    pr._solver.A.mult(x, y)
    y.axpy(-1.0, b)
    lin2 = FieldSplitSolve(pr._solver.A, pr.W, cellwise_pairs(pr.W), np.zeros(0, np.int64),
                           "test_krylov_three_its_")
    lin2.forcing = lin.forcing
    lin2.ksp.setTolerances(max_it=3)
    lin2.factorise()
    first = x.duplicate()
    lin2.ksp.solve(b, first)  # the 3 iterations alone
    z = b.duplicate()
    pr._solver.A.mult(first, z)
    z.axpy(-1.0, b)
    assert y.norm() < z.norm()
    # the same solve with max_it_accept at 0.5 (the default) takes the reduced residual
    lin.forcing = ForcingTerm(eta_max=1e-9, eta_min=1e-12, fixed=1e-12)
    if z.norm() <= 0.5 * b.norm():
        assert lin.solve(b, x) == PETSc.KSP.ConvergedReason.CONVERGED_ITS
        assert lin.accepted_at_max_it == 1 and lin.retries == 1
    for obj in (lin, lin2):
        obj.destroy()


def _forced_max_it_run(max_it: int, t_end: float = 0.3):
    pr = cube_problem(3, linear_solver="iterative" if max_it else "direct",
                      petsc_options={"ksp_max_it": max_it} if max_it else None)
    pr.build()
    summary = run_steps(pr, cube_control(t_end))
    return pr, summary


@pytest.fixture(scope="module")
def direct_cube_short():
    pr, summary = _forced_max_it_run(0)
    return cube_answers(pr), summary.newton_iterations


@pytest.mark.parametrize("max_it", [8, 15])
def test_newton_converges_with_a_forced_small_max_it(direct_cube_short, max_it):
    # the solves stop at max_it (8: every one) with |r| <= 0.5 |r_0|: each is taken as an
    # inexact Newton step, and Newton still reaches the direct answer to its tolerance
    ref, direct_its = direct_cube_short
    pr, summary = _forced_max_it_run(max_it)
    got = cube_answers(pr)
    for key in ("reaction_x_N", "P11_Pa", "u_nodal_norm_m"):
        assert got[key] == pytest.approx(ref[key], rel=1e-7), key
    s = pr._solver.linear.krylov_summary()
    assert s["krylov_per_solve_max"] <= 2 * max_it
    assert s["accepted_at_max_it"] > 0
    assert summary.failed_attempts == 0
    assert summary.newton_iterations > direct_its


def test_model_file_key():
    from lambdamuscle.modelfile.schema import NewtonSpec

    assert NewtonSpec().linear_solver == "direct"
    assert NewtonSpec(linear_solver="iterative").linear_solver == "iterative"
    with pytest.raises(ValueError, match="linear_solver"):
        NewtonSpec(linear_solver="krylov")


def test_bench_case_records_krylov_counts_and_memory(direct_cube, tmp_path, monkeypatch):
    from lambdamuscle.bench.worker import run_case

    monkeypatch.setenv("LAMBDAMUSCLE_BENCH_FIELD_DIR", str(tmp_path))
    res = run_case("cube-3-iter", repeats=1)
    assert res["status"] == "ok"
    kry = res["info"]["krylov"]
    assert kry["method"] == "FieldSplitSolve" and kry["krylov_iterations"] > 0
    assert kry["krylov_per_newton_iteration"] == pytest.approx(
        kry["krylov_iterations"] / res["newton_iterations_all"])
    assert len(res["info"]["peak_rss_mib_per_rank"]) == 1
    assert res["info"]["peak_rss_mib_per_rank"][0] > 50.0
    assert res["reference"]["matrix"] == "iterative" and res["reference"]["solve_s"] > 0
    # the reference's CPU time gives the CPU overhead ratio, as for the direct path
    assert res["reference"]["factor_and_solve_cpu_s_all_ranks"] > 0
    assert res["overhead_ratio_cpu"] == pytest.approx(
        res["iteration_cpu_s_all_ranks"] / res["reference"]["factor_and_solve_cpu_s_all_ranks"])
    ref = direct_cube[0]
    for key in ("reaction_x_N", "P11_Pa", "u_nodal_norm_m"):
        assert res["answers"][key] == pytest.approx(ref[key], rel=1e-7), key
    field = np.load(tmp_path / "cube-3-iter_np1_t1_u.npz")
    assert field["u"].shape == (64, 3) and field["X"].shape == (64, 3)
    assert np.linalg.norm(field["u"]) == pytest.approx(res["answers"]["u_nodal_norm_m"])


def _two_rank_answers() -> dict:
    pr, _ = _run_cube(3, "iterative")
    lin = pr._solver.linear
    forced, summary = _forced_max_it_run(8)
    return cube_answers(pr) | {
        "method": type(lin).__name__,
        "krylov_iterations": lin.krylov_summary()["krylov_iterations"],
        "forced": cube_answers(forced), "forced_failed_attempts": summary.failed_attempts,
        "forced_accepted": forced._solver.linear.krylov_summary()["accepted_at_max_it"]}


@pytest.mark.mpi
def test_iterative_on_two_ranks(direct_cube, direct_cube_short, tmp_path):
    from mpi_script import run_on_ranks

    ref = direct_cube[0]
    out = run_on_ranks(__file__, 2, tmp_path / "out.json")
    for key in ("reaction_x_N", "P11_Pa", "u_nodal_norm_m"):
        assert out[key] == pytest.approx(ref[key], rel=1e-7), key
    assert out["method"] == "FieldSplitSolve" and out["krylov_iterations"] > 0
    # max_it = 8: the accept / continue decisions are the same on both ranks (a rank alone
    # deciding otherwise would hang or cut the step on one rank only)
    short = direct_cube_short[0]
    for key in ("reaction_x_N", "P11_Pa", "u_nodal_norm_m"):
        assert out["forced"][key] == pytest.approx(short[key], rel=1e-7), key
    assert out["forced_accepted"] > 0 and out["forced_failed_attempts"] == 0


if __name__ == "__main__":
    import json
    import sys

    from lambdamuscle._dolfinx import MPI

    result = _two_rank_answers()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))
