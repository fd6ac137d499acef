"""The inverse on the agonist-antagonist pair: Feldman's r and c for a wanted junction
position and joint stiffness (passive tissue off), against the 1D twin's closed form and the
3D model's own forward solves; a target out of reach ends at a named bound."""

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
    pair_commands_closed_form,
)
from lambdamuscle.muscle.lumped import LumpedMuscle, pair_equilibrium, pair_residual  # noqa: E402
from lambdamuscle.muscle.params import DFMParams  # noqa: E402

R0, C0 = 0.04, 0.06


def _twin(s, r, c):
    """x and stiffness (N/m) of the uncapped 1D pair without tissue."""
    ms = [LumpedMuscle(DFMParams(sigma_max=s.sigma_max, k=s.k_value, cap="none",
                                 lambda_star=lam), s.L0, s.width**2, lambda x: 0.0 * x)
          for lam in (1 + r - c, 1 - r - c)]
    x = pair_equilibrium(*ms)
    h = 1e-6
    return x, (pair_residual(*ms, x + h) - pair_residual(*ms, x - h)) / (2 * h) / s.L0


def test_closed_form_inverts_the_twin():
    s = AntagonistSettings(passive=False)
    x, k = _twin(s, R0, C0)
    r, c = pair_commands_closed_form(x, k, k=s.k_value, sigma_max=s.sigma_max,
                                     area=s.width**2, L0=s.L0)
    assert abs(r - R0) < 1e-12 and abs(c - C0) < 1e-9
    with pytest.raises(ValueError, match="stiffness"):
        pair_commands_closed_form(x, 1.0, k=s.k_value, sigma_max=s.sigma_max,
                                  area=s.width**2, L0=s.L0)


@pytest.fixture(scope="module")
def pair():
    s = AntagonistSettings(passive=False)
    pr, fe = pair_problem(s)
    return s, pr, fe


def _inverse(pr, fe, x, k, bounds=None, **opts):
    targets = [Target("junction.x", "displacement", "junction", 0, x),
               Target("junction.kx", "stiffness", "junction", 0, k)]
    return InverseProblem(pr, fe, feldman_controls("agonist", "antagonist", bounds=bounds),
                          targets, InverseOptions(**opts))


def test_inverse_recovers_r_and_c_of_a_3d_equilibrium(pair):
    """Targets from a 3D forward solve at (r0, c0): the inverse, started from other
    commands, returns r0, c0 to 1e-6 and the targets to 1e-9 relative."""
    s, pr, fe = pair
    probe = _inverse(pr, fe, 0.0, 1.0)
    x, k = probe.values([R0, C0])
    inv = _inverse(pr, fe, x, k)
    res = inv.solve([0.0, 0.02])
    assert res.converged and res.reached
    assert abs(res.controls["r"] - R0) < 1e-6 and abs(res.controls["c"] - C0) < 1e-6
    for name, want in (("junction.x", x), ("junction.kx", k)):
        assert abs(res.targets[name]["achieved"] - want) < 1e-9 * abs(want)
    assert res.cost["forward_solves"] >= 2 and res.cost["factorisations"] >= 2


def test_inverse_against_the_twin_closed_form():
    """Uncapped DFM, no tissue, started at rest (r = c = 0: no force and a zero Jacobian,
    from which the inverse moves into the muscles' active range). The 3D pair is not
    homogeneous near the junction (the stretched agonist is thinner than the shortened
    antagonist and the junction nodes are shared: a 3D effect over about a cross-section's
    width), so its equilibrium differs from the 1D twin's by ~1 % (the x_3d - x_1d that
    ``lambdamuscle antagonist`` reports). The inverse reaches the twin's targets in 3D to
    1e-9 with r, c within that gap of the closed form: measured r - r_1d = 1.0e-3 /
    6.2e-4 / 4.7e-4 / 3.8e-4 and c - c_1d = -5.4e-3 / -1.8e-3 / -3.8e-3 / -3.2e-3 with
    4 / 8 / 16 / 32 cells per muscle."""
    s = AntagonistSettings(passive=False)
    pr, fe = pair_problem(s, cap="none")
    x1, k1 = _twin(s, R0, C0)
    r, c = pair_commands_closed_form(x1, k1, k=s.k_value, sigma_max=s.sigma_max,
                                     area=s.width**2, L0=s.L0)
    assert abs(r - R0) < 1e-12 and abs(c - C0) < 1e-9
    inv = _inverse(pr, fe, x1 * s.L0, k1)
    res = inv.solve()
    assert res.reached
    for name, want in (("junction.x", x1 * s.L0), ("junction.kx", k1)):
        assert abs(res.targets[name]["achieved"] - want) < 1e-9 * abs(want)
    assert abs(res.controls["r"] - r) < 1.5e-3 and abs(res.controls["c"] - c) < 7e-3


def test_unreachable_target_names_the_active_bound(pair):
    s, pr, fe = pair
    inv = _inverse(pr, fe, 0.006, 200.0, bounds={"r": (-0.05, 0.05)})
    res = inv.solve()
    assert not res.reached
    assert res.active_bounds.get("r", "").startswith("upper")
    assert "out of reach" in res.message and "r at upper" in res.message
    assert np.isfinite(res.targets["junction.x"]["achieved"])


def test_failed_tangent_solve_ends_with_a_result(pair, monkeypatch):
    """A tangent that cannot be factorised (MUMPS, a singular K) ends the search as a
    result naming the controls, not a traceback."""
    s, pr, fe = pair
    inv = _inverse(pr, fe, 1e-3, 200.0)

    def broken(b, transpose=False):
        raise FloatingPointError("sensitivity: the linear solve with the tangent failed")

    monkeypatch.setattr(inv.sens, "solve", broken)
    res = inv.solve([0.0, 0.02])
    assert not res.converged and not res.reached
    assert "sensitivities failed" in res.message
