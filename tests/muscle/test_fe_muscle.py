"""The active laws inside the 3D solver: closed-form homogeneous uniaxial answers, tangents
against finite differences (cap and the kink of [.]^+ included), the reflex delay, the rate
term, exact restart of the history buffer."""

from __future__ import annotations

import numpy as np
import pytest
from fd_tangent import tangent_fd_error

from lambdamuscle import analytic
from lambdamuscle.experiments.material_test import run_material_test
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.fe_muscle import Muscle, MuscleError
from lambdamuscle.muscle.params import DFMParams, HillParams
from lambdamuscle.solvers.stepping import StepControl, run_steps

PASSIVE = dict(mu=100.0, kappa=1e8)
STRETCHES = [0.7, 0.85, 0.95, 1.05, 1.2, 1.45]


def _dfm_closed(cap, sigma_max=1e4, k=5.0, lam_star=0.9):
    def s(lam):
        raw = laws.dfm_raw_stress(laws.dfm_activation(lam, lam_star), 1.0, k)
        if cap == "none":
            return sigma_max * raw
        mvc = laws.mvc_stress(lam, 1.0)
        if cap == "hard":
            return sigma_max * np.minimum(raw, mvc)
        return sigma_max * laws.smooth_cap(raw, mvc, 16.0, 1e-6)
    return s


@pytest.mark.parametrize("cap", ["none", "hill", "hard"])
def test_dfm_uniaxial_closed_form(cap):
    law = DFMParams(sigma_max=1e4, lambda_star=0.9, k=5.0, cap=cap)
    rows = run_material_test(make_material("neo-hookean", **PASSIVE), "uniaxial", STRETCHES,
                             active=law)
    ref = analytic.uniaxial("neo-hookean", PASSIVE, np.array(STRETCHES),
                            extra_fibre_stress=_dfm_closed(cap))
    np.testing.assert_allclose([r.P[0, 0] for r in rows], ref.P11, rtol=1e-6)
    np.testing.assert_allclose([r.sigma[0, 0] for r in rows], ref.sigma11, rtol=1e-6)


def test_dfm_cap_never_exceeds_mvc():
    law = DFMParams(sigma_max=1e4, lambda_star=0.6, k=8.0, cap="hill")
    rows = run_material_test(make_material("neo-hookean", **PASSIVE), "uniaxial", STRETCHES,
                             active=law)
    passive = analytic.uniaxial("neo-hookean", PASSIVE, np.array(STRETCHES)).P11
    active = np.array([r.P[0, 0] for r in rows]) - passive
    mvc = laws.mvc_stress(np.array([r.F[0, 0] for r in rows]), 1e4)
    assert np.all(active <= mvc * (1 + 1e-3) + 1e-9)


@pytest.mark.parametrize("fl", ["blemker", "gaussian"])
def test_hill_uniaxial_closed_form(fl):
    law = HillParams(sigma_max=1e4, activation=0.6, force_length=fl)
    rows = run_material_test(make_material("neo-hookean", **PASSIVE), "uniaxial", STRETCHES,
                             active=law)
    ref = analytic.uniaxial(
        "neo-hookean", PASSIVE, np.array(STRETCHES),
        extra_fibre_stress=lambda lam: laws.hill_stress(lam, 0.6, 1e4, force_length_kind=fl))
    np.testing.assert_allclose([r.P[0, 0] for r in rows], ref.P11, rtol=1e-6)


def _cube(law, dynamic=False, n=1, stretch=lambda t: 1.0):
    md = box_mesh(1e-3, 1e-3, 1e-3, n, n, n)
    fm = create_fe_mesh(md)
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
           Dirichlet("xmax", 0, lambda t: (stretch(t) - 1.0) * 1e-3)]
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **PASSIVE))],
                      fibres=(1.0, 0.0, 0.0), dirichlet=bcs)
    muscle = pr.add_muscle(Muscle("m", "all", law), dynamic=dynamic)
    return pr, muscle


@pytest.mark.parametrize("stretch", [0.88, 0.92, 1.05, 1.3, 1.5])
@pytest.mark.parametrize("cap", ["none", "hill"])
def test_dfm_tangent_finite_differences(stretch, cap):
    """Below the threshold (0.88), just above the kink of [.]^+ (0.92), in the cap's
    crossover and above it."""
    law = DFMParams(sigma_max=1e4, lambda_star=0.9, k=5.0, cap=cap)
    pr, _ = _cube(law, n=2)
    pr.set_time(0.0)
    # homogeneous stretch with a small non-homogeneous perturbation
    pr.interpolate_displacement(lambda x: np.vstack([(stretch - 1.0) * x[0] + 0.02 * x[1],
                                                     -0.5 * (stretch - 1.0) * x[1] + 0.01 * x[2],
                                                     -0.5 * (stretch - 1.0) * x[2]]))
    err = tangent_fd_error(pr)
    assert err < 1e-6, err


