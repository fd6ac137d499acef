"""Every law in the FE solver against the independent closed-form homogeneous solutions
(lambdamuscle.analytic, hand-derived NumPy), to 1e-6 relative: the Q1/P0 single cube
represents homogeneous states exactly, so only the laws are compared."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle import analytic
from lambdamuscle.experiments.material_test import run_material_test
from lambdamuscle.materials import make_material

PARAMS = {
    "neo-hookean": dict(mu=1e3, kappa=1e6),
    "mooney-rivlin": dict(c10=2500.0, c01=400.0, c20=1175.0, kappa=5e6),
    "trans-iso-mooney-rivlin": dict(c1=1e3, c2=150.0, c3=300.0, c4=9.0, c5=3e4, lam_max=1.3,
                                    kappa=1e7),
    "trans-iso-mooney-rivlin/c3=0": dict(c1=1e3, c2=150.0, c3=0.0, c4=9.0, c5=3e4, lam_max=1.3,
                                         kappa=1e7),
    "blemker": dict(g1=500.0, g2=800.0, g3=50.0, kappa=1e7, p1=0.05, p2=6.6, lofl=1.0,
                    lam_max=1.4, smax=3e5, activation=0.6),
}
STRETCHES = [0.7, 0.9, 1.1, 1.35, 1.6]
SHEARS = [0.1, 0.5, 1.0]


def _law(key):
    return key.split("/")[0]


def _close(fe, ref, scale):
    fe, ref = np.asarray(fe), np.asarray(ref)
    return np.abs(fe - ref) <= 1e-6 * np.maximum(np.abs(ref), scale)


@pytest.mark.parametrize("key", list(PARAMS))
def test_uniaxial(key):
    law, prm = _law(key), PARAMS[key]
    rows = run_material_test(make_material(law, **prm), "uniaxial", STRETCHES)
    ref = analytic.uniaxial(law, prm, np.array(STRETCHES))
    P = np.array([r.P[0, 0] for r in rows])
    s = np.array([r.sigma[0, 0] for r in rows])
    J = np.array([r.J for r in rows])
    scale = 1e-3 * np.abs(ref.P11).max()
    assert np.all(_close(P, ref.P11, scale)), (P, ref.P11)
    assert np.all(_close(s, ref.sigma11, scale)), (s, ref.sigma11)
    np.testing.assert_allclose(J, ref.J, rtol=1e-9)
    # lateral faces traction-free
    for r in rows:
        assert abs(r.sigma[1, 1]) < 1e-6 * scale * 1e3 and abs(r.sigma[2, 2]) < 1e-6 * scale * 1e3


@pytest.mark.parametrize("key", list(PARAMS))
def test_simple_shear(key):
    law, prm = _law(key), PARAMS[key]
    rows = run_material_test(make_material(law, **prm), "simple-shear", SHEARS)
    for r, g in zip(rows, SHEARS, strict=True):
        ref = analytic.simple_shear(law, prm, g)
        scale = 1e-3 * np.abs(ref.sigma).max()
        assert np.all(_close(r.sigma, ref.sigma, scale)), (g, r.sigma, ref.sigma)
        assert np.all(_close(r.P, ref.P, scale)), (g, r.P, ref.P)


@pytest.mark.parametrize("key", ["neo-hookean", "mooney-rivlin", "blemker"])
def test_equibiaxial(key):
    law, prm = _law(key), PARAMS[key]
    levels = [0.9, 1.2, 1.4]
    rows = run_material_test(make_material(law, **prm), "equibiaxial", levels)
    ref = analytic.equibiaxial(law, prm, np.array(levels))
    P = np.array([r.P[0, 0] for r in rows])
    scale = 1e-3 * np.abs(ref.P11).max()
    assert np.all(_close(P, ref.P11, scale)), (P, ref.P11)
    np.testing.assert_allclose([r.J for r in rows], ref.J, rtol=1e-9)


def test_quadratic_volumetric_law():
    prm = dict(mu=1e3, kappa=1e5, volumetric="quadratic")
    rows = run_material_test(make_material("neo-hookean", **prm), "uniaxial", [0.8, 1.3])
    ref = analytic.uniaxial("neo-hookean", dict(mu=1e3, kappa=1e5), np.array([0.8, 1.3]),
                            volumetric="quadratic")
    np.testing.assert_allclose([r.P[0, 0] for r in rows], ref.P11, rtol=1e-6)
    np.testing.assert_allclose([r.J for r in rows], ref.J, rtol=1e-9)


@pytest.mark.parametrize("cell_type", ["tetra", "tetra10"])
def test_tetrahedra_are_exact_too(cell_type):
    prm = PARAMS["mooney-rivlin"]
    rows = run_material_test(make_material("mooney-rivlin", **prm), "uniaxial", [0.8, 1.4],
                             cell_type=cell_type, cells_per_edge=2)
    ref = analytic.uniaxial("mooney-rivlin", prm, np.array([0.8, 1.4]))
    np.testing.assert_allclose([r.P[0, 0] for r in rows], ref.P11, rtol=1e-6)


@pytest.mark.parametrize("law", ["neo-hookean", "mooney-rivlin"])
def test_incompressible_limit(law):
    """With kappa = 1e4 x shear modulus the FE result is the incompressible closed form to
    O(mu/kappa)."""
    prm = dict(PARAMS[law])
    mat = make_material(law, **prm)
    prm["kappa"] = 1e4 * mat.shear_modulus()
    rows = run_material_test(make_material(law, **prm), "uniaxial", [0.8, 1.5])
    ref = analytic.uniaxial_incompressible(law, {k: v for k, v in prm.items() if k != "kappa"},
                                           np.array([0.8, 1.5]))
    np.testing.assert_allclose([r.P[0, 0] for r in rows], ref.P11, rtol=1e-3)
