"""Closed-form special cases: shear, reference state, hydrostatics, fibre-law details."""

import math

import numpy as np
import pytest
from scipy import integrate

from lambdamuscle import analytic as an

CASE_NAMES = [
    "neo-hookean",
    "mooney-rivlin",
    "trans-iso-mooney-rivlin",
    "trans-iso-c3-zero",
    "blemker",
]
E1 = np.array([1.0, 0.0, 0.0])


def _law(name):
    return "trans-iso-mooney-rivlin" if name.startswith("trans-iso") else name


def _passive_only(p):
    return {**p, "activation": 0.0} if "activation" in p else p


# ------------------------------------------------------------------------------------ shear
@pytest.mark.parametrize("gamma", [0.05, 0.3, 1.2])
def test_neo_hookean_simple_shear(gamma):
    mu = 1.7
    r = an.simple_shear("neo-hookean", dict(mu=mu, kappa=50.0), gamma)
    s = r.sigma
    assert r.J == 1.0
    assert s[0, 1] == pytest.approx(mu * gamma, rel=1e-13)
    assert s[0, 0] - s[1, 1] == pytest.approx(mu * gamma**2, rel=1e-13)
    assert s[0, 0] == pytest.approx(2 / 3 * mu * gamma**2, rel=1e-13)
    assert s[1, 1] == pytest.approx(-mu * gamma**2 / 3, rel=1e-13)
    assert s[2, 2] == pytest.approx(-mu * gamma**2 / 3, rel=1e-13)
    assert abs(s[0, 2]) + abs(s[1, 2]) < 1e-15
    # P = sigma F^{-T}; P12 = sigma12, P21 = sigma21 - gamma sigma11 ... check P11 = s11 - g s12
    assert r.P[0, 0] == pytest.approx(s[0, 0] - gamma * s[0, 1], rel=1e-13)


def test_simple_shear_vectorised():
    g = np.array([0.1, 0.2, 0.4])
    r = an.simple_shear("neo-hookean", dict(mu=2.0, kappa=3.0), g)
    assert r.sigma.shape == (3, 3, 3)
    np.testing.assert_allclose(r.sigma[:, 0, 1], 2.0 * g, rtol=1e-13)


@pytest.mark.parametrize("gamma", [0.1, 0.7])
def test_mooney_rivlin_simple_shear(gamma):
    """Rivlin: s12 = 2 (W1 + W2) g, s11 - s22 = 2 (W1 + W2) g^2, s22 - s33 = -2 W2 g^2."""
    c10, c01, c20 = 0.4, 0.15, 0.05
    s = an.simple_shear("mooney-rivlin", dict(c10=c10, c01=c01, c20=c20, kappa=9.0), gamma).sigma
    W1 = c10 + 2 * c20 * gamma**2
    assert s[0, 1] == pytest.approx(2 * (W1 + c01) * gamma, rel=1e-13)
    assert s[0, 0] - s[1, 1] == pytest.approx(2 * (W1 + c01) * gamma**2, rel=1e-12)
    assert s[1, 1] - s[2, 2] == pytest.approx(-2 * c01 * gamma**2, rel=1e-12)
    assert np.trace(s) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("gamma", [1e-3, 0.2, 0.9])
def test_blemker_along_and_cross_fibre_shear(gamma, cases):
    """Fibres along x: B1^2 = g^2, omega = 1 -> s12 = 2 g1 g.  Fibres along z: B1 = 0,
    omega = 1 + g^2/2, B2 = 2 asinh(g/2) -> s12 = 4 g2 asinh(g/2)/sqrt(1 + g^2/4)."""
    p = cases["blemker"]
    along = an.simple_shear("blemker", p, gamma, a0=(1, 0, 0)).sigma
    assert along[0, 1] == pytest.approx(2 * p["g1"] * gamma, rel=1e-12)
    cross = an.simple_shear("blemker", p, gamma, a0=(0, 0, 1)).sigma
    expect = 4 * p["g2"] * math.asinh(gamma / 2) / math.sqrt(1 + gamma**2 / 4)
    assert cross[0, 1] == pytest.approx(expect, rel=1e-12)


