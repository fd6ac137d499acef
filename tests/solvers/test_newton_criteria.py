"""Newton's convergence tests with a physical meaning (displacement increment and energy,
FEBio's), the opt-in linearised step with its error control, and the acceleration
predictor of the dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps


def _block(newton):
    """A 1 x 1 x 3 mm neo-Hookean block clamped at z = 0, its top sheared and pulled."""
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 3e-3, 2, 2, 4))
    mat = make_material("neo-hookean", mu=1e4, kappa=1e7)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 1e-3 * t), Dirichlet("zmax", 1, 0.0),
        Dirichlet("zmax", 2, lambda t: 0.6e-3 * t)]
    return SolidProblem(fm, [MaterialRegion("all", mat)], dirichlet=bcs, newton=newton)


def _solve_block(newton):
    pr = _block(newton)
    pr.set_time(0.5)
    res = pr.solve()
    assert res.converged, res.reason
    return pr, res


def test_increment_tests_stop_where_the_update_and_its_work_are_small():
    """convergence = "increment": the converged state meets ||du|| <= dtol ||u - u_n|| and
    |du . R| <= etol |du_1 . R_0| at its last update, takes fewer iterations than a tight
    residual test, and lies within a small multiple of dtol of the tight answer (Newton's
    error after an update is far below the update itself)."""
    tight, res_t = _solve_block(NewtonOptions(rtol=1e-13, atol=1e-20))
    loose, res_l = _solve_block(NewtonOptions(convergence="increment", dtol=1e-3,
                                              etol=1e-2, atol=1e-20))
    assert res_l.iterations < res_t.iterations
    u_t, u_l = tight.w.x.array[tight.solver._fields[0]], loose.w.x.array[
        loose.solver._fields[0]]
    err = np.linalg.norm(u_l - u_t) / np.linalg.norm(u_t)
    assert err < 1e-3, err
    # tightening the tolerances tightens the answer
    tighter, _ = _solve_block(NewtonOptions(convergence="increment", dtol=1e-8, etol=1e-12,
                                            atol=1e-20))
    err2 = np.linalg.norm(tighter.w.x.array[tighter.solver._fields[0]] - u_t) \
        / np.linalg.norm(u_t)
    assert err2 < 1e-2 * err or err2 < 1e-10, (err, err2)


def test_increment_test_reports_its_figures_when_it_fails():
    pr = _block(NewtonOptions(convergence="increment", dtol=1e-14, etol=1e-30, atol=0.0,
                              max_iterations=2, stol=0.0))
    pr.set_time(0.5)
    res = pr.solve()
    assert not res.converged
    assert "||du||" in res.reason and "energy" in res.reason


def test_absolute_floors_accept_updates_below_them():
    """dtol_abs / etol_abs: with relative tolerances no solve can meet (dtol 1e-14, etol
    1e-30), the floors alone end the iteration, at the first update whose size and work are
    below them; the update before it was above one of them, and a floor of 0 (the default)
    leaves the relative tests in force."""
    strict = dict(convergence="increment", dtol=1e-14, etol=1e-30, atol=0.0, stol=0.0,
                  max_iterations=12)
    pr = _block(NewtonOptions(**strict, dtol_abs=1e-9, etol_abs=1e-12))
    pr.set_time(0.5)
    res = pr.solve()
    assert res.converged, res.reason
    assert res.update_norms[-1] <= 1e-9 and res.energy_norms[-1] <= 1e-12
    assert res.update_norms[-2] > 1e-9 or res.energy_norms[-2] > 1e-12
    assert res.iterations < 12
    pr0 = _block(NewtonOptions(**{**strict, "max_iterations": 3}))
    pr0.set_time(0.5)
    assert not pr0.solve().converged


def test_floor_options_are_model_file_keys():
    from lambdamuscle.modelfile.schema import NewtonSpec

    n = NewtonSpec(dtol_abs="0.1 um", etol_abs=1e-9)
    assert n.dtol_abs == pytest.approx(1e-7) and n.etol_abs == 1e-9
    with pytest.raises(ValueError, match="dtol_abs"):
        NewtonSpec(dtol_abs=-1.0)
    with pytest.raises(ValueError, match="NewtonOptions.etol_abs"):
        NewtonOptions(etol_abs=float("nan"))


@pytest.mark.parametrize("field,value", [("convergence", "energy"), ("dtol", 0.0),
                                         ("etol", float("nan")), ("linearised_rtol", -1.0),
                                         ("linearised_accept", "sometimes")])
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"NewtonOptions.{field}"):
        NewtonOptions(**{field: value})


L, B, RHO = 0.04, 0.01, 1000.0


def _bar(newton, predictor="velocity", scheme="backward-euler"):
    """A 40 x 10 x 10 mm bar fixed at x = 0, its end pulled along x over time."""
    fm = create_fe_mesh(box_mesh(L, B, B, 4, 1, 1))
    mat = make_material("neo-hookean", mu=1e4, kappa=1e6)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [
        Dirichlet("xmax", 0, lambda t: 2e-3 * np.sin(60.0 * t))]
    return SolidProblem(fm, [MaterialRegion("all", mat)], dirichlet=bcs, newton=newton,
                        dynamics=Dynamics(RHO, scheme, predictor=predictor))


def _run_bar(newton, **kw):
    pr = _bar(newton, **kw)
    summary = run_steps(pr, StepControl(t_end=0.03, dt=1e-3, grow=1.0))
    return pr, summary


def test_linearised_step_is_error_controlled():
    """Steps accepted after one update meet |R_1| <= linearised_rtol |R_0|; the others go on
    to the residual test; the states stay close to full Newton's; with a test no step can
    meet, the run is Newton's exactly."""
    ref, s_ref = _run_bar(NewtonOptions(rtol=1e-12, atol=1e-20))
    u_ref = ref.dynamics.u_n.x.array
    errors = []
    for lin_rtol in (1e-1, 1e-3):
        pr, s = _run_bar(NewtonOptions(rtol=1e-12, atol=1e-20, linearised_step=True,
                                       linearised_rtol=lin_rtol))
        lin = [st.newton for st in s.steps if st.newton.linearised]
        assert lin, "no step was taken as a linearised step"
        for r in lin:
            assert r.iterations == 1
            assert r.residual_norms[1] <= lin_rtol * r.residual_norms[0]
        for st in s.steps:
            if not st.newton.linearised:
                assert st.newton.residual_norms[-1] <= 1e-12 * max(
                    st.newton.residual_norms) or st.newton.residual_norms[-1] <= 1e-20 \
                    or "round-off" in st.newton.reason
        assert s.newton_iterations < s_ref.newton_iterations
        errors.append(np.abs(pr.dynamics.u_n.x.array - u_ref).max() / np.abs(u_ref).max())
    assert max(errors) < 1e-4, errors  # measured: 3.4e-6 and 4.0e-6
    pr, s = _run_bar(NewtonOptions(rtol=1e-12, atol=1e-20, linearised_step=True,
                                   linearised_rtol=1e-30))
    assert not any(st.newton.linearised for st in s.steps)
    np.testing.assert_allclose(pr.dynamics.u_n.x.array, u_ref, rtol=0,
                               atol=1e-9 * np.abs(u_ref).max())


