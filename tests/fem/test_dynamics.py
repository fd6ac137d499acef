"""Implicit elastodynamics: energy conservation and dissipation of the schemes, the period of
a small-amplitude mode against the eigenvalue of K0 and M, Rayleigh damping rates, exact
state restore on step cut-back, momentum balance of a free body, rest stays rest."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle.fem.boundary import Dirichlet, Traction
from lambdamuscle.fem.dynamics import Dynamics, Scheme, fit_oscillation, modal_analysis
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions, NewtonResult
from lambdamuscle.solvers.stepping import StepControl, run_steps

L, B = 0.04, 0.01  # a 40 x 10 x 10 mm bar
RHO = 1000.0
MU, KAPPA = 1e4, 1e6
SYMMETRY = (("xmin", 0), ("ymin", 1), ("zmin", 2))  # one octant of a free bar: no rigid motion
T1 = 0.02777  # first (axial) period of the 4 x 1 x 1 hexahedral bar, s (from K0, M)


def _bar(formulation="displacement", n=(4, 1, 1), cell_type="hexahedron", dirichlet=SYMMETRY,
         loads=(), dynamics=None):
    fm = create_fe_mesh(box_mesh(L, B, B, *n, cell_type=cell_type))
    mat = make_material("neo-hookean", mu=MU, kappa=KAPPA)
    bcs = [Dirichlet(where, c) for where, c in dirichlet]
    return SolidProblem(fm, [MaterialRegion("all", mat)], formulation=formulation,
                        dirichlet=bcs, loads=list(loads), dynamics=dynamics,
                        newton=NewtonOptions(rtol=1e-10, atol=1e-12))


def _first_mode(formulation="displacement", stiffness="reference", **kw):
    """The modes of the bar, and its first mode scaled to a peak velocity of 1 m/s."""
    modes = modal_analysis(_bar(formulation, dynamics=Dynamics(RHO), **kw).dynamics,
                           stiffness=stiffness)
    phi = modes.vectors[:, 0]
    return modes, phi / np.abs(phi).max()


def _integrate(pr, dyn, dt, t_end, record):
    pr.build()
    out = [record()]
    run_steps(pr, StepControl(t_start=pr.time, t_end=t_end, dt=dt, grow=1.0),
              on_step=lambda r: out.append(record()))
    return out


def test_scheme_parameters_and_spectral_radius():
    nm = Scheme.make("newmark")
    assert (nm.beta, nm.gamma, nm.alpha_m) == (0.25, 0.5, 0.0)
    ga1 = Scheme.make("generalized-alpha", rho_inf=1.0)
    assert (ga1.beta, ga1.gamma, ga1.alpha_m) == (0.25, 0.5, 0.0)
    wdt = np.logspace(-2, 4, 40)
    for rho_inf in (0.0, 0.5, 0.8):
        ga = Scheme.make("generalized-alpha", rho_inf=rho_inf)
        assert ga.spectral_radius(1e6) == pytest.approx(rho_inf, abs=1e-3)
        assert max(ga.spectral_radius(w) for w in wdt) <= 1.0 + 1e-12  # unconditionally stable
    assert all(abs(nm.spectral_radius(w) - 1.0) < 1e-12 for w in wdt)  # no dissipation
    be = Scheme.make("backward-euler")
    assert be.spectral_radius(1e4) < 1e-3
    # second-order phase: the relative frequency error of the principal roots falls by 4
    for s in (nm, Scheme.make("generalized-alpha", rho_inf=0.5)):
        errs = []
        for w in (0.2, 0.1):
            errs.append(abs(np.angle(s.principal_root(w)) / w - 1.0))
        assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)
    with pytest.raises(ValueError):
        Scheme.make("leapfrog")
    with pytest.raises(ValueError):
        Scheme.make("generalized-alpha", rho_inf=1.5)


@pytest.mark.parametrize("formulation", ["displacement", "mixed"])
def test_body_at_rest_stays_at_rest(formulation):
    pr = _bar(formulation, dynamics=Dynamics(RHO, "generalized-alpha", rho_inf=0.5,
                                             rayleigh_alpha=19.0, rayleigh_beta=0.055))
    dyn = pr.dynamics
    run_steps(pr, StepControl(t_end=5e-3, dt=1e-3))
    # u = 0 to 1e-14 m, v to 1e-14 m/s, a to round-off of the consistent a_0 solve
    assert np.abs(dyn.displacement_array()).max() <= 1e-14
    assert np.abs(dyn.u_n.x.array).max() <= 1e-14
    assert np.abs(dyn.v_n.x.array).max() <= 1e-14
    assert np.abs(dyn.a_n.x.array).max() <= 1e-14 * MU / (RHO * L)
    assert dyn.t_n == pytest.approx(5e-3)


@pytest.mark.parametrize("formulation", ["displacement", "mixed"])
def test_newmark_conserves_energy_to_second_order(formulation):
    """Large-amplitude (~5 % strain) free vibration of the neo-Hookean bar in its first
    mode over three periods: the energy error is small and falls by ~4 when dt halves."""
    _, phi = _first_mode(formulation)
    drift = []
    for dt in (T1 / 28, T1 / 56):
        pr = _bar(formulation, dynamics=Dynamics(RHO, "newmark", v0=0.3 * phi))
        dyn = pr.dynamics
        rec = _integrate(pr, dyn, dt, 3 * T1,
                         lambda dyn=dyn: (dyn.total_energy(), np.abs(dyn.u_n.x.array).max()))
        E = np.array([e for e, _ in rec])
        drift.append(np.abs(E - E[0]).max() / E[0])
        stretch = max(u for _, u in rec) / L
    assert drift[0] < 1e-3, drift
    assert 3.5 < drift[0] / drift[1] < 4.5, drift
    assert stretch > 0.02  # the run is in the nonlinear range indeed


def test_backward_euler_dissipates_energy_monotonically():
    _, phi = _first_mode()
    pr = _bar(dynamics=Dynamics(RHO, "backward-euler", v0=0.3 * phi))
    dyn = pr.dynamics
    E = np.array(_integrate(pr, dyn, T1 / 28, 2 * T1, dyn.total_energy))
    assert np.all(np.diff(E) < 0.0)
    assert E[-1] < 0.5 * E[0]  # first order: strongly damped at 28 steps per period


def test_generalized_alpha_damps_high_modes_and_keeps_the_low_one():
    """Small vibration in the first and the highest mode: Newmark keeps both modal
    energies; generalized-alpha (rho_inf = 0.5) wipes out the unresolved high mode while the
    low one decays at the scheme's tiny rate (principal root of the amplification matrix)."""
    modes, _ = _first_mode()
    k_hi = len(modes.omega) - 1
    dt = T1 / 40
    assert modes.omega[k_hi] * dt > 5.0  # unresolved by the time step

    def modal(dyn, k):
        q = modes.coordinates(dyn.u_n.x.array)[k]
        qd = modes.coordinates(dyn.v_n.x.array)[k]
        return q, 0.5 * (qd**2 + (modes.omega[k] * q) ** 2)

    ratios, q_low = {}, []
    for scheme in ("newmark", "generalized-alpha"):
        v0 = 1e-3 * (modes.vectors[:, 0] + modes.vectors[:, k_hi])  # small: linear regime
        pr = _bar(dynamics=Dynamics(RHO, scheme, rho_inf=0.5, v0=v0))
        dyn = pr.dynamics
        e0 = [modal(dyn, 0)[1], modal(dyn, k_hi)[1]]
        q_low = _integrate(pr, dyn, dt, 2 * T1, lambda dyn=dyn: modal(dyn, 0)[0])
        ratios[scheme] = [modal(dyn, 0)[1] / e0[0], modal(dyn, k_hi)[1] / e0[1]]
    assert ratios["newmark"] == pytest.approx([1.0, 1.0], abs=1e-3)
    assert ratios["generalized-alpha"][1] < 1e-6, ratios
    # the low mode of the generalized-alpha run: frequency and decay of the scheme
    freq, decay = fit_oscillation(q_low, dt, skip=20)
    root = Scheme.make("generalized-alpha", rho_inf=0.5).principal_root(modes.omega[0] * dt)
    assert freq == pytest.approx(np.angle(root) / dt, rel=1e-3)
    assert decay == pytest.approx(-math.log(abs(root)) / dt, rel=0.02)
    assert math.exp(-decay * 2 * T1) > 0.99  # the low mode keeps > 99 % of its amplitude


