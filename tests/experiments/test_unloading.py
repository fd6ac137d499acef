"""The unloading experiment (``lambdamuscle.experiments.unloading``): DFM equilibria on the
invariant characteristic, the (k, lambda*) fit, Hill at constant activation, the outputs."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle.experiments.unloading import (
    UnloadingSettings,
    run_unloading,
    write_unloading,
)

C10, C20 = 2500.0, 1175.0


def mooney_rivlin_P11(lam):
    """Incompressible uniaxial P11 of c10 (I1 - 3) + c20 (I1 - 3)^2, by hand."""
    I1 = lam**2 + 2.0 / lam
    return 2.0 * (lam - lam**-2) * (C10 + 2.0 * C20 * (I1 - 3.0))


def ic(s: UnloadingSettings, lam: float) -> float:
    """Feldman's IC by hand: A0 (sigma_max (exp(k (lam - lambda*)) - 1) + P)."""
    P = mooney_rivlin_P11(lam) if s.passive else 0.0
    return s.area * (s.sigma_max * (math.exp(s.k_value * (lam - s.lambda_star)) - 1.0) + P)


def blemker_fl(x):
    return 1.0 - 4.0 * (1.0 - x) ** 2 if 0.6 < x < 1.4 else 9.0 * (x - 0.4) ** 2


@pytest.mark.parametrize("passive", [False, True])
def test_1d_dfm_equilibria_lie_on_the_ic_and_the_fit_recovers_k_and_lambda_star(passive):
    s = UnloadingSettings(models=("dfm",), dims=("1d",), passive=passive, levels=4,
                          t_after_1d=2.0, dt_1d=2e-3)
    rec, transients = run_unloading(s)
    assert s.initial_load() == pytest.approx(ic(s, s.initial_stretch), rel=1e-14)
    loads = [row["load_N"] for row in rec["levels"]]
    np.testing.assert_allclose(loads, [s.initial_load() * f for f in (0.8, 0.6, 0.4, 0.2)],
                               rtol=1e-14)
    stretches = []
    for row in rec["levels"]:
        lam, force = row["dfm_1d"]["stretch"], row["dfm_1d"]["force_N"]
        stretches.append(lam)
        assert abs(force - ic(s, lam)) < 1e-8 * row["load_N"]       # on the IC
        assert abs(force - row["load_N"]) < 1e-8 * row["load_N"]    # holding the new load
    assert np.all(np.diff(stretches) < 0.0) and stretches[-1] > s.lambda_star
    assert rec["dfm_1d_fit_k"] == pytest.approx(s.k_value, rel=1e-6)
    assert rec["dfm_1d_fit_lambda_star"] == pytest.approx(s.lambda_star, rel=1e-6)
    assert rec["dfm_3d_fit_k"] is None


def test_1d_dfm_force_holds_for_one_reflex_delay_then_overshoots_and_settles():
    s = UnloadingSettings(models=("dfm",), dims=("1d",), passive=False, levels=1,
                          t_after_1d=2.0)
    _, (t,) = run_unloading(s)
    F0 = s.initial_load()
    before = t.times < -1e-12
    assert np.all(t.stretch[before] == s.initial_stretch)
    within = (t.times >= 0.0) & (t.times < s.delay - 1e-9)
    assert np.all(np.abs(t.force[within] - F0) < 1e-12 * F0)   # the reflex has not acted
    lam_end = t.stretch[-1]
    assert t.stretch.min() < lam_end - 1e-3                      # shortens past, comes back
    assert abs(t.force[-1] - F0 / 2) < 1e-8 * F0


def test_1d_hill_at_constant_activation_follows_its_force_length_curve():
    s = UnloadingSettings(dims=("1d",), passive=False, levels=3, dt_1d=2e-3)
    rec, _ = run_unloading(s)
    a0 = rec["hill_initial_activation"]
    # a0 holds the initial load at the initial stretch
    assert s.area * a0 * s.sigma_max * blemker_fl(s.initial_stretch) == pytest.approx(
        s.initial_load(), rel=1e-14)
    for row in rec["levels"]:
        lam_h, f_h = row["hill_1d"]["stretch"], row["hill_1d"]["force_N"]
        lam_d = row["dfm_1d"]["stretch"]
        Fi = row["load_N"]
        # Hill is soft near its optimal length: it settles slowly (3 s: to ~2e-4)
        assert abs(f_h - Fi) < 1e-3 * Fi
        assert abs(s.area * a0 * s.sigma_max * blemker_fl(lam_h) - Fi) < 1e-3 * Fi
        assert lam_h < lam_d - 0.02                                # not where the DFM lands
        # the matching activation: Hill at a_i holds F_i at the DFM's stretch
        a_i = row["hill_matching_activation_1d"]
        assert s.area * a_i * s.sigma_max * blemker_fl(lam_d) == pytest.approx(Fi, rel=1e-12)
    acts = [row["hill_matching_activation_1d"] for row in rec["levels"]]
    assert np.all(np.diff(acts) < 0.0) and acts[0] < a0            # falls with the load