def test_linearised_accept_any_bounds_every_accepted_step():
    """linearised_accept = "any": a step is accepted after the first update k at which
    |R_k| <= linearised_rtol |R_0| (k = 1: a linearised step), else by the convergence test;
    it takes no more iterations than "first" with the same tolerance, and its states stay as
    close to full Newton's."""
    ref, _ = _run_bar(NewtonOptions(rtol=1e-12, atol=1e-20))
    u_ref = ref.dynamics.u_n.x.array
    lin_rtol = 1e-3
    kw = dict(rtol=1e-12, atol=1e-20, linearised_step=True, linearised_rtol=lin_rtol,
              tangent="lagged")
    first, s_first = _run_bar(NewtonOptions(**kw))
    anyk, s_any = _run_bar(NewtonOptions(linearised_accept="any", **kw))
    later = 0
    for st in s_any.steps:
        r = st.newton
        assert r.converged
        norms = r.residual_norms
        if r.linearised:
            assert r.iterations == 1 and norms[1] <= lin_rtol * norms[0]
        elif "linearised_rtol" in r.reason:
            later += 1
            assert r.iterations >= 2 and norms[-1] <= lin_rtol * norms[0]
            # the first update k that met the test ended the step
            assert all(n > lin_rtol * norms[0] for n in norms[1:-1])
        else:
            assert norms[-1] <= 1e-12 * max(norms) or norms[-1] <= 1e-20 \
                or "round-off" in r.reason
    assert later > 0, "no step was accepted after a later update"
    assert s_any.newton_iterations < s_first.newton_iterations
    err = np.abs(anyk.dynamics.u_n.x.array - u_ref).max() / np.abs(u_ref).max()
    assert err < 1e-4, err


def test_linearised_refresh_gives_a_rejected_step_a_fresh_tangent():
    """linearised_refresh: a step whose first update (kept tangent) fails the linearised test
    goes on with a fresh tangent, so every step of more than one update factorised; without
    it some such step goes on with the kept factorisation. The states stay close to full
    Newton's."""
    ref, _ = _run_bar(NewtonOptions(rtol=1e-12, atol=1e-20))
    u_ref = ref.dynamics.u_n.x.array
    kw = dict(rtol=1e-12, atol=1e-20, linearised_step=True, linearised_rtol=1e-2,
              linearised_accept="any", tangent="broyden")
    _, plain = _run_bar(NewtonOptions(**kw))
    assert any(st.newton.iterations >= 2 and st.newton.factorisations == 0
               for st in plain.steps)
    pr, s = _run_bar(NewtonOptions(linearised_refresh=True, **kw))
    several = [st.newton for st in s.steps if st.newton.iterations >= 2]
    assert several and all(r.factorisations >= 1 for r in several)
    err = np.abs(pr.dynamics.u_n.x.array - u_ref).max() / np.abs(u_ref).max()
    assert err < 1e-3, err  # measured 1.2e-4 (linearised_rtol 1e-2)