# -------------------------------------------------------------------- reference / hydrostatic
@pytest.mark.parametrize("vol", ["log", "quadratic"])
@pytest.mark.parametrize("name", CASE_NAMES)
def test_stress_free_reference(name, vol, cases):
    p = _passive_only(cases[name])
    for a0 in (E1, (0.3, -0.4, 0.5)):
        s = an.cauchy_stress(_law(name), p, np.eye(3), a0, vol)
        np.testing.assert_allclose(s, 0.0, atol=1e-14)
        assert an.strain_energy(_law(name), p, np.eye(3), a0, vol) == pytest.approx(0, abs=1e-15)


def test_blemker_reference_with_activation(cases):
    """At F = I: lambda~ = 1, sigma = smax f_a(1/lofl)/lofl dev(a x a) (f_p = 0 as lofl > 1)."""
    p = cases["blemker"]
    s = an.cauchy_stress("blemker", p, np.eye(3))
    x = 1.0 / p["lofl"]
    expect = p["smax"] * p["activation"] * (1 - 4 * (1 - x) ** 2) / p["lofl"]
    np.testing.assert_allclose(s, expect * np.diag([2 / 3, -1 / 3, -1 / 3]), rtol=1e-13)


@pytest.mark.parametrize("vol", ["log", "quadratic"])
@pytest.mark.parametrize("name", CASE_NAMES)
def test_hydrostatic(name, vol, cases):
    p = _passive_only(cases[name])
    for s_ in (0.9, 1.1):
        J = s_**3
        expect = p["kappa"] * (math.log(J) / J if vol == "log" else J - 1.0)
        sig = an.cauchy_stress(_law(name), p, s_ * np.eye(3), (0.6, 0.0, 0.8), vol)
        np.testing.assert_allclose(sig, expect * np.eye(3), rtol=1e-13, atol=1e-14)


# ---------------------------------------------------------------------- fibre compression
def test_transiso_fibres_bear_no_compression(cases, make_F):
    p = cases["trans-iso-mooney-rivlin"]
    mr = dict(c10=p["c1"], c01=p["c2"], c20=0.0, kappa=p["kappa"])
    n = 0
    for F in make_F(60):
        if an.kinematics(F, E1).lam < 1.0:
            n += 1
            np.testing.assert_allclose(
                an.cauchy_stress("trans-iso-mooney-rivlin", p, F),
                an.cauchy_stress("mooney-rivlin", mr, F),
                rtol=1e-14,
                atol=1e-14,
            )
    assert n > 5
    # and in tension they differ
    F = np.diag([1.05, 1 / 1.05**0.5, 1 / 1.05**0.5])
    assert not np.allclose(
        an.cauchy_stress("trans-iso-mooney-rivlin", p, F), an.cauchy_stress("mooney-rivlin", mr, F)
    )


@pytest.mark.parametrize("activation", [0.0, 1.0])
def test_blemker_fibres_bear_no_compression(activation, cases, make_F):
    """No passive fibre stress below lofl; active stress vanishes below 0.4 lofl."""
    p = {**cases["blemker"], "activation": activation}
    matrix_only = {**p, "smax": 0.0}
    limit = 1.05 if activation == 0 else 0.4 * 1.05
    n = 0
    for F in list(make_F(60)) + [np.diag([0.35, 1.6, 1.7])]:
        if an.kinematics(F, E1).lam < limit:
            n += 1
            np.testing.assert_allclose(
                an.cauchy_stress("blemker", p, F),
                an.cauchy_stress("blemker", matrix_only, F),
                rtol=1e-14,
                atol=1e-14,
            )
    assert n >= 1
    assert an.blemker_fibre_stress(0.99 * limit, an.Blemker(**p)) == 0.0


