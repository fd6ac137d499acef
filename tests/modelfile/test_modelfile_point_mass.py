"""Point masses in model files (analysis.point_masses): a tip mass on a bar run by run_model
oscillates with the closed-form mass-spring period; a missing set and a quasi-static
analysis are reported against the field."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from lambdamuscle.fem.dynamics import fit_oscillation
from lambdamuscle.modelfile import ModelFileError, build_mesh, model_from_dict, run_model

L, B, MU, RHO, M_TIP = 0.1, 0.01, 1e4, 1.0, 0.5
K = 2.0 * MU * B * B / L                   # Poisson's ratio 0: E = 2 mu, k = E A / L
W = math.sqrt(K / (M_TIP + RHO * L * B * B / 3.0))
DT = 2.0 * math.pi / W / 40.0

pytestmark = pytest.mark.filterwarnings("ignore:neo-hookean. kappa:UserWarning")


def _raw(**analysis) -> dict:
    return {
        "mesh": {"generator": "box", "parameters": {"lx": L, "ly": B, "lz": B}},
        "materials": [{"cell_set": "all", "law": "neo-hookean",
                       "parameters": {"mu": MU, "kappa": 2.0 * MU / 3.0}}],
        "boundary": [{"type": "fixed", "node_set": "xmin", "components": "x"},
                     {"type": "fixed", "node_set": "ymin", "components": "y"},
                     {"type": "fixed", "node_set": "zmin", "components": "z"},
                     {"type": "nodal-force", "node_set": "xmax", "force": [1e-6, 0, 0],
                      "scale": [[0.0, 1.0], [DT, 1.0], [1.001 * DT, 0.0]]}],
        "analysis": {"type": "dynamic", "scheme": "newmark", "t_end": 40 * DT, "dt": DT,
                     "density": RHO, "initial_acceleration": "zero",
                     "point_masses": [{"node_set": "xmax", "mass": f"{1e3 * M_TIP} g"}],
                     "newton": {"rtol": 1e-10, "atol": 1e-14}, **analysis},
        "output": {"xdmf_every": 0, "progress": False,
                   "probes": [{"name": "tip", "type": "displacement", "node_set": "xmax"}]},
    }


def test_tip_mass_period_through_a_model_file(tmp_path):
    """A short push (1 uN per node over the first step), then free oscillation: Newmark's
    discrete frequency 2 / dt atan(w dt / 2) of w = sqrt(k / (M + m_bar / 3))."""
    model = model_from_dict(_raw(), tmp_path / "bar.toml")
    assert [w for w in map(str, model.warnings) if "kappa" not in w] == []  # nu = 0 on purpose
    res = run_model(model, out=tmp_path / "out", progress=False)
    assert res.status == "finished" and res.steps == 40
    with open(tmp_path / "out" / "results.csv") as f:
        q = np.array([float(r["tip_ux_m"]) for r in csv.DictReader(f)])
    freq, _ = fit_oscillation(q, DT, skip=3)
    assert freq == pytest.approx(2.0 / DT * math.atan(W * DT / 2.0), rel=1e-6)


def test_point_mass_errors(tmp_path):
    raw = _raw()
    raw["analysis"]["point_masses"][0]["node_set"] = "tip"
    model = model_from_dict(raw, tmp_path / "bar.toml")
    with pytest.raises(ModelFileError, match=r"analysis\.point_masses\[0\]\.node_set"):
        build_mesh(model)
    raw = _raw()
    raw["analysis"]["point_masses"][0]["mass"] = 0.0
    with pytest.raises(ModelFileError, match=r"analysis\.point_masses\[0\]\.mass"):
        model_from_dict(raw, tmp_path / "bar.toml")
    raw = _raw(type="quasi-static")
    for key in ("scheme", "density", "initial_acceleration"):
        raw["analysis"].pop(key)
    model = model_from_dict(raw, tmp_path / "bar.toml")
    assert any("point_masses" in w for w in map(str, model.warnings))