def test_reference_stiffness_is_the_tangent_at_rest():
    """K0 (the damping stiffness) is the linearisation of the displacement formulation at
    the reference state; the mixed (Q1/P0) tangent is softer in the near-incompressible
    axial mode."""
    ref, _ = _first_mode()
    tan, _ = _first_mode(stiffness="tangent")
    np.testing.assert_allclose(tan.omega, ref.omega, rtol=1e-9)
    mixed, _ = _first_mode("mixed", stiffness="tangent")
    assert mixed.omega[0] < 0.99 * ref.omega[0]
    # the slender-bar closed form 4 L / sqrt(E / rho) is ~5 % away on this coarse mesh
    E = 9 * KAPPA * MU / (3 * KAPPA + MU)
    assert 2 * math.pi / mixed.omega[0] == pytest.approx(4 * L / math.sqrt(E / RHO), rel=0.1)


@pytest.mark.parametrize("scheme, formulation", [("newmark", "displacement"),
                                                 ("generalized-alpha", "displacement"),
                                                 ("newmark", "mixed")])
def test_period_of_a_small_mode_matches_the_eigenvalue(scheme, formulation):
    """The first mode of K phi = w^2 M phi (K the tangent at rest) at small amplitude: the
    measured frequency is the scheme's discrete frequency of w dt (amplification matrix),
    and the period error against 2 pi / w is second order."""
    modes, phi = _first_mode(formulation, stiffness="tangent")
    w = modes.omega[0]
    if formulation == "displacement":
        assert 2 * math.pi / w == pytest.approx(T1, rel=1e-3)
    errors = []
    for steps in (20, 40):
        dt = 2 * math.pi / w / steps
        pr = _bar(formulation, dynamics=Dynamics(RHO, scheme, rho_inf=0.5, v0=1e-4 * phi))
        dyn = pr.dynamics
        q = _integrate(pr, dyn, dt, 3 * 2 * math.pi / w,
                       lambda dyn=dyn: modes.coordinates(dyn.u_n.x.array)[0])
        freq, _ = fit_oscillation(q, dt, skip=5)
        freq_scheme = np.angle(Scheme.make(scheme, rho_inf=0.5).principal_root(w * dt)) / dt
        assert freq == pytest.approx(freq_scheme, rel=1e-4)
        errors.append(w / freq - 1.0)  # relative period error
    if scheme == "newmark":  # (w dt)^2 / 12
        assert errors[0] == pytest.approx((2 * math.pi / 20) ** 2 / 12, rel=0.05)
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)