# ------------------------------------------------------------------------ trans-iso fibre
def test_transiso_c3_zero_rule_gives_c1_fibre_stress():
    c4, c5, lam_max = 8.0, 3.0, 1.1
    c3 = an.effective_c3(0.0, c4, c5, lam_max)
    assert c3 == pytest.approx(c5 / c4 * math.exp(-c4 * (lam_max - 1)), rel=1e-15)
    assert an.effective_c3(0.7, c4, c5, lam_max) == 0.7
    sn = lambda x: an.transiso_fibre_stress(x, 0.0, c4, c5, lam_max)  # noqa: E731
    d = 1e-7
    left = (sn(lam_max) - sn(lam_max - d)) / d
    right = (sn(lam_max + d) - sn(lam_max)) / d
    assert right == pytest.approx(c5, rel=1e-7)
    assert left == pytest.approx(c5, rel=1e-5)
    assert sn(lam_max - 1e-12) == pytest.approx(sn(lam_max), abs=1e-10)
    # a generic c3 is only C0: the slope jumps
    sg = lambda x: an.transiso_fibre_stress(x, 0.02, c4, c5, lam_max)  # noqa: E731
    assert sg(lam_max - 1e-12) == pytest.approx(sg(lam_max), abs=1e-10)
    assert abs((sg(lam_max) - sg(lam_max - d)) / d - c5) > 1.0


def test_transiso_fibre_values():
    c3, c4, c5, lam_max = 0.02, 8.0, 3.0, 1.1
    c6 = c3 * (math.exp(c4 * (lam_max - 1)) - 1) - c5 * lam_max
    assert an.transiso_c6(c3, c4, c5, lam_max) == pytest.approx(c6, rel=1e-14)
    lam = np.array([0.8, 1.0, 1.05, 1.2])
    sn = an.transiso_fibre_stress(lam, c3, c4, c5, lam_max)
    np.testing.assert_allclose(
        sn, [0, 0, c3 * (math.exp(c4 * 0.05) - 1), c5 * 1.2 + c6], rtol=1e-14
    )
    # fibre Cauchy stress = (sn/J) dev(a x a) on F = diag(lam J^{1/3}, ...)
    p = dict(c1=0.0, c2=0.0, c3=c3, c4=c4, c5=c5, lam_max=lam_max, kappa=10.0)
    J = 0.97
    F = np.diag([1.2 * J ** (1 / 3), 1.0, J / (1.2 * J ** (1 / 3))])
    s = an.cauchy_stress("trans-iso-mooney-rivlin", p, F) - 10.0 * math.log(J) / J * np.eye(3)
    np.testing.assert_allclose(s, sn[3] / J * np.diag([2 / 3, -1 / 3, -1 / 3]), rtol=1e-12)


@pytest.mark.parametrize(
    "pars",
    [
        (0.02, 8.0, 3.0, 1.1),
        (0.0, 8.0, 3.0, 1.1),
        (0.3, 2e-4, 1.0, 1.2),
        (1e-3, 700.0, 5.0, 1.05),
        (0.1, 5.0, 2.0, 1.0),
    ],
)
def test_transiso_fibre_energy_matches_quadrature(pars):
    c3, c4, c5, lam_max = pars
    for lam in (0.9, 1.0, 1.03, lam_max, 1.25, 1.6):
        w_closed = an.transiso_fibre_energy(lam, c3, c4, c5, lam_max)
        pts = [lam_max] if 1.0 < lam_max < lam else None
        q = 0.0
        if lam > 1.0:
            q, _ = integrate.quad(
                lambda t: an.transiso_fibre_stress(t, c3, c4, c5, lam_max) / t,
                1.0,
                lam,
                points=pts,
                epsabs=1e-14,
                epsrel=1e-12,
            )
        assert w_closed == pytest.approx(q, rel=1e-9, abs=1e-13)


