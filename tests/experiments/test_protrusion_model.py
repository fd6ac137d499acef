"""The protrusion runs are the bundled model files with the settings' changes, and nothing
else: each change lands on the field it names and leaves the rest of the file as it is."""

from __future__ import annotations

import pytest

from lambdamuscle.experiments.protrusion import (
    ProtrusionSettings,
    dfm_final_lambda,
    protrusion_model,
    protrusion_model_dict,
)
from lambdamuscle.models import bundled_model_dict
from lambdamuscle.models.face_setup import badin_setup, lips_setup
from shared_data import require_badin


@pytest.fixture(scope="module")
def lips():
    return lips_setup(1)


def test_no_change_is_the_bundled_file(lips):
    for law in ("dfm", "hill"):
        raw = protrusion_model_dict(lips, ProtrusionSettings(model=law))
        ref = bundled_model_dict(f"lips_{law}")
        ref["mesh"]["parameters"].update(resolution=1, cell_type="hexahedron")
        ref["output"].update(checkpoint_every=0, progress=True)  # what the commands write
        assert raw == ref


def test_changes_land_on_their_fields(lips):
    s = ProtrusionSettings(model="dfm", t_end=0.3, dt=0.01, dfm_lambda_final=0.8,
                           ramp_time=0.2, write_every=5, newton={"tangent": "full"})
    a = protrusion_model(lips, s).spec.analysis
    assert (a.t_end, a.dt, a.dt_max) == (0.3, 0.01, 0.01)
    assert a.dt_min == pytest.approx(0.01 / 64)  # the file's ratio to dt kept
    assert a.newton.tangent == "full" and a.newton.rtol == 1e-8  # merged, not replaced
    raw = protrusion_model_dict(lips, s)
    assert raw["muscles"][0]["command"] == [[0.0, 1.0], [0.2, pytest.approx(0.8)]]
    assert raw["output"]["xdmf_every"] == 5
    assert dfm_final_lambda(lips, s) == pytest.approx(0.8)
    hill = protrusion_model_dict(lips, ProtrusionSettings(model="hill", ramp_time=0.1,
                                                          dfm_lambda_final=0.8))
    assert hill["muscles"][0]["command"] == [[0.0, 0.0], [0.1, 1.0]]  # lambda* is the DFM's


def test_teeth_modes_replace_the_support_entry():
    setup = badin_setup(require_badin())

    def boundary(**kw):
        return protrusion_model_dict(setup, ProtrusionSettings(**kw))["boundary"]

    support = [b for b in boundary() if b["type"] == "support"]
    assert len(support) == 1 and support[0]["node_set"] == "teeth_surface"
    assert [b for b in boundary(teeth_penalty_factor=300.0)
            if b["type"] == "support"][0]["factor"] == 300.0
    held = boundary(teeth="hold-x")
    assert not [b for b in held if b["type"] == "support"]
    assert {"type": "fixed", "node_set": "teeth_surface", "components": "x"} in held
    free = boundary(teeth="none")
    assert len(free) == len(held) - 1 and not [b for b in free if b["type"] == "support"]
    raw = protrusion_model_dict(setup, ProtrusionSettings(model="dfm"))
    assert raw["data_folder"] == str(require_badin().resolve())
    assert raw["mesh"] == {"generator": "badin-face", "parameters": {"ring": "7M"}}