@pytest.mark.parametrize("alpha, beta", [(10.0, 0.0), (0.0, 2e-4)])
def test_rayleigh_damping_decay_rate(alpha, beta):
    """A single small mode decays as exp(-(alpha + beta w^2) t / 2)."""
    modes, phi = _first_mode()
    w = modes.omega[0]
    dt = T1 / 40
    pr = _bar(dynamics=Dynamics(RHO, "newmark", rayleigh_alpha=alpha, rayleigh_beta=beta,
                                v0=1e-4 * phi))
    dyn = pr.dynamics
    q = _integrate(pr, dyn, dt, 3 * T1, lambda: modes.coordinates(dyn.u_n.x.array)[0])
    _, decay = fit_oscillation(q, dt)
    rate = 0.5 * (alpha + beta * w**2)
    assert decay == pytest.approx(rate, rel=0.03)
    # the amplitude itself: modal energy after three periods against exp(-2 rate t)
    qd = modes.coordinates(dyn.v_n.x.array)[0]
    e = 0.5 * (qd**2 + (w * q[-1]) ** 2)
    e0 = 0.5 * (modes.coordinates(np.asarray(1e-4 * phi))[0]) ** 2
    assert math.sqrt(e / e0) == pytest.approx(math.exp(-rate * dyn.t_n), rel=0.03)


