"""Stress = derivative of the hand-written strain energy; objectivity; symmetry; batching."""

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


def _fd_piola(law, p, F, a0, vol, h=1e-4):
    """4th-order central differences of W(F) entry by entry (batched over all stencil points)."""
    steps = (-2, -1, 1, 2)
    weights = (1.0, -8.0, 8.0, -1.0)
    stack = []
    for i in range(3):
        for j in range(3):
            for s in steps:
                G = F.copy()
                G[i, j] += s * h
                stack.append(G)
    W = an.strain_energy(law, p, np.array(stack), a0, vol).reshape(3, 3, 4)
    return np.einsum("ijk,k->ij", W, np.array(weights)) / (12.0 * h)


def _sample(make_F, rng, kinks, name, n=40):
    """Random F and fibre directions, keeping the fibre stretch away from kinks."""
    Fs, a0s = [], []
    while len(Fs) < n:
        F = make_F(1, (0.2, 0.5)[len(Fs) % 2])[0]
        a0 = rng.standard_normal(3)
        a0 /= np.linalg.norm(a0)
        lam = np.linalg.norm(F @ a0) * np.linalg.det(F) ** (-1 / 3)
        if all(abs(lam - k) > 1e-2 for k in kinks[name]):
            Fs.append(F)
            a0s.append(a0)
    return Fs, a0s


def _branch_coverage(name, lams):
    lams = np.asarray(lams)
    if name.startswith("trans-iso"):
        return [np.any(lams < 1.0), np.any((lams > 1.0) & (lams < 1.1)), np.any(lams > 1.1)]
    if name == "blemker":
        x = lams / 1.05
        # (x < 0.6 is rare in this sample: the deterministic test below covers it)
        return [np.any((x > 0.6) & (x < 1.0)), np.any((x > 1.0) & (lams < 1.3)), np.any(lams > 1.3)]
    return [True]


@pytest.mark.parametrize("vol", ["log", "quadratic"])
@pytest.mark.parametrize("name", CASE_NAMES)
def test_piola_is_energy_derivative(name, vol, cases, kinks, make_F, rng):
    law, p = _law(name), cases[name]
    Fs, a0s = _sample(make_F, rng, kinks, name)
    lams = []
    for F, a0 in zip(Fs, a0s, strict=True):
        P = an.first_piola(law, p, F, a0, vol)
        P_fd = _fd_piola(law, p, F, a0, vol)
        assert np.linalg.norm(P - P_fd) <= 1e-6 * max(np.linalg.norm(P), 1e-3), (F, a0)
        lams.append(an.kinematics(F, a0).lam)
    assert all(_branch_coverage(name, lams)), "random sample missed a fibre-law branch"


@pytest.mark.parametrize("name", ["trans-iso-mooney-rivlin", "blemker"])
def test_piola_is_energy_derivative_fibre_branches(name, cases, kinks):
    """Deterministic states putting the fibre stretch in every branch, with shear."""
    law, p = _law(name), cases[name]
    targets = [0.9, 1.05, 1.2, 1.5] if name.startswith("trans") else [0.5, 0.8, 1.2, 1.45, 1.62]
    for lam in targets:
        assert all(abs(lam - k) > 1e-2 for k in kinks[name])
        J = 1.03
        F = np.diag([lam * J ** (1 / 3), (J / lam) ** 0.5, 1.0])
        F[2, 2] = J / np.linalg.det(F)
        F = F @ (np.eye(3) + np.array([[0, 0.1, 0.05], [0, 0, 0.2], [0, 0, 0]]))
        a0 = np.array([1.0, 0.0, 0.0])  # the shear factor leaves F a0 unchanged
        assert an.kinematics(F, a0).lam == pytest.approx(lam, rel=1e-14)
        P = an.first_piola(law, p, F, a0)
        assert np.linalg.norm(P - _fd_piola(law, p, F, a0, "log")) <= 1e-6 * np.linalg.norm(P)


@pytest.mark.parametrize("name", CASE_NAMES)
def test_objectivity_and_symmetry(name, cases, make_F, make_rotation, rng):
    law, p = _law(name), cases[name]
    for F in make_F(10):
        a0 = rng.standard_normal(3)
        Q = make_rotation()
        s = an.cauchy_stress(law, p, F, a0)
        s_rot = an.cauchy_stress(law, p, Q @ F, a0)
        scale = np.linalg.norm(s)
        np.testing.assert_allclose(s, s.T, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(s_rot, Q @ s @ Q.T, rtol=0, atol=1e-12 * scale)
        # first Piola rotates on the left only
        np.testing.assert_allclose(
            an.first_piola(law, p, Q @ F, a0), Q @ an.first_piola(law, p, F, a0), atol=1e-12 * scale
        )


@pytest.mark.parametrize("name", CASE_NAMES)
def test_material_symmetry(name, cases, make_F, rng):
    """Transverse isotropy about a0 (isotropy for the isotropic laws): sigma(F Q) = sigma(F)."""
    law, p = _law(name), cases[name]
    a0 = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    K = np.array([[0, -a0[2], a0[1]], [a0[2], 0, -a0[0]], [-a0[1], a0[0], 0]])
    for F, th in zip(make_F(5), rng.uniform(0, 2 * np.pi, 5), strict=True):
        Q = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K  # rotation about a0
        s = an.cauchy_stress(law, p, F, a0)
        np.testing.assert_allclose(
            an.cauchy_stress(law, p, F @ Q, a0), s, atol=1e-12 * np.linalg.norm(s)
        )
        # flipping the fibre sense changes nothing
        np.testing.assert_allclose(
            an.cauchy_stress(law, p, F, -a0), s, atol=1e-12 * np.linalg.norm(s)
        )


@pytest.mark.parametrize("name", CASE_NAMES)
def test_batched_equals_pointwise(name, cases, make_F):
    law, p = _law(name), cases[name]
    Fs = make_F(7).reshape(7, 3, 3)
    a0 = (0.0, 0.6, 0.8)
    batch = an.cauchy_stress(law, p, Fs, a0)
    Pb = an.first_piola(law, p, Fs, a0)
    Wb = an.strain_energy(law, p, Fs, a0)
    for k, F in enumerate(Fs):
        np.testing.assert_allclose(
            batch[k], an.cauchy_stress(law, p, F, a0), rtol=1e-14, atol=1e-14
        )
        np.testing.assert_allclose(Pb[k], an.first_piola(law, p, F, a0), rtol=1e-14, atol=1e-14)
        assert Wb[k] == pytest.approx(an.strain_energy(law, p, F, a0), rel=1e-14, abs=1e-15)


def test_piola_cauchy_relation(cases, make_F):
    p = cases["blemker"]
    for F in make_F(3):
        P = an.first_piola("blemker", p, F)
        s = an.cauchy_stress("blemker", p, F)
        np.testing.assert_allclose(P @ F.T / np.linalg.det(F), s, atol=1e-13 * np.linalg.norm(s))
