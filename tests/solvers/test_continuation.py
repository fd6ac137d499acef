"""Pseudo-transient continuation (solvers/continuation.py): the same equilibrium as Newton to
round-off, Newton's quadratic convergence at the end (the shift switched off), a step that
Newton cannot take at once solved in one go, the fallback of ContinuedProblem, bad options."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.continuation import (
    ContinuedProblem,
    PseudoTransientOptions,
    pseudo_transient_solve,
)
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stability import smallest_eigenpairs
from lambdamuscle.solvers.stepping import StepControl, StepFailedError, run_steps


def _block(shear=3e-3, pull=-1.5e-3, max_iterations=6):
    """1 x 1 x 3 mm neo-Hookean block clamped at z = 0, the top sheared 3 mm and pushed down
    1.5 mm: too much for 6 Newton iterations in one step (test_newton's hard step)."""
    md = box_mesh(1e-3, 1e-3, 3e-3, 2, 2, 4)
    mat = make_material("neo-hookean", mu=1e4, kappa=1e7)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: shear * t), Dirichlet("zmax", 1, 0.0),
        Dirichlet("zmax", 2, lambda t: pull * t)]
    return SolidProblem(create_fe_mesh(md), [MaterialRegion("all", mat)], dirichlet=bcs,
                        newton=NewtonOptions(rtol=1e-11, atol=1e-16,
                                             max_iterations=max_iterations))


def _u(pr):
    return pr.w.x.array[np.asarray(pr.W.sub(0).collapse()[1]).ravel()]


def test_same_equilibrium_as_newton_and_quadratic_at_the_end():
    ref = _block(shear=1e-3, pull=0.3e-3, max_iterations=20)
    ref.set_time(1.0)
    assert ref.solve().converged
    pr = _block(shear=1e-3, pull=0.3e-3)
    pr.build()
    pr.set_time(1.0)
    res = pseudo_transient_solve(pr.solver, PseudoTransientOptions(mu0=1.0))
    assert res.converged, res.reason
    u, u_ref = _u(pr), _u(ref)
    assert np.max(np.abs(u - u_ref)) < 1e-9 * np.max(np.abs(u_ref))
    # the residual test is the unshifted one: the target met with the solver's own rtol
    assert res.residual_norms[-1] <= 1e-11 * res.residual_norms[0]
    # the shift falls (mu0 = 1 at first), then is dropped: Newton's quadratic convergence
    assert res.alphas[0] == 1.0 and res.alphas[-1] == 0.0
    r = res.residual_norms[-4:]
    assert r[-1] < 1e-3 * r[-2] or r[-2] < 1e-3 * r[-3], res.residual_norms
    # the update and energy norms of every accepted iteration, in metres and joules
    assert len(res.update_norms) == len(res.energy_norms) == res.iterations
    assert res.update_norms[-1] < 1e-6 * max(res.update_norms)
    assert np.all(np.isfinite(res.energy_norms))


def test_a_step_newton_cannot_take_at_once():
    pr = _block()
    pr.set_time(1.0)
    assert not pr.solve().converged  # plain Newton: 6 iterations are not enough
    pr.restore_state((np.zeros_like(pr.w.x.array), []))
    pr.w.x.array[pr._j_map] = 1.0
    res = pseudo_transient_solve(pr.solver)
    assert res.converged, res.reason
    assert res.iterations > 6
    # the equilibrium the cut-back stepper reaches with enough iterations
    ref = _block(max_iterations=20)
    run_steps(ref, StepControl(t_end=1.0, dt=0.25, dt_max=0.25))
    assert np.max(np.abs(_u(pr) - _u(ref))) < 1e-8 * np.max(np.abs(_u(ref)))
    assert smallest_eigenpairs(pr.solver, k=1).eigenvalues[0] > 0.0  # a stable equilibrium


def test_continued_problem_falls_back_on_small_steps_only():
    # the first step is below the fallback size: solved by continuation, no cut
    pr = ContinuedProblem(_block(), first_dt=1.0, fallback_below=1.0)
    summary = run_steps(pr, StepControl(t_end=1.0, dt=1.0, dt_max=1.0))
    assert summary.failed_attempts == 0 and len(summary.steps) == 1
    assert len(pr.fallbacks) == 1 and pr.fallbacks[0][0] == pytest.approx(1.0)
    rec = summary.steps[0]
    assert rec.newton is not None and rec.newton.converged
    # above the fallback size, a failed Newton step is cut as without the wrapper
    pr2 = ContinuedProblem(_block(), first_dt=1.0, fallback_below=0.1)
    summary2 = run_steps(pr2, StepControl(t_end=1.0, dt=1.0, dt_max=1.0))
    assert summary2.failed_attempts >= 1 and summary2.steps[0].cuts >= 1


def test_failure_is_reported_not_raised():
    pr = ContinuedProblem(_block(max_iterations=1), first_dt=1.0, fallback_below=0.0)
    with pytest.raises(StepFailedError):
        run_steps(pr, StepControl(t_end=1.0, dt=1.0, dt_min=0.5))
    pr = _block()
    pr.build()
    pr.set_time(1.0)
    res = pseudo_transient_solve(pr.solver, PseudoTransientOptions(max_iterations=2))
    assert not res.converged and "no convergence in 2 iterations" in res.reason


@pytest.mark.parametrize("kw, field", [({"mu0": -1.0}, "mu0"), ({"mu0": 1e9}, "mu0"),
                                       ({"reject_factor": float("nan")}, "reject_factor"),
                                       ({"max_iterations": 0}, "max_iterations")])
def test_bad_options_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"PseudoTransientOptions.{field}"):
        PseudoTransientOptions(**kw)