def test_cutback_restores_state_exactly():
    _, phi = _first_mode()
    pr = _bar("mixed", dynamics=Dynamics(RHO, "generalized-alpha", v0=0.3 * phi))
    dyn = pr.dynamics
    run_steps(pr, StepControl(t_end=3e-3, dt=1e-3, grow=1.0))
    saved = pr.save_state()
    before = [f.x.array.copy() for f in (dyn.u_n, dyn.v_n, dyn.a_n)] + [dyn.t_n]
    pr.set_time(4e-3)
    assert pr.solve().converged
    pr.commit_step()  # even a committed step is undone by the restore
    assert dyn.t_n == pytest.approx(4e-3)
    pr.restore_state(saved)
    pr.set_time(3e-3)
    after = [f.x.array for f in (dyn.u_n, dyn.v_n, dyn.a_n)] + [dyn.t_n]
    for x, y in zip(before[:3], after[:3], strict=True):
        assert np.array_equal(x, y)
    assert before[3] == after[3]

    # a failed step inside run_steps: the run equals one taken at the cut size throughout
    def run(fail_once):
        pr = _bar("mixed", dynamics=Dynamics(RHO, "newmark", v0=0.3 * phi))
        dyn = pr.dynamics
        if fail_once:
            solve = pr.solve
            state = {"failed": False}

            def flaky():
                res = solve()  # pollutes the solution ...
                if not state["failed"]:
                    state["failed"] = True  # ... and reports a failure
                    return NewtonResult(False, 1, [1.0], [1.0], "injected", {})
                return res

            pr.solve = flaky
        s = run_steps(pr, StepControl(t_end=4e-3, dt=2e-3 if fail_once else 1e-3, grow=1.0))
        return s, np.concatenate([dyn.u_n.x.array, dyn.v_n.x.array, dyn.a_n.x.array])

    s_cut, x_cut = run(True)
    s_ref, x_ref = run(False)
    assert s_cut.failed_attempts == 1
    assert [r.dt for r in s_cut.steps] == pytest.approx([r.dt for r in s_ref.steps])
    np.testing.assert_allclose(x_cut, x_ref, rtol=1e-12, atol=1e-14 * np.abs(x_ref).max())


def _oscillating_bar(predictor, phi, scheme="newmark", tangent="broyden"):
    pr = _bar("mixed", dynamics=Dynamics(RHO, scheme, v0=2.0 * phi, predictor=predictor))
    pr.newton_options = NewtonOptions(rtol=1e-10, atol=1e-12, tangent=tangent)
    dyn = pr.dynamics
    summary = run_steps(pr, StepControl(t_end=8e-3, dt=1e-3, grow=1.0))
    return summary, np.concatenate([dyn.u_n.x.array, dyn.v_n.x.array])


@pytest.mark.parametrize("scheme", ["newmark", "backward-euler"])
def test_velocity_predictor_saves_iterations_and_keeps_the_answer(scheme):
    """u_n + dt v_n as Newton's start: fewer iterations with the face's kept tangent and
    Broyden updates (linear convergence), the same states to the tolerance, which stays
    relative to |R| at u_n. (Measured here: 65 against 77 iterations with Newmark, 74 against
    78 with backward Euler; full Newton takes 3 a step either way.)"""
    _, phi = _first_mode()
    s_pred, x_pred = _oscillating_bar("velocity", phi, scheme)
    s_none, x_none = _oscillating_bar("none", phi, scheme)
    assert s_pred.newton_iterations < s_none.newton_iterations, (
        s_pred.newton_iterations, s_none.newton_iterations)
    np.testing.assert_allclose(x_pred, x_none, rtol=0, atol=1e-7 * np.abs(x_none).max())


def test_predictor_whose_guess_is_not_finite_is_dropped():
    _, phi = _first_mode()
    _, x_ref = _oscillating_bar("none", phi, tangent="full")
    pr = _bar("mixed", dynamics=Dynamics(RHO, "newmark", v0=2.0 * phi))  # full Newton
    dyn = pr.dynamics
    pr.set_predictor(lambda: (dyn.dofs, np.full(len(dyn.dofs), np.nan)))
    summary = run_steps(pr, StepControl(t_end=8e-3, dt=1e-3, grow=1.0))
    assert summary.failed_attempts == 0
    x = np.concatenate([dyn.u_n.x.array, dyn.v_n.x.array])
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())