# -------------------------------------------------------------------------- Blemker fibre
def test_blemker_fibre_stress_at_optimal_length(cases):
    """activation 1, lambda~ = lofl: s~ = smax/lofl, fibre Cauchy stress (lam s~/J) dev(a x a)
    = (smax/J) dev(a x a); with B1 = 0, omega = 1 the matrix adds only (9/2) g3 ln(lofl)/J."""
    p = {**cases["blemker"], "activation": 1.0}
    lofl, smax, kappa, g3 = p["lofl"], p["smax"], p["kappa"], p["g3"]
    assert an.blemker_fibre_stress(lofl, an.Blemker(**p)) == pytest.approx(smax / lofl, rel=1e-15)
    for J in (1.0, 0.98, 1.02):
        lam = lofl * J ** (1 / 3)
        t = math.sqrt(J / lam)
        s = an.cauchy_stress("blemker", p, np.diag([lam, t, t]))
        pvol = kappa * math.log(J) / J
        dev = (smax + 4.5 * g3 * math.log(lofl)) / J
        np.testing.assert_allclose(
            s, pvol * np.eye(3) + dev * np.diag([2 / 3, -1 / 3, -1 / 3]), rtol=1e-12, atol=1e-12
        )
        # traction-free lateral: sigma11 - sigma22 = (smax + 4.5 g3 ln lofl)/J
        assert s[0, 0] - s[1, 1] == pytest.approx(dev, rel=1e-12)


def test_blemker_passive_and_active_curves():
    p1, p2, lofl, lam_max = 0.05, 6.6, 1.07, 1.4
    xs = lam_max / lofl
    P3 = p1 * p2 * math.exp(p2 * (xs - 1))
    P4 = p1 * (math.exp(p2 * (xs - 1)) - 1) - P3 * xs
    fp = lambda x: an.blemker_passive(x, p1, p2, lofl, lam_max)  # noqa: E731
    assert fp(1.0) == 0.0 and fp(lofl) == 0.0
    assert fp(1.2) == pytest.approx(p1 * (math.exp(p2 * (1.2 / lofl - 1)) - 1), rel=1e-14)
    assert fp(1.6) == pytest.approx(P3 * 1.6 / lofl + P4, rel=1e-14)
    d = 1e-7  # C0 and C1 at lam_max
    assert fp(lam_max - 1e-13) == pytest.approx(fp(lam_max), rel=1e-10)
    slope_l = (fp(lam_max) - fp(lam_max - d)) / d
    slope_r = (fp(lam_max + d) - fp(lam_max)) / d
    assert slope_l == pytest.approx(slope_r, rel=1e-5)
    assert slope_r == pytest.approx(P3 / lofl, rel=1e-9)
    fa = lambda x: an.blemker_active(x * lofl, lofl)  # noqa: E731
    for x, v in [
        (0.3, 0),
        (0.4, 0),
        (0.5, 0.09),
        (0.6, 0.36),
        (0.8, 0.84),
        (1.0, 1.0),
        (1.4, 0.36),
        (1.5, 0.09),
        (1.6, 0),
        (2.0, 0),
    ]:
        assert fa(x) == pytest.approx(v, abs=1e-14)
    # continuity at the joints 0.6 and 1.4
    for x in (0.6, 1.4):
        assert fa(x - 1e-12) == pytest.approx(fa(x + 1e-12), abs=1e-10)


@pytest.mark.parametrize(
    "lofl,lam_max,activation", [(1.05, 1.3, 0.7), (0.9, 1.2, 1.0), (1.2, 1.1, 0.3)]
)
def test_blemker_fibre_energy_matches_quadrature(lofl, lam_max, activation):
    p = an.Blemker(
        g1=0, g2=0, p1=0.05, p2=6.6, lofl=lofl, lam_max=lam_max, smax=3.0, activation=activation
    )
    kinks = sorted([lofl, lam_max] + [f * lofl for f in (0.4, 0.6, 1.4, 1.6)])
    for lam in (0.3, 0.5, 0.8, 1.0, 1.1, 1.35, 1.8, 2.2):
        lo, hi = sorted((1.0, lam))
        pts = [k for k in kinks if lo < k < hi] or None
        q, _ = integrate.quad(
            lambda t: an.blemker_fibre_stress(t, p), lo, hi, points=pts, epsabs=1e-14, epsrel=1e-12
        )
        q = q if lam >= 1.0 else -q
        assert an.blemker_fibre_energy(lam, p) == pytest.approx(q, rel=1e-10, abs=1e-13)


