"""The agonist-antagonist pair: 3D against its 1D twin, signs of R and C, the command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lambdamuscle.experiments.antagonist import (
    AntagonistSettings,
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
    assert {"x_3d", "x_1d"} <= set(data)
    assert data["x_3d"] > 0