def test_3d_column_equilibria_on_the_ic():
    """Coarse slender column (4 hexahedra, width / L0 = 0.1): the 3D DFM equilibria on the IC
    to 1 %, at the 1D twin's stretch."""
    s = UnloadingSettings(models=("dfm",), passive=False, levels=1, cells=4, t_after_3d=0.6,
                          dt_3d=1e-2, t_settle_3d=0.3, t_after_1d=2.0, dt_1d=2e-3)
    rec, transients = run_unloading(s)
    row = rec["levels"][0]
    lam3, f3 = row["dfm_3d"]["stretch"], row["dfm_3d"]["force_N"]
    assert abs(f3 - ic(s, lam3)) < 1e-2 * row["load_N"]
    assert abs(f3 - row["load_N"]) < 1e-2 * row["load_N"]
    assert lam3 == pytest.approx(row["dfm_1d"]["stretch"], abs=1e-3)
    t3 = next(t for t in transients if t.dim == "3d")
    assert t3.times[0] == 0.0 and t3.times[-1] == pytest.approx(0.6)
    assert t3.stretch[0] == pytest.approx(s.initial_stretch, abs=1e-4)   # settled preload
    assert rec["dfm_3d_fit_k"] == pytest.approx(s.k_value, rel=0.02)


def test_outputs_read_back(tmp_path):
    s = UnloadingSettings(dims=("1d",), passive=True, levels=2, t_after_1d=1.0, dt_1d=2e-3)
    rec = write_unloading(s, tmp_path)
    with open(tmp_path / "unloading.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["model", "dim", "level", "time", "stretch", "force"]
    assert {r["model"] for r in rows} == {"dfm", "hill"} and {r["dim"] for r in rows} == {"1d"}
    last = [r for r in rows if r["model"] == "dfm" and r["level"] == "2"][-1]
    assert float(last["time"]) == pytest.approx(1.0)
    assert float(last["stretch"]) == pytest.approx(rec["levels"][1]["dfm_1d"]["stretch"],
                                                   rel=1e-11)
    data = json.loads((tmp_path / "unloading.json").read_text())
    for key in ("k", "lambda_star", "dfm_1d_fit_k", "dfm_1d_fit_lambda_star", "dfm_3d_fit_k",
                "dfm_3d_fit_lambda_star", "levels", "figure"):
        assert key in data
    assert {"left", "middle", "right", "claim"} <= set(data["figure"])
    assert "hill_matching_activation_1d" in data["levels"][0]
    import matplotlib.image

    img = matplotlib.image.imread(tmp_path / "unloading.png")
    assert img.shape[0] > 300 and img.shape[1] > 900 and img.std() > 0.05


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="levels = 0"):
        UnloadingSettings(levels=0)
    with pytest.raises(ValueError, match="models"):
        UnloadingSettings(models=("feldman",))
    with pytest.raises(ValueError, match="initial_stretch = 0.7 must exceed lambda_star"):
        UnloadingSettings(initial_stretch=0.7)


@pytest.mark.slow
def test_command_writes_the_files(tmp_path):
    exe = Path(sys.executable).parent / "lambdamuscle"
    proc = subprocess.run([str(exe), "unloading", "--model", "dfm", "--dims", "1d",
                           "--levels", "2", "--passive", "off", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("unloading.csv", "unloading.json", "unloading.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_command_reports_bad_input(tmp_path):
    exe = Path(sys.executable).parent / "lambdamuscle"
    proc = subprocess.run([str(exe), "unloading", "--levels", "0", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2  # a bad option: argparse's usage error (README: exit codes)
    assert "--levels: 0 is outside the allowed range" in proc.stderr
