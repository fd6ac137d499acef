"""A single 3D element and its 1D twin agree when the passive tissue is negligible."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.experiments.material_test import run_material_test
from lambdamuscle.materials.isotropic import NeoHookean
from lambdamuscle.muscle.lumped import LumpedMuscle
from lambdamuscle.muscle.params import DFMParams, HillParams

STRETCH = [0.7, 0.9, 1.0, 1.1, 1.3]


@pytest.mark.parametrize("law", [
    DFMParams(sigma_max=1e5, k=3.36, lambda_star=0.85),
    DFMParams(sigma_max=1e5, c=112.0, l0=0.03, lambda_star=0.95, cap="none"),
    HillParams(sigma_max=1e5, activation=0.7),
])
def test_single_element_matches_lumped_muscle(law):
    matrix = NeoHookean(mu=1e-2, kappa=1e12)  # negligible passive tissue
    rows = run_material_test(matrix, "uniaxial", STRETCH, active=law)
    fe = np.array([r.P[0, 0] for r in rows])
    twin = LumpedMuscle(law, L0=1e-3, area=1e-6).static_stress(np.array(STRETCH))
    np.testing.assert_allclose(fe, twin, rtol=1e-5, atol=0.05)  # matrix: |P| < 0.02 Pa
