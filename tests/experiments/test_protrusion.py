"""Lip protrusion: the built-in lips model with both laws (short runs), the outputs, the face
command's errors, and a short run on the Badin face when its data is present."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from lambdamuscle.cli.main import main
from lambdamuscle.experiments.fig3 import run_fig3, t90
from lambdamuscle.experiments.protrusion import ProtrusionSettings, run_protrusion
from lambdamuscle.models.face_setup import badin_setup, lips_setup
from shared_data import require_badin


@pytest.fixture(scope="module")
def lips():
    return lips_setup(1)


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("model", ["hill", "dfm"])
def test_lips_protrude_forward(lips, model, tmp_path):
    s = ProtrusionSettings(model=model, t_end=0.15, dt=0.005, show_progress=False,
                           dfm_lambda_final=0.7)
    info = run_protrusion(lips, s, tmp_path)
    rows = _rows(tmp_path / "protrusion.csv")
    assert list(rows[0]) == ["time_s", "upper_lip_protrusion_m", "lower_lip_protrusion_m"]
    assert len(rows) == info["steps"] + 1
    up = np.array([float(r["upper_lip_protrusion_m"]) for r in rows])
    assert up[-1] > 1e-5  # protrusion (forward, -x) is positive
    assert np.all(np.diff(up[5:]) > -1e-9)  # monotone forward motion during the ramp
    # the symmetric model moves both lips alike
    lo = np.array([float(r["lower_lip_protrusion_m"]) for r in rows])
    np.testing.assert_allclose(lo, up, rtol=1e-6, atol=1e-12)
    assert not any(v.startswith("-0,") or v == "-0" for r in rows for v in r.values())
    # -u_x of the lip point in the final state (final_state.npz: the dof values)
    state = np.load(tmp_path / "final_state.npz")
    i = np.argmin(np.linalg.norm(state["points"] - lips.mesh.points[lips.upper_lip_node],
                                 axis=1))
    assert up[-1] == pytest.approx(-state["displacement"][i, 0], rel=1e-9)
    # XDMF series with the fields (units in the names), a picture and a summary
    tree = ET.parse(tmp_path / "displacement.xdmf")
    names = {a.get("Name") for a in tree.iter("Attribute")}
    assert {"displacement_m", "J", "fibre_stretch", "fibre_stress_Pa", "von_mises_Pa",
            "muscle_orbicularis_oris", "node_id", "cell_id"} <= names
    assert (tmp_path / "final.png").stat().st_size > 5_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["newton_iterations"] >= summary["steps"]
    assert summary["final_upper_lip_protrusion_m"] == pytest.approx(up[-1], rel=1e-9)
    assert summary["teeth"] == summary["settings"]["teeth"] == "none"
    assert summary["settings_units"]["t_end"] == "s"


def test_t90():
    t = np.linspace(0, 1, 11)
    p = np.minimum(t / 0.5, 1.0)
    assert t90(t, p) == pytest.approx(0.45)


def test_fig3_on_lips(lips, tmp_path):
    base = ProtrusionSettings(t_end=0.1, dt=0.01, show_progress=False)
    summary = run_fig3(lips, base, tmp_path, dfm_lambda_final=0.7)
    for key in ("dfm_final_protrusion_m", "hill_final_protrusion_m", "max_shape_distance_m",
                "dfm_t90_s", "hill_t90_s"):
        assert np.isfinite(summary[key]), key
    assert summary["dfm_final_protrusion_m"] > 0 and summary["hill_final_protrusion_m"] > 0
    data = json.loads((tmp_path / "fig3.json").read_text())
    assert data["max_shape_distance_m"] == pytest.approx(summary["max_shape_distance_m"])
    for name in ("fig3.png", "fig3_shapes.png", "fig3_profile.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    rows = _rows(tmp_path / "fig3_protrusion.csv")
    assert list(rows[0]) == ["model", "time_s", "upper_lip_protrusion_m",
                             "lower_lip_protrusion_m"]
    for m in ("dfm", "hill"):
        last = [r for r in rows if r["model"] == m][-1]
        assert float(last["upper_lip_protrusion_m"]) == pytest.approx(
            data[f"{m}_final_protrusion_m"], rel=1e-9)
        assert float(last["lower_lip_protrusion_m"]) == pytest.approx(
            data[f"{m}_final_lower_lip_protrusion_m"], rel=1e-9)
    assert not any(v.startswith("-0,") or v == "-0" for r in rows for v in r.values())


def test_face_command_missing_folder(tmp_path, capsys):
    code = main(["face", "--mesh-dir", str(tmp_path / "nope"), "--model", "hill",
                 "--out", str(tmp_path / "o")])
    assert code == 1
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_badin_face_short_run(tmp_path):
    setup = badin_setup(require_badin())
    s = ProtrusionSettings(model="hill", t_end=0.02, dt=0.005, show_progress=False)
    info = run_protrusion(setup, s, tmp_path)
    assert info["steps"] == 4 and info["failed_attempts"] == 0
    assert info["cells"] == 6342


def test_badin_lip_points_straddle_the_mouth_slit():
    setup = badin_setup(require_badin())
    p = setup.mesh.points
    up, lo = p[setup.upper_lip_node], p[setup.lower_lip_node]
    assert abs(up[1]) < 5e-4 and abs(lo[1]) < 5e-4  # midsagittal
    assert up[2] > lo[2]
    # the lips' front points (labrale superius / inferius) as read off the mesh; the slit lies
    # between z = 94.8 and 98.4 mm
    assert up[2] == pytest.approx(0.1016, abs=2e-4) and lo[2] == pytest.approx(0.0913, abs=2e-4)
    assert up[0] == pytest.approx(0.0374, abs=2e-4) and lo[0] == pytest.approx(0.0421, abs=2e-4)
    # the free lip nodes are not fixed (the nose list holds some of them)
    fixed = np.concatenate([setup.mesh.node_sets[s] for s in setup.fixed_sets])
    assert not np.intersect1d(fixed, setup.mesh.node_sets["lips"]).size
