"""The active fibre laws of ``lambdamuscle.muscle.laws`` (NumPy ops) against hand-written
closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lambdamuscle.muscle import laws


def blemker_by_hand(x: float) -> float:
    if x <= 0.4 or x >= 1.6:
        return 0.0
    if x <= 0.6:
        return 9.0 * (x - 0.4) ** 2
    if x < 1.4:
        return 1.0 - 4.0 * (1.0 - x) ** 2
    return 9.0 * (x - 1.6) ** 2


@pytest.mark.parametrize(("x", "expected"), [
    (0.4, 0.0), (0.5, 0.09), (0.6, 0.36), (1.0, 1.0), (1.4, 0.36), (1.5, 0.09), (1.6, 0.0),
    (0.3, 0.0), (1.7, 0.0), (0.8, 0.84), (1.2, 0.84),
])
def test_blemker_force_length_values(x, expected):
    assert float(laws.force_length_blemker(np.float64(x))) == pytest.approx(expected, abs=1e-14)
    assert float(laws.force_length(np.float64(x), "blemker")) == pytest.approx(expected,
                                                                              abs=1e-14)


def test_blemker_force_length_continuous_and_matches_hand_form():
    for knot in (0.4, 0.6, 1.4, 1.6):
        left = float(laws.force_length_blemker(np.float64(knot - 1e-9)))
        right = float(laws.force_length_blemker(np.float64(knot + 1e-9)))
        assert abs(left - right) < 1e-7, knot
    x = np.linspace(0.0, 2.0, 2001)
    f = laws.force_length_blemker(x)
    np.testing.assert_allclose(f, [blemker_by_hand(v) for v in x], atol=1e-14)
    assert np.max(np.abs(np.diff(f))) < 5e-3           # no jump anywhere on the grid
    assert np.all(f >= 0.0) and np.max(f) == 1.0


def test_gaussian_force_length():
    x = np.array([0.5, 0.8, 1.0, 1.3, 2.0])
    for gamma in (0.45, 0.2):
        expected = [math.exp(-((v - 1.0) ** 2) / gamma) for v in x]
        np.testing.assert_allclose(laws.force_length_gaussian(x, gamma), expected, rtol=1e-14)
        np.testing.assert_allclose(laws.force_length(x, "gaussian", gamma), expected,
                                   rtol=1e-14)
    with pytest.raises(ValueError, match="force_length"):
        laws.force_length(x, "parabolic")


def test_thelen_force_velocity():
    af, flen = 0.25, 1.4
    fv = laws.force_velocity_thelen
    assert float(fv(np.float64(0.0), af, flen)) == 1.0
    assert float(fv(np.float64(-1.0), af, flen)) == 0.0
    assert float(fv(np.float64(-3.0), af, flen)) == 0.0          # no negative force
    assert float(fv(np.float64(1e9), af, flen)) == pytest.approx(flen, rel=1e-8)
    # hand forms of both branches
    c = 2.0 + 2.0 / af
    for v in (-0.7, -0.3, -0.05):
        assert float(fv(np.float64(v), af, flen)) == pytest.approx((1 + v) / (1 - v / af),
                                                                   rel=1e-14)
    for v in (0.05, 0.3, 2.0):
        expected = (flen - 1 + c * v * flen) / (flen - 1 + c * v)
        assert float(fv(np.float64(v), af, flen)) == pytest.approx(expected, rel=1e-14)
    # continuity at 0 and monotone increase
    assert abs(float(fv(np.float64(1e-10))) - float(fv(np.float64(-1e-10)))) < 1e-8
    v = np.linspace(-1.0, 5.0, 601)
    with np.errstate(divide="raise"):      # no branch divides by zero
        f = fv(v, af, flen)
    assert np.all(np.diff(f) > 0.0) and np.all(f < flen)


def test_dfm_raw_stress_and_activation():
    assert float(laws.dfm_raw_stress(np.float64(0.0), 3e4, 5.0)) == 0.0
    A = np.array([0.01, 0.1, 0.2, 0.5])
    s = laws.dfm_raw_stress(A, 3e4, 5.0)
    np.testing.assert_allclose(s + 3e4, 3e4 * np.exp(5.0 * A), rtol=1e-14)
    # exponential growth: equal steps of A multiply (s + sigma_max) by the same factor
    s2 = laws.dfm_raw_stress(np.array([0.1, 0.2, 0.3]), 1.0, 4.0) + 1.0
    assert s2[1] / s2[0] == pytest.approx(s2[2] / s2[1], rel=1e-13)
    assert s2[1] / s2[0] == pytest.approx(math.exp(0.4), rel=1e-13)
    # A = [lam_d - lambda* + mu lamdot_d]^+
    assert float(laws.dfm_activation(np.float64(1.1), 1.0, 0.5, 0.1)) == pytest.approx(0.15)
    assert float(laws.dfm_activation(np.float64(0.9), 1.0, 0.5, 0.1)) == 0.0
    assert float(laws.dfm_activation(np.float64(1.05), 1.0, -1.0, 0.1)) == 0.0


@pytest.mark.parametrize("n", [4.0, 16.0])
def test_smooth_cap_limits(n):
    cap = 2.5e4
    sc = laws.smooth_cap
    assert float(sc(np.float64(0.0), cap, n)) == 0.0
    small = 1e-3 * cap
    assert float(sc(np.float64(small), cap, n)) == pytest.approx(small, rel=1e-10)
    assert float(sc(np.float64(1e4 * cap), cap, n)) == pytest.approx(cap, rel=1e-12)
    s = np.concatenate([[0.0], np.geomspace(1e-6, 1e6, 400)]) * cap
    out = sc(s, cap, n)
    # never above the cap nor above s (up to one rounding of the power and root)
    ulp = 4.0 * np.finfo(float).eps
    assert np.all(out <= cap * (1.0 + ulp)) and np.all(out <= s * (1.0 + ulp))
    assert np.all(np.diff(out) >= -ulp * cap)               # monotone (to rounding) in s
    assert np.all(np.diff(out[s < 3.0 * cap]) > 0.0)        # strictly, until it saturates
    # at s = cap the smooth min is cap / 2^(1/n)
    assert float(sc(np.float64(cap), cap, n)) == pytest.approx(cap / 2 ** (1 / n), rel=1e-14)
    # eps keeps 0 / 0 away when both vanish
    assert float(sc(np.float64(0.0), 0.0, n, 1e-6)) == 0.0


@pytest.mark.parametrize("n", [4.0, 16.0])
def test_smooth_cap_derivative(n):
    """Central differences against d/ds [s M D^(-1/n)] = M D^(-1/n) (M^n + eps^n) / D,
    D = s^n + M^n + eps^n: finite (also at s = 0), positive, and consistent."""
    M, eps = 1.0, 1e-9

    def exact(s):
        D = s**n + M**n + eps**n
        return M * D ** (-1.0 / n) * (M**n + eps**n) / D

    for s in np.concatenate([np.geomspace(1e-4, 1e2, 60), [0.5, 0.99, 1.0, 1.01, 2.0]]):
        h = 1e-6 * max(s, 1e-3)
        fd = (laws.smooth_cap(s + h, M, n, eps) - laws.smooth_cap(s - h, M, n, eps)) / (2 * h)
        assert np.isfinite(fd) and fd >= 0.0
        if s < 3.0:
            assert fd > 0.0
        assert fd == pytest.approx(exact(s), rel=1e-5, abs=1e-9)
    h = 1e-7
    one_sided = (laws.smooth_cap(h, M, n, eps) - laws.smooth_cap(0.0, M, n, eps)) / h
    assert np.isfinite(one_sided) and one_sided == pytest.approx(1.0, rel=1e-6)


def test_mvc_and_hill_stress():
    lam = np.array([0.7, 1.0, 1.1, 1.3])
    lofl = 1.1
    fl = np.array([blemker_by_hand(v / lofl) for v in lam])
    np.testing.assert_allclose(laws.mvc_stress(lam, 2e5, lofl), 2e5 * fl / lofl, rtol=1e-14)
    np.testing.assert_allclose(laws.hill_stress(lam, 0.4, 2e5, lofl, 0.8),
                               2e5 * 0.4 * fl * 0.8 / lofl, rtol=1e-14)


def test_thelen_force_velocity_no_division_by_zero():
    with np.errstate(divide="raise", invalid="raise"):
        laws.force_velocity_thelen(np.float64(0.25), af=0.25)
