"""Position and stiffness of the agonist-antagonist pair over an (r, c) grid
(``lambdamuscle.experiments.motor_tasks``): isometric and isotonic tasks, the Hill pair."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lambdamuscle.experiments.antagonist import lumped_pair
from lambdamuscle.experiments.motor_tasks import (
    COLUMNS,
    MotorTaskSettings,
    run_motor_tasks,
    write_motor_tasks,
)
from lambdamuscle.muscle import laws

RS = (-0.05, -0.02, 0.0, 0.03, 0.06)
CS = (0.0, 0.03, 0.06, 0.1, 0.15)


def test_equal_strength_pair_1d_is_isometric_in_c_and_isotonic_in_r():
    s = MotorTaskSettings(passive=False, rs=RS, cs=CS, dims=("1d",))
    rows, rec = run_motor_tasks(s)
    assert len(rows) == len(RS) * len(CS)
    for e in rec["per_r"]:
        # x = r for every c, to round-off
        assert e["max_abs_x_minus_r_1d"] < 4 * np.finfo(float).eps
        assert e["max_dx_over_c_1d"] < 4 * np.finfo(float).eps
        k = [e["stiffness_N_per_m_1d"][f"{c:g}"] for c in CS]
        assert np.all(np.diff(k) > 0.0)                         # co-activation stiffens
        assert e["stiffness_ratio_1d"] == pytest.approx(k[-1] / k[0], rel=1e-15)
        assert e["stiffness_ratio_1d"] > 1.4
    for e in rec["per_c"]:
        assert e["dx_dr_1d"] == pytest.approx(1.0, rel=1e-12)  # x follows r
        if e["c"] > 0.0:        # at c = 0 both muscles sit at their thresholds: no tension
            # at the same tension, up to the maximum-voluntary cap sigma_max f_L(1 +- r)
            assert e["tension_relative_spread_1d"] < 1e-4
        assert e["total_activation"] == 2.0 * e["c"]


def test_passive_tissue_pulls_the_position_towards_the_centre():
    s = MotorTaskSettings(passive=True, rs=(0.03,), cs=(0.03, 0.1), dims=("1d",))
    rows, rec = run_motor_tasks(s)
    xs = [row["x"] for row in rows]
    assert all(0.0 < x < 0.03 for x in xs)
    # stiffer (more co-activation): the tissue moves x less
    assert xs[1] > xs[0]
    assert rec["per_r"][0]["max_dx_over_c_1d"] == pytest.approx(xs[1] - xs[0], rel=1e-14)


@pytest.mark.parametrize("passive", [False, True])
def test_hill_pair_matches_position_and_needs_a_reflex_gain_for_the_stiffness(passive):
    """The Hill activations reported put the Hill pair in equilibrium at the DFM's x with the
    DFM's tensions; at constant activation its stiffness is the passive one plus a term set by
    x alone (no co-activation dependence); with a(lam) = a_i + g (lam - lam_i) and the
    reported g it has the DFM's stiffness (central difference of the pair force)."""
    s = MotorTaskSettings(passive=passive, rs=(0.04,), cs=(0.03, 0.09), dims=("1d",))
    rows, _ = run_motor_tasks(s)
    a = s.pair(0.04, 0.03)
    ag, an = lumped_pair(a)
    A0, L0, sm = ag.area, a.L0, ag.params.sigma_max
    k_const = []
    for row in rows:
        x, g = row["x"], row["hill_reflex_gain_needed"]
        a_ag, a_an = row["hill_activation_agonist"], row["hill_activation_antagonist"]
        assert row["hill_activations_feasible"]
        assert row["hill_same_x_and_stiffness_determinant"] == pytest.approx(0.0, abs=1e-12)

        def P(lam):
            return float(ag.passive_stress(lam))

        def force(lam, a_i, lam_i, gain):
            act = a_i + gain * (lam - lam_i)
            return A0 * (sm * act * float(laws.force_length(lam)) + P(lam))

        def net(xx, gain, x=x, a_ag=a_ag, a_an=a_an):
            return (force(1 + xx, a_ag, 1 + x, gain)
                    - force(1 - xx, a_an, 1 - x, gain))

        # equilibrium at x with the DFM's tension
        assert abs(net(x, 0.0)) < 1e-12 * row["agonist_force"]
        assert force(1 + x, a_ag, 1 + x, 0.0) == pytest.approx(row["agonist_force"],
                                                               rel=1e-12)
        h = 1e-6
        k0 = (net(x + h, 0.0) - net(x - h, 0.0)) / (2 * h) / L0
        assert k0 == pytest.approx(row["hill_stiffness_constant_activation_N_per_m"],
                                   rel=1e-6, abs=1e-6)
        kg = (net(x + h, g) - net(x - h, g)) / (2 * h) / L0
        assert kg == pytest.approx(row["stiffness"], rel=1e-6)
        k_const.append(k0)
        assert g > 0.0
    if not passive:
        np.testing.assert_allclose(k_const, 0.0, atol=1e-9)      # x = r: equal activations
    # tripling c changes the DFM's stiffness, not the constant-activation Hill stiffness
    # beyond what the position change causes
    assert rows[1]["stiffness"] > rows[0]["stiffness"]
    assert abs(k_const[1] - k_const[0]) < 0.05 * (rows[1]["stiffness"] - rows[0]["stiffness"])


