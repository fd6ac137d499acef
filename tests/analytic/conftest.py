"""Shared parameter sets for the analytic-oracle tests (moderate, unit-free magnitudes)."""

import numpy as np
import pytest

CASES = {
    "neo-hookean": dict(mu=1.3, kappa=7.0),
    "mooney-rivlin": dict(c10=0.4, c01=0.15, c20=0.05, kappa=9.0),
    "trans-iso-mooney-rivlin": dict(
        c1=0.5, c2=0.2, c3=0.02, c4=8.0, c5=3.0, lam_max=1.1, kappa=10.0
    ),
    "trans-iso-c3-zero": dict(c1=0.5, c2=0.2, c3=0.0, c4=8.0, c5=3.0, lam_max=1.1, kappa=10.0),
    "blemker": dict(
        g1=0.3,
        g2=0.4,
        g3=0.1,
        p1=0.05,
        p2=6.6,
        lofl=1.05,
        lam_max=1.3,
        smax=3.0,
        activation=0.7,
        kappa=20.0,
    ),
}

# kinks of the fibre laws in the deviatoric fibre stretch (FD stencils must not straddle them)
KINKS = {
    "neo-hookean": [],
    "mooney-rivlin": [],
    "trans-iso-mooney-rivlin": [1.0, 1.1],
    "trans-iso-c3-zero": [1.0, 1.1],
    "blemker": [1.05, 1.3] + [f * 1.05 for f in (0.4, 0.6, 1.4, 1.6)],
}


def law_of(case: str) -> str:
    return "trans-iso-mooney-rivlin" if case.startswith("trans-iso") else case


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1.0
    return q


def random_F(rng, n, scale=0.3):
    out = []
    while len(out) < n:
        F = np.eye(3) + scale * rng.standard_normal((3, 3))
        if np.linalg.det(F) > 0.3:
            out.append(F)
    return np.array(out)


ALL_CASES = list(CASES)


@pytest.fixture
def cases():
    return CASES


@pytest.fixture
def kinks():
    return KINKS


@pytest.fixture
def make_F(rng):
    return lambda n, scale=0.3: random_F(rng, n, scale)


@pytest.fixture
def make_rotation(rng):
    return lambda: random_rotation(rng)
