"""Uniaxial / equibiaxial homogeneous tests and the incompressible limit."""

import math

import numpy as np
import pytest

from lambdamuscle import analytic as an

CASE_NAMES = [
    "neo-hookean",
    "mooney-rivlin",
    "trans-iso-mooney-rivlin",
    "trans-iso-c3-zero",
    "blemker",
]


def _law(name):
    return "trans-iso-mooney-rivlin" if name.startswith("trans-iso") else name


@pytest.mark.parametrize("vol", ["log", "quadratic"])
@pytest.mark.parametrize("name", CASE_NAMES)
def test_uniaxial_is_traction_free_laterally(name, vol, cases):
    law, p = _law(name), cases[name]
    lams = np.array([0.7, 0.95, 1.0, 1.08, 1.2, 1.5])
    r = an.uniaxial(law, p, lams, vol)
    assert r.sigma.shape == (6, 3, 3)
    scale = np.max(np.abs(r.sigma)) + 1e-300
    np.testing.assert_allclose(r.sigma[:, 1, 1], 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(r.sigma[:, 2, 2], 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(r.J, lams * r.lateral**2, rtol=1e-14)
    np.testing.assert_allclose(r.P11, r.lateral**2 * r.sigma11, rtol=1e-13)  # P11 = t2 t3 s11
    np.testing.assert_allclose(r.sigma11, r.sigma[:, 0, 0])
    for k, lam in enumerate(lams):  # vectorised == scalar calls
        rs = an.uniaxial(law, p, float(lam), vol)
        assert isinstance(rs.P11, float)
        assert abs(rs.P11 - r.P11[k]) <= 1e-13 * abs(r.P11[k]) + 1e-15
        assert rs.lateral == pytest.approx(r.lateral[k], rel=1e-13)


def test_neo_hookean_small_strain_moduli():
    mu, kappa = 1.3, 7.0
    eps = 1e-6
    r = an.uniaxial("neo-hookean", dict(mu=mu, kappa=kappa), 1 + eps)
    E = 9 * kappa * mu / (3 * kappa + mu)
    nu = (3 * kappa - 2 * mu) / (2 * (3 * kappa + mu))
    assert r.P11 / eps == pytest.approx(E, rel=1e-5)
    assert (1 - r.lateral) / eps == pytest.approx(nu, rel=1e-5)


@pytest.mark.parametrize("name", CASE_NAMES)
def test_incompressible_limit(name, cases):
    """Finite-kappa uniaxial P11 -> incompressible closed form, error ~ 1/kappa."""
    law, p = _law(name), dict(cases[name])
    lams = np.array([0.85, 1.04, 1.15, 1.4])
    exact = an.uniaxial_incompressible(law, {k: v for k, v in p.items() if k != "kappa"}, lams)
    np.testing.assert_allclose(exact.lateral, lams**-0.5)
    errs = []
    for kappa in (1e3, 1e4, 1e5):
        r = an.uniaxial(law, {**p, "kappa": kappa}, lams)
        errs.append(np.abs(r.P11 - exact.P11))
    errs = np.array(errs)
    scale = np.max(np.abs(exact.P11))
    assert np.all(errs[2] < 1e-4 * scale)
    ratio = errs[1] / errs[2]
    mask = errs[2] > 1e-12 * scale
    assert np.all((ratio[mask] > 8.5) & (ratio[mask] < 11.5)), ratio
    assert np.all(errs[0][mask] / errs[1][mask] > 8.0)


def test_incompressible_closed_forms():
    lam = np.array([0.8, 1.3])
    nh = an.uniaxial_incompressible("neo-hookean", dict(mu=2.0), lam)
    np.testing.assert_allclose(nh.P11, 2.0 * (lam - lam**-2), rtol=1e-14)
    mr = an.uniaxial_incompressible("mooney-rivlin", dict(c10=0.4, c01=0.15), lam)
    np.testing.assert_allclose(mr.P11, 2 * (lam - lam**-2) * (0.4 + 0.15 / lam), rtol=1e-14)
    r = an.uniaxial_incompressible("neo-hookean", dict(mu=2.0), 1.3)
    assert isinstance(r.P11, float) and r.J == 1.0


def test_blemker_uniaxial_matrix_is_stress_free_along_fibres(cases):
    """omega = 1 and B1 = 0 under uniaxial fibre stretch: with g3 = 0, activation 0 and
    lambda~ <= lofl there is no stress at all (FEBio's 'zero-stress problem' that g3 fixes)."""
    p = {**cases["blemker"], "g3": 0.0, "activation": 0.0}
    r = an.uniaxial("blemker", p, [0.8, 1.0, 1.04])
    np.testing.assert_allclose(r.P11, 0.0, atol=1e-14)
    np.testing.assert_allclose(r.J, 1.0, atol=1e-14)
    # g3 > 0 gives sigma11 = (9/2) g3 ln(lam) in the incompressible limit
    q = {**p, "g3": 0.2}
    r = an.uniaxial_incompressible("blemker", q, 0.9)
    assert r.sigma11 == pytest.approx(4.5 * 0.2 * math.log(0.9), rel=1e-14)


@pytest.mark.parametrize("vol", ["log", "quadratic"])
@pytest.mark.parametrize("name", CASE_NAMES)
def test_equibiaxial(name, vol, cases):
    law, p = _law(name), cases[name]
    lams = np.array([0.9, 1.05, 1.2])
    r = an.equibiaxial(law, p, lams, vol)
    scale = np.max(np.abs(r.sigma))
    np.testing.assert_allclose(r.sigma[:, 2, 2], 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(r.J, lams**2 * r.lateral, rtol=1e-14)
    np.testing.assert_allclose(r.P11, lams * r.lateral * r.sigma11, rtol=1e-13)
    np.testing.assert_allclose(r.P22, lams * r.lateral * r.sigma22, rtol=1e-13)
    if name in ("neo-hookean", "mooney-rivlin"):
        np.testing.assert_allclose(r.P11, r.P22, rtol=1e-12)


def test_equibiaxial_incompressible_limit():
    """Incompressible equibiaxial: P11 = 2 (l - l^-5)(c10 + c01 l^2) (NH: c10 = mu/2)."""
    lams = np.array([1.1, 1.3])
    c10, c01 = 0.4, 0.15
    exact = 2 * (lams - lams**-5) * (c10 + c01 * lams**2)
    r = an.equibiaxial("mooney-rivlin", dict(c10=c10, c01=c01, kappa=1e6), lams)
    np.testing.assert_allclose(r.P11, exact, rtol=1e-5)
    np.testing.assert_allclose(r.lateral, lams**-2, rtol=1e-5)


def test_fibre_laws_anisotropic_in_equibiaxial(cases):
    r = an.equibiaxial("trans-iso-mooney-rivlin", cases["trans-iso-mooney-rivlin"], 1.15)
    assert r.P11 > r.P22 > 0.0