def test_tangent_age_counts_the_solves_a_kept_factorisation_served():
    """NewtonResult.tangent_age: 0 in a solve that factorised its own tangent, else one
    more than in the solve before (the kept factorisation's age in solves)."""
    _, s = _run_bar(NewtonOptions(rtol=1e-10, atol=1e-20, tangent="lagged"))
    ages = [st.newton.tangent_age for st in s.steps]
    kept = 0
    for prev, st in zip([None, *s.steps[:-1]], s.steps, strict=True):
        r = st.newton
        if r.factorisations > 0:
            assert r.tangent_age == 0
        else:
            kept += 1
            assert prev is not None and r.tangent_age == prev.newton.tangent_age + 1
    assert kept > 0 and max(ages) >= 2, ages
    _, s_full = _run_bar(NewtonOptions(rtol=1e-10, atol=1e-20))
    assert all(st.newton.tangent_age == 0 for st in s_full.steps)


@pytest.mark.parametrize("scheme,c", [("backward-euler", 1.0), ("newmark", 0.5)])
def test_acceleration_predictor_is_the_taylor_guess(scheme, c):
    """predictor = "acceleration": u_n + dt v_n + c dt^2 a_n (c = 1 for backward Euler, 1/2
    for Newmark), and the run converges to the same states as without a predictor."""
    newton = NewtonOptions(rtol=1e-11, atol=1e-20)
    pr, _ = _run_bar(newton, predictor="acceleration", scheme=scheme)
    dyn = pr.dynamics
    dt = 1e-3
    pr.set_time(dyn.t_n + dt)
    dofs, guess = dyn._predict()
    expect = dyn.u_n.x.array + dt * dyn.v_n.x.array + c * dt * dt * dyn.a_n.x.array
    np.testing.assert_allclose(guess, expect, rtol=1e-14, atol=1e-20)
    assert np.abs(dyn.a_n.x.array).max() > 0.0
    none, _ = _run_bar(newton, predictor="none", scheme=scheme)
    pr.set_time(dyn.t_n)
    np.testing.assert_allclose(dyn.u_n.x.array, none.dynamics.u_n.x.array, rtol=0,
                               atol=1e-8 * np.abs(none.dynamics.u_n.x.array).max())


def test_model_file_newton_table_carries_the_linearised_options():
    """analysis.newton.linearised_accept / linearised_refresh reach NewtonOptions; a value
    not allowed is refused naming the field."""
    from pydantic import ValidationError

    from lambdamuscle.modelfile.schema import NewtonSpec

    n = NewtonSpec(linearised_step=True, linearised_accept="any", linearised_refresh=True)
    assert (n.linearised_accept, n.linearised_refresh) == ("any", True)
    assert NewtonSpec().linearised_accept == "first" and not NewtonSpec().linearised_refresh
    with pytest.raises(ValidationError, match="linearised_accept"):
        NewtonSpec(linearised_accept="sometimes")

    class _Model:  # the part of a Model that newton_options reads
        class spec:  # noqa: N801
            class analysis:  # noqa: N801
                newton = n

    from lambdamuscle.modelfile.build import newton_options

    o = newton_options(_Model)
    assert (o.linearised_accept, o.linearised_refresh) == ("any", True)


def test_resumed_solve_keeps_the_steps_increment_references():
    """solve(resume=True) (a re-solve of the same step after a contact augmentation): the
    increment tests stay relative to the step's start u_n and its first work, so a small
    correction of a converged step is accepted after it is small against the step's
    increment; a fresh solve from the same state asks the correction to be converged
    against itself and takes more updates. Both reach the same state to within dtol."""
    opts = dict(convergence="increment", dtol=1e-3, etol=1e-2, atol=1e-20)
    runs = {}
    for resume in (True, False):
        pr, _ = _solve_block(NewtonOptions(**opts))
        solver = pr.solver
        u_n = solver._step_start[0].copy()
        pr.set_time(0.5001)  # a small change of the same step's load
        res = solver.solve(resume=resume)
        assert res.converged, res.reason
        u = pr.w.x.array[solver._fields[0]]
        runs[resume] = (res, u.copy(), u_n)
        if resume:
            np.testing.assert_array_equal(solver._step_start[0], u_n)
    (res_r, u_r, u_n), (res_f, u_f, _) = runs[True], runs[False]
    assert res_r.iterations < res_f.iterations, (res_r.iterations, res_f.iterations)
    step = np.linalg.norm(u_f - u_n)
    assert np.linalg.norm(u_r - u_f) <= 1e-3 * step, (np.linalg.norm(u_r - u_f), step)