# ------------------------------------------------------------------------ B2 near omega = 1
def test_beta_series_matches_closed_form_and_is_continuous():
    for w in (1.0 + 1e-3, 1.02, 1.049, 1.051, 1.2, 3.0):
        assert an.acosh_ratio(w) == pytest.approx(math.acosh(w) / math.sqrt(w * w - 1), rel=1e-11)
        assert an.acosh_squared(w) == pytest.approx(math.acosh(w) ** 2, rel=1e-11)
    for w in (0.99, 0.951, 0.949, 0.5):  # analytic continuation below 1
        assert an.acosh_ratio(w) == pytest.approx(math.acos(w) / math.sqrt(1 - w * w), rel=1e-11)
        assert an.acosh_squared(w) == pytest.approx(-(math.acos(w) ** 2), rel=1e-11)
    assert an.acosh_ratio(1.0) == 1.0
    assert an.acosh_squared(1.0) == 0.0
    # across the series/closed-form switch and across omega = 1
    for w0 in (1.05, 0.95, 1.0):
        for f in (an.acosh_ratio, an.acosh_squared):
            assert f(w0 - 1e-12) == pytest.approx(f(w0 + 1e-12), abs=1e-11)
    # derivative of beta: (1 - w beta)/(w^2 - 1) -> -1/3 at w = 1 (FEBio's ksi limit)
    h = 1e-6
    assert (an.acosh_ratio(1 + h) - an.acosh_ratio(1 - h)) / (2 * h) == pytest.approx(
        -1 / 3, rel=1e-8
    )


def test_blemker_stress_continuous_through_omega_one(cases):
    """Cross-fibre shear from omega = 1 (gamma = 0) upward; also across the series switch."""
    p = cases["blemker"]
    base = np.diag([1.1, 1 / 1.1**0.5, 1 / 1.1**0.5])

    def sig(g):
        return an.cauchy_stress(
            "blemker", p, base @ (np.eye(3) + g * np.outer([0, 1, 0], [0, 0, 1]))
        )

    s0 = sig(0.0)
    prev = None
    for g in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        diff = np.linalg.norm(sig(g) - s0)
        if prev is not None:
            assert diff < 0.2 * prev  # ~ linear convergence to the omega = 1 value
        prev = diff
    assert prev < 1e-5
    # gamma where omega crosses the series radius 1.05 (omega - 1 ~ gamma^2 / 2 here)
    gs = np.linspace(0.25, 0.4, 3001)
    k = an.kinematics(base @ (np.eye(3) + gs[:, None, None] * np.outer([0, 1, 0], [0, 0, 1])))
    w = (k.I1 * k.I4 - k.I5) / (2 * k.lam)
    i = int(np.argmax(w > 1.05))
    assert i > 0 and w[i - 1] < 1.05 < w[i]
    jump = np.linalg.norm(sig(gs[i]) - sig(gs[i - 1]))
    ref = np.linalg.norm(sig(gs[i + 1]) - sig(gs[i]))
    assert jump == pytest.approx(ref, rel=1e-3)


# -------------------------------------------------------------------------------- params
def test_parameter_validation():
    with pytest.raises(ValueError, match="unknown parameter"):
        an.cauchy_stress("neo-hookean", dict(mu=1.0, kappa=1.0, lam=2.0), np.eye(3))
    with pytest.raises(ValueError, match="kappa"):
        an.cauchy_stress("neo-hookean", dict(mu=1.0), np.eye(3))
    with pytest.raises(ValueError, match="unknown law"):
        an.cauchy_stress("ogden", dict(mu=1.0, kappa=1.0), np.eye(3))
    with pytest.raises(ValueError, match="volumetric"):
        an.cauchy_stress("neo-hookean", dict(mu=1.0, kappa=1.0), np.eye(3), volumetric="exp")
    with pytest.raises(ValueError, match="c4"):
        an.cauchy_stress(
            "trans-iso-mooney-rivlin",
            dict(c1=1, c2=0, c3=0, c4=0, c5=1, lam_max=1.1, kappa=1),
            np.eye(3),
        )
    rec = an.NeoHookean(mu=1.0, kappa=2.0)
    assert an.cauchy_stress("Neo_Hookean", rec, np.eye(3)).shape == (3, 3)
