"""The Badin face at quasi-static equilibrium (orbicularis oris, teeth contact): the DFM
threshold lambda* of the 7M ring that protrudes the upper lip by 2 mm, reached to 0.02 mm
and confirmed by the forward check (``examples/inverse_badin_face_dfm.toml``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lambdamuscle.cli.main import main
from shared_data import require_badin

EXAMPLE = Path(__file__).parents[2] / "examples" / "inverse_badin_face_dfm.toml"


@pytest.mark.slow
def test_face_protrusion_of_2_mm(tmp_path):
    folder = require_badin()
    out = tmp_path / "face.json"
    rc = main(["inverse", str(EXAMPLE), "--set", f'data_folder="{folder}"',
               "--json", str(out)])
    d = json.loads(out.read_text())
    assert rc == 0 and d["reached"]
    lam = d["commands"]["orbicularis_oris"]
    assert 0.3 < lam < 1.0
    t = d["targets"]["upper_lip.protrusion"]
    assert abs(t["achieved"] - 2e-3) <= 2e-5
    fc = d["forward_check"]["targets"]["upper_lip.protrusion"]["achieved"]
    assert abs(fc - 2e-3) <= 2e-5


@pytest.mark.slow
def test_face_hill_protrusion_of_1_mm(tmp_path):
    """The same with a Hill ring (prescribed activation; quasi-static, so no f_V):
    examples/inverse_badin_face_hill.toml."""
    folder = require_badin()
    out = tmp_path / "face_hill.json"
    rc = main(["inverse", str(EXAMPLE.with_name("inverse_badin_face_hill.toml")), "--set",
               f'data_folder="{folder}"', "--json", str(out)])
    d = json.loads(out.read_text())
    assert rc == 0 and d["reached"]
    assert 0.0 < d["commands"]["orbicularis_oris"] < 1.0
    fc = d["forward_check"]["targets"]["upper_lip.protrusion"]["achieved"]
    assert abs(fc - 1e-3) <= 1e-5
