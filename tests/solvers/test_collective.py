"""Failure decisions are taken on all ranks alike: a failure seen on ONE rank only (a PETSc
error raised there in the factorisation or the solve, a singular cell block among its
cells, a solve that raised there) fails the Newton iteration / the step on every rank, the
stepper cuts back on all of them and the run ends with the answer of a run without the
failure. Before, the rank that saw it went on to the failure report (a collective) while
the others were in the next factorisation: a deadlock.

Run as a script (``mpiexec -n 2 python test_collective.py OUT.json``) it runs each case
and writes what each rank saw; the test runs it under a timeout (a hang fails it)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.collective import all_ranks, any_rank, min_over_ranks
from lambdamuscle.solvers.linear import ReducedSolve
from lambdamuscle.solvers.stepping import StepControl, run_steps

CASES = ("none", "factorise-raises", "solve-raises", "singular-cell-block", "step-raises",
         "forming-s-raises")
#: the rank that sees the failure
FAILING_RANK = 1


def _bar() -> SolidProblem:
    fm = create_fe_mesh(box_mesh(4e-3, 1e-3, 1e-3, 8, 2, 2), MPI.COMM_WORLD)
    mat = make_material("neo-hookean", mu=1e3, kappa=1e5)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [
        Dirichlet("xmax", 0, lambda t: 4e-4 * t)]
    return SolidProblem(fm, [MaterialRegion("all", mat)], dirichlet=bcs)


def _once_on_failing_rank(comm):
    """``should()``: True on FAILING_RANK at its first call, else False."""
    state = {"done": False}

    def should() -> bool:
        if comm.rank != FAILING_RANK or state["done"]:
            return False
        state["done"] = True
        return True

    return should


def run_case(case: str) -> dict:
    """Solve the bar in 2 steps with ``case``'s one-rank failure at the first attempt."""
    pr = _bar()
    pr.set_time(0.0)
    pr.build()
    comm = pr.mesh.comm
    solver = pr.solver
    linear = solver.linear
    assert isinstance(linear, ReducedSolve) and linear.condensed
    first = _once_on_failing_rank(comm)
    if case == "factorise-raises":  # an error PETSc raised on this rank only, afterwards
        real = linear.factorise

        def factorise():
            real()
            if first():
                raise PETSc.Error(76)

        linear.factorise = factorise
    elif case == "solve-raises":
        real_solve = linear.solve

        def solve(b, x):
            reason = real_solve(b, x)
            if first():
                raise PETSc.Error(76)
            return reason

        linear.solve = solve
    elif case == "singular-cell-block":  # one cell's (p, J) block zero on this rank only
        real_take = linear._take_blocks

        def take():
            real_take()
            zero = first()
            K = linear.Kcc
            if zero:
                r0 = K.getOwnershipRange()[0]
                rows = np.array([r0, r0 + 1], dtype=PETSc.IntType)
                K.setValues(rows, rows, np.zeros(4), addv=PETSc.InsertMode.INSERT_VALUES)
            K.assemble()  # collective: every rank

        linear._take_blocks = take
    elif case == "forming-s-raises":  # S = K_rr - K_rc D^-1 K_cr fails on this rank only
        real_subtract = linear._subtract_product  # (the refined face's first loaded step)

        def subtract():
            if first():
                raise PETSc.Error(75)
            real_subtract()

        linear._subtract_product = subtract
    elif case == "step-raises":  # Newton converged here, then an error on this rank only
        real_problem_solve = pr.solve

        def problem_solve():
            res = real_problem_solve()
            if first():
                raise PETSc.Error(76)
            return res

        pr.solve = problem_solve
    summary = run_steps(pr, StepControl(t_end=1.0, dt=0.5, dt_min=0.1, dt_max=0.5))
    u = pr.w.sub(0).collapse().x.array
    tip = comm.allreduce(float(np.abs(u).max()) if len(u) else 0.0, op=MPI.MAX)
    return {"failed_attempts": summary.failed_attempts, "steps": len(summary.steps),
            "iterations": summary.newton_iterations, "max_u": tip}


def _helpers(comm) -> dict:
    flag = comm.rank == FAILING_RANK
    return {"any": any_rank(comm, flag), "all": all_ranks(comm, flag),
            "min": min_over_ranks(comm, -comm.rank)}


def test_helpers_on_one_rank():
    comm = MPI.COMM_SELF
    assert any_rank(comm, True) and not any_rank(comm, False)
    assert all_ranks(comm, True) and not all_ranks(comm, False)
    assert min_over_ranks(comm, -3) == -3
    assert any_rank(None, True) and not all_ranks(None, False)


@pytest.mark.parametrize("case", CASES[1:])
def test_a_failure_on_one_rank_fails_the_attempt(case):
    """On one rank (here the failing rank is the only one when the test runs serially, so
    use rank 0): the same cut-back, and the same answer as the run without it."""
    global FAILING_RANK
    keep, FAILING_RANK = FAILING_RANK, 0
    try:
        ref, got = run_case("none"), run_case(case)
    finally:
        FAILING_RANK = keep
    assert ref["failed_attempts"] == 0 and got["failed_attempts"] == 1
    assert got["max_u"] == pytest.approx(ref["max_u"], rel=1e-9)


@pytest.mark.mpi
def test_a_failure_on_one_rank_fails_it_on_every_rank(tmp_path):
    """2 ranks, the failure on rank 1 only: both ranks cut the step once, take the same
    steps and end where the run without a failure ends (no hang: under a timeout)."""
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    res = run_on_ranks(__file__, 2, tmp_path / "two.json", timeout=180)
    assert res["helpers"] == [{"any": True, "all": False, "min": -1}] * 2
    ref = res["none"][0]
    assert ref["failed_attempts"] == 0
    for case in CASES[1:]:
        ranks = res[case]
        assert ranks[0] == ranks[1], (case, ranks)  # the same decisions on both ranks
        assert ranks[0]["failed_attempts"] == 1, (case, ranks)
        assert ranks[0]["max_u"] == pytest.approx(ref["max_u"], rel=1e-9), case


if __name__ == "__main__":
    world = MPI.COMM_WORLD
    out = {"helpers": world.allgather(_helpers(world))}
    for name in CASES:
        out[name] = world.allgather(run_case(name))
    if world.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(out))
