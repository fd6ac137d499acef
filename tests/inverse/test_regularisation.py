"""Adjoint sensitivities equal the forward ones; the regularised inverse: a preferred
co-activation is met together with the position (a square system), and least total
activation gives a local minimum of the regularised misfit."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from pair_model import pair_problem  # noqa: E402

from lambdamuscle.experiments.antagonist import AntagonistSettings  # noqa: E402
from lambdamuscle.inverse import (  # noqa: E402
    InverseOptions,
    InverseProblem,
    Target,
    feldman_controls,
    muscle_control,
)
from lambdamuscle.inverse.solve import InverseError  # noqa: E402


@pytest.fixture(scope="module")
def pair():
    return pair_problem(AntagonistSettings(passive=True))


def _x(value=0.0):
    return [Target("junction.x", "displacement", "junction", 0, value)]


def test_adjoint_equals_forward(pair):
    pr, fe = pair
    controls = [muscle_control(n, fe[n]) for n in ("agonist", "antagonist")]
    fwd = InverseProblem(pr, fe, controls, _x(), InverseOptions(sensitivities="forward"))
    adj = InverseProblem(pr, fe, controls, _x(), InverseOptions(sensitivities="auto"))
    assert adj.adjoint and not fwd.adjoint
    th = [0.97, 0.93]
    Jf, Ja = fwd.value_jacobian(th), adj.value_jacobian(th)
    assert np.all(np.abs(Jf) > 0)
    np.testing.assert_allclose(Ja, Jf, rtol=1e-9)
    with pytest.raises(InverseError, match="displacement"):
        InverseProblem(pr, fe, controls,
                       [Target("j.kx", "stiffness", "junction", 0, 1.0)],
                       InverseOptions(sensitivities="adjoint"))


def test_preferred_coactivation_and_position_both_met(pair):
    pr, fe = pair
    inv = InverseProblem(pr, fe, feldman_controls("agonist", "antagonist"), _x(1e-3),
                         InverseOptions(regularisation="coactivation",
                                        preferred_coactivation=0.08))
    res = inv.solve()
    assert res.reached
    assert abs(res.controls["c"] - 0.08) < 1e-8
    assert abs(res.targets["junction.x"]["achieved"] - 1e-3) < 1e-12


def test_least_activation_is_a_local_minimum(pair):
    pr, fe = pair
    controls = [muscle_control(n, fe[n], 0.5, 1.2) for n in ("agonist", "antagonist")]
    inv = InverseProblem(pr, fe, controls, _x(5e-4),
                         InverseOptions(regularisation="activation",
                                        regularisation_weight=1e-4))
    res = inv.solve([0.9, 0.85])
    th = np.array([res.controls["agonist"], res.controls["antagonist"]])
    cost = 0.5 * np.sum(inv.residuals(th) ** 2)
    for d in ([1, 0], [0, 1], [1, 1], [1, -1]):
        for h in (1e-3, -1e-3):
            assert 0.5 * np.sum(inv.residuals(th + h * np.array(d)) ** 2) >= cost
    # the thresholds rise towards 1 (less activation) as far as the position allows
    assert np.all(th > 0.9)
