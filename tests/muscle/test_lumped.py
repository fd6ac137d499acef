"""The 1D twins of the active laws (``lambdamuscle.muscle.lumped``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lambdamuscle.muscle import laws
from lambdamuscle.muscle.lumped import (
    DFMState,
    LumpedMuscle,
    PairEquilibriumError,
    feldman_force,
    pair_equilibrium,
    pair_residual,
    pair_stiffness,
    passive_from_law,
    rc_from_thresholds,
    rc_pair,
    simulate_pair,
    state_from_snapshot,
)
from lambdamuscle.muscle.params import DFMParams, HillParams

# a face-muscle-sized pair: L0 = 3 cm, 1 cm^2, c = 112 /m (k = 3.36), sigma_max = 0.1 MPa; the
# tissue in parallel is the Badin face's Mooney-Rivlin (C10 = 2500 Pa, C20 = 1175 Pa)
L0, AREA = 0.03, 1e-4
C10, C20 = 2500.0, 1175.0


def dfm(**kw) -> DFMParams:
    base = {"sigma_max": 1e5, "c": 112.0, "l0": L0}
    base.update(kw)
    return DFMParams(**base)


def mooney_rivlin_P11(lam):
    """Incompressible uniaxial first Piola stress of c10 (I1 - 3) + c20 (I1 - 3)^2, by hand."""
    lam = np.asarray(lam, dtype=float)
    I1 = lam**2 + 2.0 / lam
    return 2.0 * (lam - lam**-2) * (C10 + 2.0 * C20 * (I1 - 3.0))


PASSIVE = passive_from_law("mooney-rivlin", {"c10": C10, "c20": C20})


def run(muscle, stretch_of_t, times, state=None, rate_of_t=None):
    state = muscle.initial_state(stretch_of_t(times[0]), times[0]) if state is None else state
    out = []
    for t in times:
        rate = None if rate_of_t is None else rate_of_t(t)
        out.append(muscle.advance(stretch_of_t(t), rate, t, state))
    return np.array(out), state


def step(t0, before, after):
    return lambda t: before if t < t0 else after


# ---------------------------------------------------------------------------------------------
# (1) delays
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("command_delay", "onset"), [(None, 0.12), (0.0, 0.10)])
def test_command_step_acts_after_the_command_delay(command_delay, onset):
    """lambda* steps from 1.2 (inactive at lam = 1) to 0.9 at t0 = 0.1, the stretch stays 1.
    command_delay None (= d = 0.02): the command travels the reflex loop and the force appears
    at t0 + d; command_delay = 0: the threshold moves at once, the force appears at t0 (d then
    delays only the afferent stretch signal)."""
    m = LumpedMuscle(dfm(lambda_star=step(0.1, 1.2, 0.9), delay=0.02,
                         command_delay=command_delay), L0, AREA)
    times = np.arange(0, 301) * 1e-3
    s, _ = run(m, lambda t: 1.0, times)
    expected = float(laws.smooth_cap(1e5 * (math.exp(3.36 * 0.1) - 1.0), 1e5, 16.0))
    before = times < onset - 1e-9
    after = times > onset + 1e-9
    assert np.all(s[before] == 0.0)
    np.testing.assert_allclose(s[after], expected, rtol=1e-12)
    assert m.static_stress(1.0, 0.3) == pytest.approx(expected, rel=1e-12)


def test_stretch_step_reaches_the_force_one_delay_later():
    """The reflex delay on the stretch: lam steps 1.0 -> 1.1 at t1, lambda* = 1 constant; the
    force stays 0 until t1 + d (linear over the one step where the step sits in the buffer)."""
    d, dt = 0.02, 1e-3
    m = LumpedMuscle(dfm(lambda_star=1.0, delay=d, cap="none"), L0, AREA)
    times = np.arange(0, 201) * dt
    s, _ = run(m, step(0.05, 1.0, 1.1), times)
    assert np.all(s[times < 0.05 + d - 1e-9] == 0.0)
    np.testing.assert_allclose(s[times > 0.05 + d + dt + 1e-9], 1e5 * (math.exp(0.336) - 1),
                               rtol=1e-12)


def test_history_before_start_is_the_initial_stretch():
    m = LumpedMuscle(dfm(lambda_star=1.0, delay=0.05, cap="none"), L0, AREA)
    state = m.initial_state(1.1, 0.0)
    # at t = 0.01 < d the delayed stretch is still the initial 1.1, whatever lam(t) is
    assert m.drive(0.5, None, 0.01, state) == pytest.approx(0.1, rel=1e-14)


# ---------------------------------------------------------------------------------------------
# (2) the rate term
# ---------------------------------------------------------------------------------------------


def test_rate_term_on_a_stretch_ramp_is_exact(rng):
    """lam(t) = 1 + r t (t >= 0), 1 before: A = lam(t - d) - lambda* + mu r once t > d, and
    lam(0) - lambda* before; on an irregular time grid (the interpolant of a line is exact)."""
    r, d, mu, lam_star = 0.5, 0.02, 0.03, 0.98
    m = LumpedMuscle(dfm(lambda_star=lam_star, delay=d, reflex_damping=mu, cap="none"), L0, AREA)
    state = m.initial_state(1.0, 0.0)
    times = np.cumsum(rng.uniform(2e-4, 3e-3, 150))
    n_checked = 0
    for t in times:
        lam = 1.0 + r * t
        a_drive = m.drive(lam, r, t, state)
        s = m.advance(lam, r, t, state)
        if t > d + 1e-12:
            expected = 1.0 + r * (t - d) - lam_star + mu * r
            n_checked += 1
        elif t < d - 1e-12:
            expected = 1.0 - lam_star
        else:
            continue
        assert a_drive == pytest.approx(expected, rel=1e-12, abs=1e-14)
        assert s == pytest.approx(1e5 * (math.exp(3.36 * expected) - 1.0), rel=1e-11)
    assert n_checked > 100


def test_rate_term_without_delay_uses_the_given_rate():
    m = LumpedMuscle(dfm(lambda_star=1.0, reflex_damping=0.05), L0, AREA)
    state = m.initial_state(1.0)
    assert m.drive(1.02, 0.4, 0.01, state) == pytest.approx(0.02 + 0.05 * 0.4, rel=1e-13)
    assert m.drive(1.02, -1.0, 0.01, state) == 0.0           # fast shortening silences it
    assert m.drive(1.02, None, 0.01, state) == pytest.approx(0.02, rel=1e-13)


def test_force_development_tau_is_backward_euler():
    tau, dt = 0.03, 2e-3
    m = LumpedMuscle(dfm(lambda_star=step(0.0, 1.5, 0.95), command_delay=0.0, tau=tau,
                         cap="none"), L0, AREA)
    state = m.initial_state(1.0, -dt, s0=0.0)
    target = 1e5 * (math.exp(3.36 * 0.05) - 1.0)
    times = np.arange(0, 50) * dt
    s, _ = run(m, lambda t: 1.0, times, state)
    n = np.arange(1, 51)
    np.testing.assert_allclose(s, target * (1.0 - (1.0 / (1.0 + dt / tau)) ** n), rtol=1e-12)


def test_caps():
    lam = np.array([0.8, 1.0, 1.3, 1.5])
    raw = 1e5 * (np.exp(3.36 * (lam - 0.7)) - 1.0)
    mvc = laws.mvc_stress(lam, 1e5)
    for cap, expected in [("none", raw), ("hard", np.minimum(raw, mvc)),
                          ("hill", laws.smooth_cap(raw, mvc, 16.0))]:
        m = LumpedMuscle(dfm(lambda_star=0.7, cap=cap), L0, AREA)
        np.testing.assert_allclose(m.static_stress(lam), expected, rtol=1e-12)
    m = LumpedMuscle(dfm(lambda_star=0.7), L0, AREA)
    assert np.all(m.static_stress(np.linspace(0.2, 1.8, 81)) <= 1e5 * (1 + 1e-15))
    assert m.static_stress(0.3) == 0.0                       # f_L = 0 and no 0/0


# ---------------------------------------------------------------------------------------------
# (3) restart
# ---------------------------------------------------------------------------------------------


def test_restart_from_a_saved_state_is_bitwise_identical(tmp_path):
    m = LumpedMuscle(dfm(lambda_star=lambda t: 1.0 - 0.05 * math.sin(7 * t), delay=0.023,
                         reflex_damping=0.04, tau=0.01), L0, AREA, passive=PASSIVE)

    def lam(t):
        return 1.0 + 0.1 * math.sin(11 * t) + 0.03 * math.sin(37 * t)

    def rate(t):
        return 1.1 * math.cos(11 * t) + 1.11 * math.cos(37 * t)

    times = np.arange(0, 600) * 1.7e-3
    full, _ = run(m, lam, times, rate_of_t=rate)

    head, state = run(m, lam, times[:300], rate_of_t=rate)
    np.savez(tmp_path / "state.npz", **state.snapshot())
    copy = state.copy()
    with np.load(tmp_path / "state.npz") as f:
        restored = state_from_snapshot(f)
    assert isinstance(restored, DFMState)
    # stress() leaves the state alone
    before = state.snapshot()
    m.stress(1.05, 0.1, times[300], state)
    assert all(np.array_equal(before[k], v) for k, v in state.snapshot().items())

    for st in (state, copy, restored):
        tail, _ = run(m, lam, times[300:], st, rate_of_t=rate)
        assert np.array_equal(np.concatenate([head, tail]), full)


def test_hill_restart_is_bitwise_identical():
    m = LumpedMuscle(HillParams(sigma_max=2e5, excitation=lambda t: 0.5 + 0.5 * math.sin(20 * t)),
                     L0, AREA)
    times = np.arange(0, 200) * 1e-3
    full, _ = run(m, lambda t: 1.0 + 0.1 * t, times, rate_of_t=lambda t: 0.1)
    head, state = run(m, lambda t: 1.0 + 0.1 * t, times[:77], rate_of_t=lambda t: 0.1)
    restored = state_from_snapshot(state.snapshot())
    tail, _ = run(m, lambda t: 1.0 + 0.1 * t, times[77:], restored, rate_of_t=lambda t: 0.1)
    assert np.array_equal(np.concatenate([head, tail]), full)


def test_going_back_in_time_is_refused():
    m = LumpedMuscle(dfm(delay=0.01), L0, AREA)
    state = m.initial_state(1.0)
    m.advance(1.0, 0.0, 0.01, state)
    with pytest.raises(ValueError, match="before"):
        m.stress(1.0, 0.0, 0.005, state)


# ---------------------------------------------------------------------------------------------
# (4) Feldman's form
# ---------------------------------------------------------------------------------------------


def test_feldman_length_form_equals_stretch_form(rng):
    """M = rho (exp(c A) - 1), A = [l(t-d) - lam + mu l'(t-d)]^+ (m, 1/m) equals A0 times the
    stretch form with k = c l0, lambda* = lam / l0, sigma_max = rho / A0."""
    c, l0, rho, mu = 112.0, 0.045, 0.8, 0.02
    l = rng.uniform(0.8, 1.2, 200) * l0
    ld = rng.uniform(0.8, 1.2, 200) * l0
    ldot = rng.uniform(-0.05, 0.05, 200)
    lam = rng.uniform(0.85, 1.1) * l0
    M = feldman_force(l, ld, ldot, lam, rho, c, mu)
    A_stretch = laws.dfm_activation(ld / l0, lam / l0, ldot / l0, mu)
    np.testing.assert_allclose(M, rho * (np.exp(c * l0 * A_stretch) - 1.0), rtol=1e-12)
    assert np.any(M == 0.0) and np.any(M > 0.0)

    # and through the lumped muscle, on a length ramp with a delay: l(t) = l0 (1 + r t)
    d, r = 0.025, 0.8
    m = LumpedMuscle(DFMParams(sigma_max=rho / AREA, c=c, l0=l0, lambda_star=lam / l0,
                               delay=d, reflex_damping=mu, cap="none"), l0, AREA)
    assert m.params.k == pytest.approx(c * l0)
    state = m.initial_state(1.0)
    for t in np.arange(1, 120) * 1e-3:
        force = m.force(1.0 + r * t, r, t, state)
        m.advance(1.0 + r * t, r, t, state)
        l_d = l0 * (1.0 + r * max(t - d, 0.0))
        ldot_d = l0 * r if t - d > 1e-12 else 0.0
        if abs(t - d) < 1e-12:
            continue
        expected = feldman_force(l0 * (1 + r * t), l_d, ldot_d, lam, rho, c, mu)
        assert force == pytest.approx(expected, rel=1e-11, abs=1e-15)
    # no delay: l_delayed = None means l(t)
    assert feldman_force(1.1 * l0, None, 0.0, l0, rho, c, 0.0) == pytest.approx(
        rho * (math.exp(c * 0.1 * l0) - 1.0))


# ---------------------------------------------------------------------------------------------
# R, C commands
# ---------------------------------------------------------------------------------------------


def test_rc_pair_thresholds():
    ag, an = rc_pair(0.03, 0.05, dfm(delay=0.02, command_delay=0.0))
    assert ag.lambda_star_at(0.0) == pytest.approx(1.0 + 0.03 - 0.05)
    assert an.lambda_star_at(0.0) == pytest.approx(1.0 - 0.03 - 0.05)
    assert ag.k == pytest.approx(112.0 * L0) and ag.delay == 0.02 and ag.command_delay == 0.0
    assert rc_from_thresholds(ag.lambda_star_at(0), an.lambda_star_at(0)) == pytest.approx(
        (0.03, 0.05))
    # commands as signals of t, through the command delay (None: = d)
    ag, an = rc_pair(lambda t: 0.1 * t, 0.0, DFMParams(sigma_max=1e5, k=3.0, delay=0.02))
    assert ag.lambda_star_at(1.02) == pytest.approx(1.1)
    assert an.lambda_star_at(1.02) == pytest.approx(0.9)


# ---------------------------------------------------------------------------------------------
# (5) pair equilibrium
# ---------------------------------------------------------------------------------------------


def pair(r, c, passive=None, **kw):
    pa, pn = rc_pair(r, c, dfm(**kw))
    return LumpedMuscle(pa, L0, AREA, passive), LumpedMuscle(pn, L0, AREA, passive)


@pytest.mark.parametrize("c", [0.0, 0.03, 0.1, 0.2])
def test_symmetric_pair_without_reciprocal_command_stays_centred(c):
    for passive in (None, PASSIVE):
        ag, an = pair(0.0, c, passive)
        assert abs(pair_equilibrium(ag, an)) < 1e-12


def test_equilibrium_follows_r_and_cocontraction_stiffens():
    rs = [-0.08, -0.03, 0.01, 0.04, 0.09]
    for c in (0.0, 0.05, 0.15):
        xs = [pair_equilibrium(*pair(r, c)) for r in rs]
        # identical muscles, f_L symmetric about 1: x = r exactly (the agonist lengthens)
        np.testing.assert_allclose(xs, rs, rtol=1e-12)
        xs_p = [pair_equilibrium(*pair(r, c, PASSIVE)) for r in rs]
        assert np.all(np.diff(xs_p) > 0.0) and np.all(np.sign(xs_p) == np.sign(rs))
    # stiffness at equilibrium grows with co-activation (until the MVC cap saturates)
    for r in (0.0, 0.05):
        cs = np.linspace(0.0, 0.15, 7)
        K = [pair_stiffness(*pair(r, c), r) for c in cs]
        assert np.all(np.diff(K) > 0.0)
        # without a cap, all the way up (K = 2 sigma_max A0 k exp(k c) for c > 0)
        K_none = [pair_stiffness(*pair(r, c, cap="none"), r) for c in (0.05, 0.1, 0.2)]
        np.testing.assert_allclose(K_none, [2e5 * AREA * 3.36 * math.exp(3.36 * c)
                                            for c in (0.05, 0.1, 0.2)], rtol=1e-6)
    # the smooth cap bends the stiffness down once k c ~ ln 2 (c = 0.2 here)
    assert pair_stiffness(*pair(0.05, 0.2), 0.05) < pair_stiffness(*pair(0.05, 0.15), 0.05)


def test_passive_tissue_nearly_cancels():
    """With identical passive laws on both sides the passive forces cancel at x = 0 only; at the
    equilibrium x0 = r of the active pair they add q(x0) = A0 (P(1 + x0) - P(1 - x0)) > 0,
    pulling x towards 0 by, to first order, q(x0) / (K_a(x0) + K_p) <= q(x0) / K_a(x0), K_a the
    active stiffness. Measured over r in [-0.1, 0.1], c in [0, 0.2] (Badin tissue, 0.1 MPa):
    |dx| <= 0.0084 (8.4 % of |x| at c = 0, where only one muscle is active on either side, so
    K_a = sigma_max A0 k is smallest; 3-4.5 % for c >= 0.02); the first-order bound holds with
    |dx| / (q / K_a) in [0.9, 0.98] (K_p shares the load)."""
    np.testing.assert_allclose(PASSIVE(np.array([0.8, 1.0, 1.25])),
                               mooney_rivlin_P11([0.8, 1.0, 1.25]), rtol=1e-12, atol=1e-12)
    worst_abs, worst_rel = 0.0, 0.0
    for r in np.linspace(-0.1, 0.1, 11):
        for c in np.linspace(0.0, 0.2, 11):
            active = pair(r, c)
            x0 = pair_equilibrium(*active)
            x1 = pair_equilibrium(*pair(r, c, PASSIVE))
            dx = x1 - x0
            if abs(r) < 1e-12:
                assert abs(x0) < 1e-12 and abs(x1) < 1e-12
                continue
            q = AREA * (mooney_rivlin_P11(1 + x0) - mooney_rivlin_P11(1 - x0))
            bound = q / pair_stiffness(*active, x0)
            assert dx * x0 < 0.0                              # towards the centre
            assert 0.85 * abs(bound) <= abs(dx) <= abs(bound)
            worst_abs = max(worst_abs, abs(dx))
            worst_rel = max(worst_rel, abs(dx) / abs(x0))
    assert 0.008 < worst_abs < 0.0090          # the bound at r = 0.1, c = 0: 0.0093
    assert 0.08 < worst_rel < 0.09


def test_no_equilibrium_is_reported():
    silent = LumpedMuscle(dfm(lambda_star=2.0), L0, AREA)
    with pytest.raises(PairEquilibriumError, match="no force"):
        pair_equilibrium(silent, silent)
    # only the agonist active: it wins everywhere it acts, no balance
    with pytest.raises(PairEquilibriumError, match="agonist"):
        pair_equilibrium(LumpedMuscle(dfm(lambda_star=0.9), L0, AREA), silent)
    # a dead zone (c < 0): both silent on |x - r| < 0.05, any x there balances
    with pytest.raises(PairEquilibriumError, match="interval"):
        pair_equilibrium(*pair(0.02, -0.05))
    # passive stiffness determines it again
    assert abs(pair_equilibrium(*pair(0.02, -0.05, PASSIVE))) < 0.02
    assert abs(pair_equilibrium(LumpedMuscle(dfm(lambda_star=2.0), L0, AREA, PASSIVE),
                                LumpedMuscle(dfm(lambda_star=2.0), L0, AREA, PASSIVE))) < 1e-15
    with pytest.raises(ValueError, match="rest lengths"):
        pair_equilibrium(silent, LumpedMuscle(dfm(), 2 * L0, AREA))


def test_hill_pair_balances_activations():
    def hill(a):
        return LumpedMuscle(HillParams(sigma_max=2e5, activation=a), L0, AREA, PASSIVE)

    assert abs(pair_equilibrium(hill(0.3), hill(0.3))) < 1e-12
    x = pair_equilibrium(hill(0.6), hill(0.3))
    assert -0.6 < x < 0.0                         # the stronger agonist shortens
    assert abs(pair_residual(hill(0.6), hill(0.3), x)) < 1e-9


# ---------------------------------------------------------------------------------------------
# (6) dynamics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("delay", "mu", "damping"), [(0.02, 0.0, 300.0), (0.02, 0.02, 100.0),
                                                      (0.0, 0.0, 30.0)])
def test_simulate_pair_settles_at_the_equilibrium(delay, mu, damping):
    ag, an = pair(0.05, 0.1, PASSIVE, delay=delay, reflex_damping=mu)
    xe = pair_equilibrium(ag, an)
    res = simulate_pair(ag, an, mass=0.01, t_end=1.0, dt=1e-3, damping=damping)
    assert res.times[-1] == pytest.approx(1.0)
    assert res.x[1] > 0.0                            # r > 0: the agonist lengthens
    assert abs(res.x[-1] - xe) < 1e-6
    assert abs(res.force_agonist[-1] - res.force_antagonist[-1]) < 1e-4 * res.force_agonist[-1]


def test_simulate_pair_sign_convention_and_period():
    """Silent muscles, passive tissue only: x'' = -(K / (m L0)) x near 0 with
    K = A0 2 dP/dlam(1) = A0 12 C10; released from x0 the junction oscillates with
    period 2 pi sqrt(m L0 / K) (backward Euler: slightly damped, period nearly exact)."""
    ag = LumpedMuscle(dfm(lambda_star=2.0), L0, AREA, PASSIVE)
    an = LumpedMuscle(dfm(lambda_star=2.0), L0, AREA, PASSIVE)
    m = 0.01
    res = simulate_pair(ag, an, mass=m, t_end=0.15, dt=1e-4, x0=0.005)
    assert res.x[0] == 0.005 and res.x[1] < 0.005             # pulled back towards 0
    crossings = res.times[1:][np.diff(np.sign(res.x)) != 0]
    period = 2.0 * float(np.mean(np.diff(crossings)))
    assert period == pytest.approx(2 * math.pi * math.sqrt(m * L0 / (AREA * 12 * C10)),
                                   rel=5e-3)
    assert 0.0 < np.max(np.abs(res.x[-300:])) < 0.005         # dissipative, not growing


def test_simulate_pair_restart_is_bitwise_identical():
    ag, an = pair(0.05, 0.1, PASSIVE, delay=0.02, reflex_damping=0.02, tau=0.01)
    full = simulate_pair(ag, an, mass=0.01, t_end=0.3, dt=1e-3, damping=100.0)
    head = simulate_pair(ag, an, mass=0.01, t_end=0.13, dt=1e-3, damping=100.0)
    tail = simulate_pair(ag, an, mass=0.01, t_end=0.3, dt=1e-3, damping=100.0,
                         restart=head.state)
    n = len(head.times)
    assert np.array_equal(np.concatenate([head.x, tail.x[1:]]), full.x)
    assert np.array_equal(np.concatenate([head.times, tail.times[1:]]), full.times)
    assert full.x[n - 1] == tail.x[0]


# ---------------------------------------------------------------------------------------------
# (7) Hill
# ---------------------------------------------------------------------------------------------


def test_hill_activation_follows_thelen_dynamics():
    """u steps 0 -> 1 at t = 0.01: da/dt = (1 - a) / (tau_act (0.5 + 1.5 a)) gives
    t(a) = tau_act (-2 ln(1 - a) - 1.5 a), t90 = 48.8 ms for tau_act = 15 ms; back to 0 at
    t = 0.3: da/dt = -a (0.5 + 1.5 a) / tau_deact, from 1 to 0.1 in
    2 tau_deact ln(1.3 / 0.4) = 117.9 ms."""
    p = HillParams(sigma_max=2e5, excitation=lambda t: 1.0 if 0.01 <= t < 0.3 else 0.0)
    m = LumpedMuscle(p, L0, AREA)
    dt = 1e-4
    state = m.initial_state(1.0, 0.0)
    assert state.a == 0.0
    times = np.arange(1, 6001) * dt
    a = []
    for t in times:
        m.advance(1.0, None, t, state)
        a.append(state.a)
    a = np.array(a)
    rise = times[(times < 0.3) & (a >= 0.9)][0] - 0.01
    assert rise < 0.1
    assert rise == pytest.approx(0.015 * (2 * math.log(10) - 1.35), rel=0.01)
    assert np.all(np.diff(a[times < 0.3]) >= 0.0) and np.all(a <= 1.0)
    fall = times[(times > 0.3) & (a <= 0.1)][0] - 0.3
    assert fall == pytest.approx(2 * 0.05 * math.log(1.3 / 0.4), rel=0.01)


def test_hill_quasi_static_stress_and_force_velocity():
    lofl = 1.1
    m = LumpedMuscle(HillParams(sigma_max=2e5, activation=1.0, lofl=lofl), L0, AREA)
    lam = np.array([0.6, 0.9, 1.1, 1.3, 1.6])
    x = lam / lofl
    fl = np.where(x <= 0.6, 9 * (x - 0.4) ** 2, np.where(x < 1.4, 1 - 4 * (1 - x) ** 2,
                                                         9 * (x - 1.6) ** 2))
    np.testing.assert_allclose(m.static_stress(lam), 2e5 * fl / lofl, rtol=1e-13)
    state = m.initial_state(1.0)
    assert m.stress(1.1, None, 0.0, state) == pytest.approx(2e5 / lofl, rel=1e-13)
    # f_V: shortening at vn = -0.5 -> (1 - 0.5) / (1 + 2) = 1/6, lengthening above 1
    rate = -0.5 * lofl * 10.0                  # vn = (rate / lofl) / vmax at a = 1
    assert m.stress(1.1, rate, 0.0, state) == pytest.approx(2e5 / lofl / 6.0, rel=1e-12)
    assert m.stress(1.1, 1.0, 0.0, state) > 2e5 / lofl
    off = LumpedMuscle(dataclasses.replace(m.params, force_velocity=False), L0, AREA)
    assert off.stress(1.1, rate, 0.0, off.initial_state(1.0)) == pytest.approx(2e5 / lofl)
    # excitation: quasi-static activation is the excitation
    ex = LumpedMuscle(HillParams(sigma_max=2e5, excitation=0.4), L0, AREA)
    assert ex.static_stress(1.0) == pytest.approx(0.4 * 2e5)


def test_force_adds_passive_and_area():
    m = LumpedMuscle(dfm(lambda_star=0.95, cap="none"), L0, AREA, PASSIVE)
    state = m.initial_state(1.1)
    expected = AREA * (1e5 * (math.exp(3.36 * 0.15) - 1.0) + mooney_rivlin_P11(1.1))
    assert m.force(1.1, 0.0, 0.0, state) == pytest.approx(expected, rel=1e-12)
    assert m.static_force(1.1) == pytest.approx(expected, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# (8) closed-form slopes, a muscle holding a load, the IC fit
# ---------------------------------------------------------------------------------------------

from lambdamuscle.muscle.lumped import (  # noqa: E402
    fit_invariant_characteristic,
    force_length_slope,
    pair_stiffness_closed_form,
    simulate_load,
)


@pytest.mark.parametrize("kind", ["blemker", "gaussian"])
def test_force_length_slope_against_central_difference(kind):
    # points inside every branch of Blemker's piecewise law, away from the kinks
    x = np.array([0.3, 0.45, 0.55, 0.7, 0.95, 1.0, 1.2, 1.45, 1.55, 1.7])
    h = 1e-6
    fd = (laws.force_length(x + h, kind) - laws.force_length(x - h, kind)) / (2 * h)
    np.testing.assert_allclose(force_length_slope(x, kind), fd, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("law", ["neo-hookean", "mooney-rivlin"])
def test_passive_slope_is_the_derivative(law):
    params = {"mu": 700.0} if law == "neo-hookean" else {"c10": C10, "c01": 300.0, "c20": C20}
    P = passive_from_law(law, params)
    lam = np.linspace(0.6, 1.5, 10)
    h = 1e-5
    fd = (P(lam + h) - P(lam - h)) / (2 * h)
    np.testing.assert_allclose(P.derivative(lam), fd, rtol=1e-8)


@pytest.mark.parametrize("cap", ["none", "hill", "hard"])
@pytest.mark.parametrize("lofl", [1.0, 1.1])
def test_static_stiffness_closed_form_against_central_difference(cap, lofl):
    m = LumpedMuscle(dfm(lambda_star=0.82, cap=cap, lofl=lofl), L0, AREA, PASSIVE)
    # below the threshold, on the exponential, on the cap (hill/hard) and beyond
    lam = np.array([0.7, 0.85, 0.95, 1.05, 1.2, 1.3])
    h = 1e-7
    fd = (m.static_force(lam + h) - m.static_force(lam - h)) / (2 * h)
    np.testing.assert_allclose(m.static_stiffness(lam), fd, rtol=1e-6)
    hill = LumpedMuscle(HillParams(sigma_max=1e5, activation=0.4, lofl=lofl), L0, AREA, PASSIVE)
    fd = (hill.static_force(lam + h) - hill.static_force(lam - h)) / (2 * h)
    np.testing.assert_allclose(hill.static_stiffness(lam), fd, rtol=1e-6)


def test_static_stiffness_needs_a_closed_form_passive_slope():
    m = LumpedMuscle(dfm(lambda_star=0.9), L0, AREA, passive=lambda lam: 0.0 * lam)
    with pytest.raises(ValueError, match="closed-form slope"):
        m.static_stiffness(1.0)


def test_pair_stiffness_closed_form():
    for r, c in [(0.0, 0.05), (0.04, 0.1), (-0.03, 0.0)]:
        ag, an = pair(r, c, PASSIVE)
        x = pair_equilibrium(ag, an)
        kj = pair_stiffness_closed_form(ag, an, x)
        assert kj == pytest.approx(pair_stiffness(ag, an, x, h=1e-7) / L0, rel=1e-6)
    # no cap, no passive, both active at x = r: K = 2 sigma_max A0 k exp(k c) / L0
    ag, an = pair(0.03, 0.1, cap="none")
    kj = pair_stiffness_closed_form(ag, an, 0.03)
    assert kj == pytest.approx(2e5 * AREA * 3.36 * math.exp(0.336) / L0, rel=1e-13)


def test_static_stretch_inverts_the_static_force():
    m = LumpedMuscle(dfm(lambda_star=0.8, cap="none"), L0, AREA, PASSIVE)
    for lam in (0.82, 0.9, 1.05):
        assert m.static_stretch(m.static_force(lam)) == pytest.approx(lam, abs=1e-13)
    with pytest.raises(ValueError, match="force = 10000 N"):
        m.static_stretch(1e4)


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_simulate_load_settles_on_the_invariant_characteristic(delay):
    """Unloading from 0.9 to a sixth of the load: the end state holds the new load on
    F = A0 sigma_max (exp(k (lam - lambda*)) - 1) (no cap, no passive)."""
    area, k, lstar = 9e-6, 3.36, 0.78
    m = LumpedMuscle(dfm(lambda_star=lstar, cap="none", delay=delay), L0, area)
    f0 = m.static_force(0.9)
    assert f0 == pytest.approx(area * 1e5 * (math.exp(k * 0.12) - 1.0), rel=1e-14)
    res = simulate_load(m, 0.05, lambda t: f0 if t < 0.1 - 1e-12 else f0 / 6, 3.0, 1e-3, 0.9,
                        damping=4.0)
    assert res.times[100] == pytest.approx(0.1, abs=1e-15)
    assert res.stretch[99] == 0.9                            # at rest before the drop
    assert res.stretch[100] < 0.9                            # it shortens at once
    if delay > 0.0:
        # the force keeps its old value for one delay after the drop (only the stretch
        # since the drop acts, delayed), then falls
        i = np.searchsorted(res.times, 0.1 + delay - 1e-9)
        assert np.all(np.abs(res.force[100:i] - f0) < 1e-12 * f0)
        assert res.force[i + 2] < f0
    lam_e = res.stretch[-1]
    ic = area * 1e5 * (math.exp(k * (lam_e - lstar)) - 1.0)
    assert abs(ic - f0 / 6) < 1e-8 * f0 / 6
    kf, lf = fit_invariant_characteristic([0.9, lam_e], [f0 / area, f0 / 6 / area], 1e5)
    assert kf == pytest.approx(k, rel=1e-6) and lf == pytest.approx(lstar, rel=1e-6)


def test_fit_invariant_characteristic_refuses_silent_points():
    with pytest.raises(ValueError, match="threshold"):
        fit_invariant_characteristic([0.9, 1.0], [0.0, 1e4], 1e5)


def test_static_stiffness_at_the_threshold_is_the_central_difference():
    m = LumpedMuscle(dfm(lambda_star=0.9, cap="none"), L0, AREA)
    h = 1e-8
    fd = (m.static_force(0.9 + h) - m.static_force(0.9 - h)) / (2 * h)
    assert m.static_stiffness(0.9) == pytest.approx(fd, rel=1e-6)
    assert m.static_stiffness(0.9) == pytest.approx(0.5 * AREA * 1e5 * 3.36, rel=1e-14)