def test_3d_pair_holds_x_near_r_and_stiffens_with_c():
    s = MotorTaskSettings(passive=False, rs=(0.04,), cs=(0.04, 0.1))
    rows, rec = run_motor_tasks(s)
    r3 = [row for row in rows if row["dim"] == "3d"]
    r1 = [row for row in rows if row["dim"] == "1d"]
    for a, b in zip(r3, r1, strict=True):
        assert a["x"] == pytest.approx(0.04, rel=0.01)          # slender 3D pair: 1 % of r
        assert a["stiffness"] == pytest.approx(b["stiffness"], rel=0.02)
        assert a["agonist_force"] == pytest.approx(a["antagonist_force"], rel=1e-6)
        assert a["agonist_force"] == pytest.approx(b["agonist_force"], rel=0.02)
    e = rec["per_r"][0]
    assert e["stiffness_ratio_3d"] > 1.2
    assert e["max_dx_over_c_3d"] < 0.01 * 0.04


def test_outputs_read_back(tmp_path):
    s = MotorTaskSettings(passive=True, rs=(-0.03, 0.0, 0.03), cs=(0.02, 0.08), dims=("1d",))
    rec = write_motor_tasks(s, tmp_path)
    with open(tmp_path / "tasks.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == COLUMNS
    assert len(rows) == 6 and {r["dim"] for r in rows} == {"1d"}
    assert float(rows[0]["r"]) == -0.03 and float(rows[0]["c"]) == 0.02
    with open(tmp_path / "tasks_hill.csv", newline="") as fh:
        hill = list(csv.DictReader(fh))
    assert len(hill) == 6 and 0.0 < float(hill[0]["hill_activation_agonist"]) < 1.0
    data = json.loads((tmp_path / "tasks.json").read_text())
    assert [e["r"] for e in data["per_r"]] == [-0.03, 0.0, 0.03]
    assert {"max_dx_over_c_1d", "stiffness_ratio_1d", "hill"} <= set(data["per_r"][0])
    assert {"position_vs_c", "stiffness_vs_c", "position_vs_r", "claim"} <= set(
        data["figure"])
    assert data == json.loads(json.dumps(rec))
    import matplotlib.image

    img = matplotlib.image.imread(tmp_path / "tasks.png")
    assert img.shape[0] > 500 and img.std() > 0.05


def test_bad_grid_is_named():
    with pytest.raises(ValueError, match="c = -0.01 < 0"):
        MotorTaskSettings(cs=(-0.01, 0.05))
    with pytest.raises(ValueError, match="two c values"):
        MotorTaskSettings(cs=(0.05,))
    with pytest.raises(ValueError, match="dims"):
        MotorTaskSettings(dims=("2d",))
