"""The face muscles in a run: the risorius of both sides (Hill, quasi-static, a few steps)
pulls the corners of the mouth laterally (y < 0 on the left, y > 0 on the right) and
backwards (+x), towards its origin on the cheek, symmetrically."""

from __future__ import annotations

import csv
import tomllib
import warnings

import numpy as np
import pytest

from lambdamuscle.mesh.face_muscles import FaceMuscleWarning
from lambdamuscle.modelfile import model_from_dict, run_model
from shared_data import REPO, require_badin


@pytest.mark.slow
def test_risorius_moves_the_commissures_laterally_and_backwards(tmp_path):
    folder = require_badin()
    raw = tomllib.loads((REPO / "examples" / "face_risorius_dfm.toml").read_text())
    raw["data_folder"] = str(folder)
    for m in raw["muscles"]:
        m.update(law="hill", parameters={"sigma_max": 1.0e5, "force_velocity": False},
                 command=[[0.0, 0.0], [1.0, 1.0]], command_is="activation")
    raw["analysis"] = {"type": "quasi-static", "t_end": 0.2, "dt": 0.1}
    raw["output"]["xdmf_every"] = 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FaceMuscleWarning)
        model = model_from_dict(raw, tmp_path / "ris_hill.toml")
        assert run_model(model, out=tmp_path / "out", progress=False).status == "finished"
    with open(tmp_path / "out" / "results.csv", newline="") as f:
        last = {k: float(v) for k, v in list(csv.DictReader(f))[-1].items()}
    assert last["time_s"] == 0.2
    lx, ly = last["commissure_left_ux_m"], last["commissure_left_uy_m"]
    rx, ry = last["commissure_right_ux_m"], last["commissure_right_uy_m"]
    print(f"commissures (m): left ux {lx:.4g} uy {ly:.4g}; right ux {rx:.4g} uy {ry:.4g}")
    assert lx > 2e-4 and rx > 2e-4          # backwards
    assert ly < -2e-4 and ry > 2e-4         # laterally, each to its own side
    np.testing.assert_allclose([rx, ry], [lx, -ly], rtol=0.05)  # nearly mirror images
    # the field output names the muscles' cells, read back with meshio
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "out" / "displacement.xdmf")) as r:
        points, _ = r.read_points_cells()
        _, point_data, cell_data = r.read_data(r.num_steps - 1)
    for side in ("left", "right"):
        flag = cell_data[f"muscle_risorius_{side}"][0]
        np.testing.assert_array_equal(flag, cell_data[f"set_RIS_{side}"][0])
        assert flag.sum() == 40
    assert np.abs(point_data["displacement_m"]).max() > 2e-3