def test_free_body_momentum_with_consistent_initial_acceleration():
    """An unconstrained bar pulled by a dead traction: the momentum int rho v dX grows as
    F t exactly (Newmark conserves momentum; the consistent a_0 carries the load at t_0)."""
    t0 = 100.0  # Pa on the xmax face
    pr = _bar(dirichlet=(), loads=[Traction("xmax", (t0, 0.0, 0.0))],
              dynamics=Dynamics(RHO, "newmark"))
    dyn = pr.dynamics
    F = t0 * B * B
    mass = RHO * L * B * B
    pr.build()
    modes_mass = dyn.assemble_matrix("mass", bcs=False)

    def momentum():
        Mv = modes_mass.createVecLeft()
        modes_mass.mult(dyn.v_n.x.petsc_vec, Mv)
        return Mv.array.reshape(-1, 3).sum(axis=0)

    ma0 = modes_mass.createVecLeft()
    modes_mass.mult(dyn.a_n.x.petsc_vec, ma0)
    np.testing.assert_allclose(ma0.array.reshape(-1, 3).sum(axis=0), [F, 0, 0], atol=1e-12 * F)
    P = _integrate(pr, dyn, 1e-3, 5e-3, momentum)
    t = np.arange(len(P)) * 1e-3
    np.testing.assert_allclose(np.array(P)[:, 0], F * t, atol=1e-10 * F * t[-1])
    np.testing.assert_allclose(np.array(P)[:, 1:], 0.0, atol=1e-10 * F * t[-1])
    # the centre of mass: x_c = F t^2 / (2 m)
    Mu = modes_mass.createVecLeft()
    modes_mass.mult(dyn.u_n.x.petsc_vec, Mu)
    assert Mu.array.reshape(-1, 3).sum(axis=0)[0] / mass == pytest.approx(
        F * t[-1] ** 2 / (2 * mass), rel=1e-9)


@pytest.mark.parametrize("formulation", ["displacement", "mixed"])
def test_release_from_preload_conserves_energy(formulation):
    """Quasi-static pre-stretch (inertia off), then the load is removed and the body is
    released: the total energy stays the pre-stretch strain energy."""
    load = Traction("xmax", (500.0, 0.0, 0.0))
    pr = _bar(formulation, loads=[load],
              dynamics=Dynamics(RHO, "newmark", initial_acceleration="zero"))
    dyn = pr.dynamics
    dyn.active = False
    run_steps(pr, StepControl(t_end=1.0, dt=0.5))
    assert np.abs(dyn.v_n.x.array).max() == 0.0
    assert dyn.u_n.x.array.max() > 0.01 * L
    load.scale = 0.0
    pr.set_time(pr.time)
    dyn.active = True
    dyn.initialize(acceleration="consistent")
    E0 = dyn.total_energy()
    assert dyn.kinetic_energy() == 0.0
    # U(J(u)) instead of the Hu-Washizu U(Jt) + p (J - Jt): the same for the displacement
    # formulation, close for the mixed one
    assert dyn.strain_energy("J") == pytest.approx(E0, rel=0.0 if formulation ==
                                                   "displacement" else 0.05)
    rec = np.array(_integrate(pr, dyn, T1 / 56, 1.0 + 2 * T1,
                              lambda: (dyn.total_energy(), dyn.kinetic_energy())))
    assert np.abs(rec[:, 0] - E0).max() / E0 < 1e-3
    assert rec[:, 1].max() > 0.5 * E0  # it does vibrate


def test_attach_checks():
    with pytest.raises(ValueError):
        _bar(dynamics=Dynamics(-1.0))
    with pytest.raises(ValueError):
        _bar(dynamics=Dynamics({"nowhere": 1000.0}))
    with pytest.raises(ValueError):
        Dynamics(RHO, rayleigh_alpha=-1.0)
    with pytest.raises(ValueError,
                       match="predictor = 'linear': allowed velocity, acceleration, none"):
        Dynamics(RHO, predictor="linear")
    with pytest.raises(TypeError, match="pass the dynamics to the problem"):
        Dynamics(_bar(), RHO)
    pr = _bar()
    pr.set_time(0.0)
    pr.solve()
    with pytest.raises(RuntimeError):
        Dynamics(RHO).bind(pr)
    dyn = Dynamics(RHO)
    _bar(dynamics=dyn)
    with pytest.raises(RuntimeError, match="already belongs"):
        _bar(dynamics=dyn)


@pytest.mark.slow
@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra", "tetra10"])
def test_energy_conservation_on_every_element(cell_type):
    """Mixed formulation on each element: Newmark's energy error at 40 and 80 steps per
    period of the first mode (large amplitude) is small and second order."""
    modes, phi = _first_mode("mixed", n=(4, 2, 2), cell_type=cell_type)
    T = 2 * math.pi / modes.omega[0]
    drift = []
    for steps in (40, 80):
        pr = _bar("mixed", n=(4, 2, 2), cell_type=cell_type,
                  dynamics=Dynamics(RHO, "newmark", v0=0.3 * phi))
        dyn = pr.dynamics
        E = np.array(_integrate(pr, dyn, T / steps, 2 * T, dyn.total_energy))
        drift.append(np.abs(E - E[0]).max() / E[0])
    assert drift[0] < 1e-3, drift
    assert 3.0 < drift[0] / drift[1] < 5.0, drift


