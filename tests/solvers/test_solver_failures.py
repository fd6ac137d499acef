"""Every solver failure is a failed Newton iteration: a PETSc error raised in the linear solve
(MUMPS error 76 in the issue), a singular tangent (rank deficiency reported from MUMPS's
null-pivot count), a non-finite residual; the stepper cuts back on each and reports what it
saw. The PETSc option allow-list of model files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.fem.boundary import Dirichlet, NodalForce
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers import linear
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.petsc_options import (
    ALLOWED_KEYS,
    KSP_TYPES,
    PC_TYPES,
    PetscOptionError,
    check_petsc_options,
)
from lambdamuscle.solvers.stepping import StepControl, StepFailedError, run_steps


def _bar(dirichlet=True, loads=(), linear_system="condensed", mu=1e3):
    fm = create_fe_mesh(box_mesh(2e-3, 1e-3, 1e-3, 2, 1, 1))
    mat = make_material("neo-hookean", mu=mu, kappa=1e5)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [
        Dirichlet("xmax", 0, lambda t: 2e-4 * t)] if dirichlet else []
    return SolidProblem(fm, [MaterialRegion("all", mat)], dirichlet=bcs, loads=list(loads),
                        newton=NewtonOptions(linear_system=linear_system))


@pytest.mark.parametrize("system", ["condensed", "full"])
def test_a_petsc_error_in_the_solve_is_a_failed_iteration(monkeypatch, system):
    """The first two linear solves raise PETSc.Error(76) (as MUMPS did in the issue): the
    stepper cuts the step twice and then solves it; nothing escapes."""
    pr = _bar(linear_system=system)
    pr.set_time(0.0)
    pr.build()
    solve = type(pr.solver.linear).solve
    calls = {"n": 0}

    def failing(self, b, x):
        calls["n"] += 1
        if calls["n"] <= 2:
            raise PETSc.Error(76)
        return solve(self, b, x)

    monkeypatch.setattr(type(pr.solver.linear), "solve", failing)
    results = []
    summary = run_steps(pr, StepControl(t_end=1.0, dt=1.0, dt_min=0.1),
                        on_step=results.append)
    assert summary.failed_attempts == 2
    assert summary.steps[0].cuts == 2 and math.isclose(summary.steps[-1].time, 1.0)


def test_the_reason_names_the_petsc_error(monkeypatch):
    pr = _bar()
    pr.set_time(1.0)
    pr.build()
    monkeypatch.setattr(type(pr.solver.linear), "solve",
                        lambda self, b, x: (_ for _ in ()).throw(PETSc.Error(76)))
    res = pr.solve()
    assert not res.converged and "PETSc error 76 in the solve" in res.reason


def test_a_singular_tangent_reports_its_rank_deficiency():
    """No boundary condition, a nodal force: the quasi-static tangent has the 6 rigid modes
    in its null space (MUMPS factorises it with tiny pivots; the updates invert elements);
    when the stepper gives up, the reason says what MUMPS's null-pivot detection saw:
    rank deficiency 6 (not a guess)."""
    pr = _bar(dirichlet=False, loads=[NodalForce("xmax", (1e-3, 0.0, 0.0))],
              linear_system="full")
    with pytest.raises(StepFailedError) as info:
        run_steps(pr, StepControl(t_end=1.0, dt=1.0, dt_min=0.5))
    reason = info.value.result.reason
    assert "has rank deficiency 6 (MUMPS null pivots)" in reason, reason
    assert "rank deficiency 6" in str(info.value)


def test_null_pivots_counts_the_rank_deficiency():
    n = 12
    A = PETSc.Mat().createAIJ([n, n], nnz=1, comm=PETSc.COMM_SELF)
    for i in range(n):
        A.setValue(i, i, 2.0 if i < 9 else 0.0)
    A.assemble()
    assert linear.null_pivots(A) == 3
    A.destroy()


@pytest.mark.filterwarnings("ignore:neo-hookean. kappa:UserWarning")  # kappa << mu, meant
def test_an_overflowing_modulus_fails_with_what_was_seen():
    """mu = 1e308: the residual is infinite with no element inverted; the step fails at
    dt_min with 'not finite' in the reason (not 'inverted elements')."""
    pr = _bar(mu=1e308)
    with pytest.raises(StepFailedError) as info:
        run_steps(pr, StepControl(t_end=1.0, dt=1.0, dt_min=0.5))
    reason = info.value.result.reason
    assert "not finite" in reason and "invert" not in reason, reason


# ------------------------------------------------------------------------------ allow-list
@pytest.mark.parametrize("key, value", [
    ("pc_type", "python"), ("pc_python_type", "os.system"), ("ksp_view", "ascii:/tmp/x"),
    ("ksp_view_mat", "binary:/tmp/x"), ("ksp_monitor", True), ("options_file", "/etc/x"),
    ("mat_mumps_icntl_1", 6), ("mat_mumps_icntl_22", 1), ("ksp type", "gmres"),
    ("-ksp_type", "gmres"), ("pc_type", "nonexistent_pc"), ("ksp_rtol", -1.0),
    ("ksp_max_it", 1e12), ("ksp_rtol", math.nan), ("ksp_initial_guess_nonzero", "yes"),
    ("log_view", ""), ("pc_type", "shell"), ("ksp_type", "python"),
])
def test_refused_options_name_the_key(key, value):
    with pytest.raises(PetscOptionError) as info:
        check_petsc_options({key: value})
    assert info.value.key == key and f"petsc_options.{key}" in str(info.value)


def test_allowed_values_are_what_petsc_knows():
    """Every Krylov method and preconditioner the list allows exists in this PETSc, and the
    default options pass."""
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    for t in KSP_TYPES:
        ksp.setType(t)
        assert ksp.getType() == t
    pc = ksp.getPC()
    for t in PC_TYPES:
        pc.setType(t)
        assert pc.getType() == t
    ksp.destroy()
    opts = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
            "mat_mumps_icntl_14": 80, "ksp_rtol": 1e-10, "ksp_max_it": 100.0}
    out = check_petsc_options(opts)
    assert out["ksp_max_it"] == 100 and isinstance(out["ksp_max_it"], int)
    assert "mat_mumps_icntl_14" in ALLOWED_KEYS
    assert not any("view" in k or "monitor" in k or "python" in k for k in ALLOWED_KEYS)


def test_iterative_options_from_the_list_solve():
    """An allowed iterative choice still reaches PETSc and solves (the same answer as LU)."""
    opts = check_petsc_options({"ksp_type": "gmres", "pc_type": "jacobi", "ksp_rtol": 1e-12,
                                "ksp_max_it": 5000})
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 2e-3, 1, 1, 2))
    mat = make_material("neo-hookean", mu=1e3, kappa=5e5)
    res = []
    for o in (None, opts):
        pr = SolidProblem(fm, [MaterialRegion("all", mat)], formulation="displacement",
                          dirichlet=[Dirichlet("zmin", i) for i in range(3)]
                          + [Dirichlet("zmax", 2, lambda t: 1e-4 * t)],
                          newton=NewtonOptions(petsc_options=o) if o else NewtonOptions())
        pr.set_time(1.0)
        assert pr.solve().converged
        res.append(pr.w.x.array.copy())
    np.testing.assert_allclose(res[1], res[0], rtol=1e-6, atol=1e-12)