def test_dynamic_dfm_tangent_with_rate_and_tau():
    law = DFMParams(sigma_max=1e4, lambda_star=0.9, k=5.0, reflex_damping=0.02, tau=0.01, delay=0.0)
    pr, m = _cube(law, dynamic=True, n=2, stretch=lambda t: 1.0 + 2.0 * t)
    steps = StepControl(t_end=0.05, dt=0.01, dt_max=0.01)
    run_steps(pr, steps)
    pr.set_time(0.06)
    assert tangent_fd_error(pr) < 1e-6


def test_delay_step_in_lambda_star_acts_d_later():
    """A step of lambda* at t0 produces force exactly d later (command and reflex delayed)."""
    d, t0, dt = 0.02, 0.05, 0.005
    law = DFMParams(sigma_max=1e4, k=5.0, delay=d, lambda_star=[(0.0, 1.5), (t0, 1.5),
                                                                 (t0 + 1e-9, 0.9)])
    pr, m = _cube(law, dynamic=True, stretch=lambda t: 1.1)
    forces = []
    run_steps(pr, StepControl(t_end=0.1, dt=dt, dt_max=dt),
              on_step=lambda rec: forces.append((rec.time, pr.reaction_force("xmax")[0])))
    t = np.array([f[0] for f in forces])
    f = np.array([f[1] for f in forces])
    passive = f[0]
    active = f - passive
    assert np.all(np.abs(active[t < t0 + d - 1e-9]) < 1e-9 * np.abs(active).max())
    assert np.all(active[t >= t0 + d + dt - 1e-9] > 0.1 * np.abs(active).max())
    s = laws.dfm_raw_stress(laws.dfm_activation(1.1, 0.9), 1e4, 5.0)
    s = 1e4 * laws.smooth_cap(s / 1e4, laws.mvc_stress(1.1, 1.0), 16.0, 1e-6)
    # nominal force = s * reference area (1 mm^2) once active
    assert active[-1] == pytest.approx(s * 1e-6, rel=1e-3)


def test_rate_term_against_stretch_ramp():
    """lam(t) = 1 + r t prescribed: A = lam(t - d) - lambda* + mu r."""
    r, mu, d, lam_star, dt = 1.0, 0.05, 0.01, 0.95, 0.0025
    law = DFMParams(sigma_max=1e4, k=3.0, reflex_damping=mu, delay=d, lambda_star=lam_star,
                    cap="none")
    pr, m = _cube(law, dynamic=True, stretch=lambda t: 1.0 + r * t)
    run_steps(pr, StepControl(t_end=0.05, dt=dt, dt_max=dt))
    t = 0.05
    lam_d = 1.0 + r * (t - d)
    # the FE fibre stretch is lam_bar = J^(-1/3) lam; J - 1 ~ 1e-5 here
    lam_bar = m.current_stretch().mean()
    lam_bar_d = lam_d * lam_bar / (1.0 + r * t)
    expected = laws.dfm_raw_stress(laws.dfm_activation(lam_bar_d, lam_star, r * lam_bar_d
                                                       / lam_d, mu), 1e4, 3.0)
    got = m.current_stress().mean()
    assert got == pytest.approx(expected, rel=2e-3)


def test_delay_shorter_than_the_step():
    """dt > d: t - d falls inside the step, and lam(t - d) interpolates between the committed
    stretch lam_n and lam (exact for a ramp), not the stored history."""
    r, d, lam_star, dt = 1.0, 0.004, 0.95, 0.01
    law = DFMParams(sigma_max=1e4, k=3.0, delay=d, lambda_star=lam_star, cap="none")
    pr, m = _cube(law, dynamic=True, stretch=lambda t: 1.0 + r * t)
    run_steps(pr, StepControl(t_end=0.05, dt=dt, dt_max=dt, grow=1.0))
    t = 0.05
    lam_bar = m.current_stretch().mean()
    lam_bar_d = (1.0 + r * (t - d)) * lam_bar / (1.0 + r * t)
    expected = laws.dfm_raw_stress(laws.dfm_activation(lam_bar_d, lam_star), 1e4, 3.0)
    assert m.current_stress().mean() == pytest.approx(expected, rel=2e-3)


def test_history_restart_is_exact():
    law = DFMParams(sigma_max=1e4, k=5.0, reflex_damping=0.02, delay=0.012, lambda_star=0.95)
    pr, m = _cube(law, dynamic=True, n=2, stretch=lambda t: 1.0 + np.sin(20 * t) * 0.1)
    control = StepControl(t_end=0.05, dt=0.005, dt_max=0.005)
    run_steps(pr, control)
    saved = pr.save_state()
    t_saved = pr.time
    later = StepControl(t_start=t_saved, t_end=0.1, dt=0.005, dt_max=0.005)
    run_steps(pr, later)
    first = pr.w.x.array.copy()
    pr.restore_state(saved)
    pr.set_time(t_saved)
    run_steps(pr, later)
    np.testing.assert_array_equal(pr.w.x.array, first)


def test_muscle_on_unknown_region():
    md = box_mesh(1e-3, 1e-3, 1e-3, 1, 1, 1)
    fm = create_fe_mesh(md)
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **PASSIVE))],
                      fibres=(1, 0, 0))
    with pytest.raises(MuscleError, match="unknown cell set 'ring'"):
        pr.add_muscle(Muscle("oops", "ring", DFMParams(sigma_max=1e4, k=5.0)))