_MPI_SCRIPT = """
import json, sys
import numpy as np
from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet, Traction
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.stepping import StepControl, run_steps
L, B = 0.04, 0.01
from lambdamuscle.solvers.newton import NewtonOptions
out = {}
for form, tangent in [(f, t) for f in ("displacement", "mixed") for t in ("full", "broyden")]:
    fm = create_fe_mesh(box_mesh(L, B, B, 8, 2, 2))
    mat = make_material("neo-hookean", mu=1e4, kappa=1e6)
    pr = SolidProblem(fm, [MaterialRegion("all", mat)], formulation=form,
                      dirichlet=[Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2)],
                      loads=[Traction("xmax", (200.0, 0.0, 0.0))],
                      newton=NewtonOptions(rtol=1e-10, tangent=tangent),
                      dynamics=Dynamics(1000.0, "generalized-alpha", rayleigh_alpha=5.0,
                                        rayleigh_beta=1e-4,
                                        v0=lambda x: np.vstack([
                                            0.3 * np.sin(np.pi * x[0] / (2 * L)), 0 * x[1],
                                            0.1 * x[2] / B])))
    dyn = pr.dynamics
    E = []
    run_steps(pr, StepControl(t_end=0.006, dt=1e-3),
              on_step=lambda r: E.append([dyn.kinetic_energy(), dyn.strain_energy()]))
    out[form + "-" + tangent] = E
if MPI.COMM_WORLD.rank == 0:
    json.dump(out, open(sys.argv[1], "w"))
"""


@pytest.mark.mpi
def test_two_ranks_match_one(tmp_path):
    """Consistent a_0 (with a load), damping and the commit updates on a distributed mesh."""
    mpiexec = Path(sys.executable).parent / "mpiexec"
    mpiexec = str(mpiexec) if mpiexec.exists() else shutil.which("mpiexec")
    if mpiexec is None:
        pytest.skip("no mpiexec found beside the Python interpreter or on PATH")
    script = tmp_path / "dyn_mpi.py"
    script.write_text(_MPI_SCRIPT)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    res = {}
    for n in (1, 2):
        out = tmp_path / f"out{n}.json"
        proc = subprocess.run([mpiexec, "-n", str(n), sys.executable, str(script), str(out)],
                              capture_output=True, text=True, timeout=240, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        res[n] = json.loads(out.read_text())
    assert len(res[1]) == 4
    for key in res[1]:  # displacement / mixed, full Newton / kept tangent with Broyden
        np.testing.assert_allclose(res[2][key], res[1][key], rtol=1e-9)


def test_kept_tangents_follow_the_full_newton_trajectory():
    """A large-amplitude vibration (mixed hexahedra, Newmark): the lagged and Broyden tangent
    policies give the same trajectory as full Newton with far fewer factorisations, and
    Broyden's secant updates need no more iterations than the plain kept tangent (measured:
    full 119 iterations / 119 factorisations, lagged 222 / 1, Broyden 217 / 1)."""
    modes, phi = _first_mode("mixed", n=(4, 2, 2))
    T = 2 * math.pi / modes.omega[0]
    runs = {}
    for tangent in ("full", "lagged", "broyden"):
        pr = _bar("mixed", n=(4, 2, 2), dynamics=Dynamics(RHO, "newmark", v0=0.3 * phi))
        pr.newton_options = NewtonOptions(rtol=1e-10, atol=1e-14, tangent=tangent)
        dyn = pr.dynamics
        counts = {"it": 0, "fact": 0}
        orig = pr.solve

        def solve(orig=orig, counts=counts):
            res = orig()
            counts["it"] += res.iterations
            counts["fact"] += res.factorisations
            return res

        pr.solve = solve
        u = np.array(_integrate(pr, dyn, T / 40, T, dyn.displacement_array))
        runs[tangent] = (u, counts)
    u_full, c_full = runs["full"]
    scale = np.abs(u_full).max()
    for tangent in ("lagged", "broyden"):
        u, c = runs[tangent]
        np.testing.assert_allclose(u, u_full, rtol=0, atol=1e-7 * scale)
        assert c["fact"] < 0.5 * c_full["fact"], (tangent, c, c_full)
    assert c_full["fact"] == c_full["it"]
    assert runs["broyden"][1]["it"] <= runs["lagged"][1]["it"], runs
