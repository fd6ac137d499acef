"""Equilibrium sensitivities (fem.sensitivity) against central finite differences of fresh
equilibria, on the agonist-antagonist pair: displacement, reaction and joint stiffness with
respect to the DFM thresholds and the Hill activations; the same on 2 MPI ranks."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1]))

from pair_model import pair_problem  # noqa: E402

from lambdamuscle.experiments.antagonist import AntagonistSettings  # noqa: E402
from lambdamuscle.inverse.controls import muscle_control  # noqa: E402
from lambdamuscle.inverse.solve import InverseProblem  # noqa: E402
from lambdamuscle.inverse.targets import Target  # noqa: E402

POINTS = {"dfm": [0.97, 0.92], "hill": [0.20, 0.22]}
STEPS = {"dfm": 1e-6, "hill": 1e-6}


def derivatives(law: str) -> dict:
    """Exact and central-difference Jacobians of the targets at POINTS[law]."""
    s = AntagonistSettings(passive=True)
    pr, fe = pair_problem(s, law)
    targets = [Target("junction.x", "displacement", "junction", 0, 0.0),
               Target("wall.x", "reaction", "xmax", 0, 0.0),
               Target("junction.kx", "stiffness", "junction", 0, 1.0)]
    controls = [muscle_control(n, fe[n]) for n in ("agonist", "antagonist")]
    inv = InverseProblem(pr, fe, controls, targets)
    th = np.array(POINTS[law])
    vals = inv.values(th)
    J = inv.value_jacobian(th)
    h = STEPS[law]
    fd = np.zeros_like(J)
    for j in range(len(th)):
        e = np.zeros(len(th))
        e[j] = h
        fd[:, j] = (inv.values(th + e) - inv.values(th - e)) / (2 * h)
    return {"values": vals.tolist(), "exact": J.tolist(), "fd": fd.tolist()}


@pytest.mark.parametrize("law", ["dfm", "hill"])
def test_sensitivities_match_finite_differences(law):
    d = derivatives(law)
    J, fd = np.array(d["exact"]), np.array(d["fd"])
    assert np.all(np.abs(J) > 0)  # every target moves with every command
    np.testing.assert_allclose(J, fd, rtol=2e-6, atol=0)


@pytest.mark.slow
def test_two_ranks_match_one(tmp_path):
    from mpi_script import run_on_ranks

    one = derivatives("dfm")
    two = run_on_ranks(__file__, 2, tmp_path / "out.json")
    np.testing.assert_allclose(two["values"], one["values"], rtol=1e-9)
    np.testing.assert_allclose(two["exact"], one["exact"], rtol=1e-8)
    np.testing.assert_allclose(np.array(two["exact"]), np.array(two["fd"]), rtol=2e-6)


if __name__ == "__main__":
    from lambdamuscle._dolfinx import MPI

    out = derivatives("dfm")
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(out))
