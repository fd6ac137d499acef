"""The agonist-antagonist pair: 3D against its 1D twin, signs of R and C, the command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lambdamuscle.experiments.antagonist import (
    AntagonistSettings,
    lumped_pair,
    run_antagonist_1d,
    run_antagonist_3d,
)


def test_symmetric_pair_stays_centred():
    s = AntagonistSettings(r=0.0, c=0.1, cells_per_muscle=4)
    assert abs(run_antagonist_3d(s)["x_3d"]) < 1e-9


def test_reciprocal_command_lengthens_agonist_and_matches_1d():
    s = AntagonistSettings(r=0.05, c=0.05, passive=False)
    x3 = run_antagonist_3d(s)["x_3d"]
    x1 = run_antagonist_1d(s)["x_1d"]
    assert x3 > 0.0 and x1 > 0.0
    # the two muscles of different lateral contraction meet at the junction: a short 3D
    # transition zone that shrinks with the slenderness (width / L0 = 0.1 here)
    assert x3 == pytest.approx(x1, rel=0.03)


def test_stronger_agonist_shortens_it():
    weak = run_antagonist_3d(AntagonistSettings(r=0.05, c=0.05, cells_per_muscle=4))["x_3d"]
    strong = run_antagonist_3d(AntagonistSettings(r=0.05, c=0.05, strength_ratio=3.0,
                                                  cells_per_muscle=4))["x_3d"]
    assert strong < weak


def test_command_prints_json():
    exe = Path(sys.executable).parent / "lambdamuscle"
    proc = subprocess.run([str(exe), "antagonist", "--r", "0.03", "--c", "0.02", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert {"x_3d", "x_1d", "stiffness_3d_N_per_m", "stiffness_1d_N_per_m"} <= set(data)
    assert data["stiffness_3d_N_per_m"] > 0 and data["stiffness_1d_N_per_m"] > 0
    assert data["x_3d"] > 0


def test_stiffness_from_the_tangent_matches_a_finite_difference_of_equilibria():
    """K_3d (one tangent solve at the equilibrium) against two equilibria with the junction
    pushed by +-dF: K = 2 dF / (L0 (x(+dF) - x(-dF)))."""
    base = {"r": 0.04, "c": 0.06, "cells_per_muscle": 4}
    k3 = run_antagonist_3d(AntagonistSettings(**base))["stiffness_3d_N_per_m"]
    dF = 2e-3                                                # N (the muscles pull ~0.2 N)
    xp = run_antagonist_3d(AntagonistSettings(**base, junction_force=dF))["x_3d"]
    xm = run_antagonist_3d(AntagonistSettings(**base, junction_force=-dF))["x_3d"]
    k_fd = 2.0 * dF / ((xp - xm) * 0.03)
    assert xp > xm
    assert k3 == pytest.approx(k_fd, rel=1e-4)


def test_stiffness_1d_is_the_closed_form_and_3d_is_near_it():
    s = AntagonistSettings(r=0.05, c=0.08, passive=False, width=0.0015, cells_per_muscle=16,
                           newton={"atol": 1e-9})
    k1 = run_antagonist_1d(s)["stiffness_1d_N_per_m"]
    # no passive, x = r: both muscles at A = c on the smooth cap
    from lambdamuscle.muscle.lumped import pair_stiffness

    ag, an = lumped_pair(s)
    assert k1 == pytest.approx(pair_stiffness(ag, an, 0.05, t=1.0, h=1e-7) / 0.03, rel=1e-6)
    out3 = run_antagonist_3d(s)
    assert out3["stiffness_3d_N_per_m"] == pytest.approx(k1, rel=0.01)
    # slender column (width / L0 = 0.05): the equal-strength pair holds x = r to 1 % in 3D
    assert out3["x_3d"] == pytest.approx(0.05, rel=0.01)
