"""Command trajectories on the pair (both laws): the quasi-static inverse reaches the target
at every time, the dynamic run driven by the command ramps finishes, and what is written
(trajectory.csv, trajectory_dynamic.csv, trajectory.json, trajectory.png) reads back."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle.inverse.trajectory import run_trajectory
from lambdamuscle.modelfile import load_model
from lambdamuscle.modelfile.inverse_spec import ControlSpec, parse_inverse

EXAMPLES = Path(__file__).parents[2] / "examples"
DYNAMIC = ['analysis.type="dynamic"', "analysis.t_end=0.2", "analysis.dt=0.005",
           'analysis.scheme="backward-euler"', "analysis.density=1040.0",
           'analysis.initial_acceleration="zero"']
TIMES = [0.0, 0.05, 0.1, 0.15, 0.2]


def _run(tmp_path, file, control, peak):
    spec = parse_inverse({"targets": {"junction.x": 0.0}})
    spec.controls = [control]
    wanted = list(np.interp(TIMES, [0.0, 0.1, 0.2], [0.0, peak, peak]))
    res = run_trajectory(load_model(EXAMPLES / file), load_model(EXAMPLES / file, DYNAMIC),
                         spec, TIMES, {"junction.x": wanted}, tmp_path)
    assert all(res["reached"]) and res["dynamic"]["finished"]
    np.testing.assert_allclose(res["static"]["junction.x"], wanted, rtol=0, atol=1e-9 * abs(peak))
    with open(tmp_path / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["time"]) for r in rows] == TIMES
    np.testing.assert_allclose([float(r["junction.x_wanted"]) for r in rows], wanted)
    with open(tmp_path / "trajectory_dynamic.csv", newline="") as f:
        dyn = list(csv.DictReader(f))
    assert float(dyn[-1]["time"]) == pytest.approx(0.2)
    assert json.loads((tmp_path / "trajectory.json").read_text())["times"] == TIMES
    assert (tmp_path / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t = np.array([float(r["time"]) for r in dyn])
    x = np.array([float(r["junction.x_dynamic"]) for r in dyn])
    return res, np.max(np.abs(x - np.interp(t, TIMES, wanted)))


def test_dfm_trajectory_tracks_the_targets(tmp_path):
    """The DFM pair's reflex stiffness (hundreds of N/m, a period of ms) follows 0.1 s
    ramps closely."""
    res, lag = _run(tmp_path, "inverse_antagonist.toml", ControlSpec("r"), 1.2e-3)
    assert lag < 2e-5
    r = np.array(res["controls"]["r"])
    assert np.all(np.diff(r[:3]) > 0)


@pytest.mark.slow
def test_hill_trajectory_lags(tmp_path):
    """The Hill pair has little stiffness (no reflex) and f_V damping: the dynamic run lags
    far behind the quasi-static commands."""
    res, lag = _run(tmp_path, "inverse_antagonist_hill.toml", ControlSpec("agonist", 0.0, 1.0),
                    -2.0e-3)
    assert np.all(np.diff(res["commands"]["agonist"][:3]) > 0)
    assert lag > 5e-4
