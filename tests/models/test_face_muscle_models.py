"""Face muscles named in model files: side-muscles, both sides, unions and rings by name, each
with its own fibre field from its polylines; an unknown name is one clear error suggesting
the closest and listing the allowed ones."""

from __future__ import annotations

import tomllib
import warnings

import numpy as np
import pytest

from lambdamuscle.mesh.face_muscles import FaceMuscleWarning
from lambdamuscle.mesh.polyline_cells import PolylineFibres
from lambdamuscle.modelfile import build_mesh, model_from_dict
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.meshbuild import muscle_own_fibres
from shared_data import REPO, require_badin


def _raw(tmp_path, cell_sets, radius=None):
    raw = tomllib.loads((REPO / "examples" / "face_risorius_dfm.toml").read_text())
    raw["data_folder"] = str(require_badin())
    if radius is not None:
        raw["mesh"]["parameters"]["muscle_radius"] = radius
    base = raw["muscles"][0]
    raw["muscles"] = [dict(base, name=f"m{i}", cell_set=c) for i, c in enumerate(cell_sets)]
    return raw


def _mesh(raw, tmp_path):
    model = model_from_dict(raw, tmp_path / "face.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FaceMuscleWarning)
        return model, build_mesh(model)


def test_face_muscles_by_name_union_and_ring(tmp_path):
    model, md = _mesh(_raw(tmp_path, ["RIS", "OOP+MENT", "7M", "RIS_left"]), tmp_path)
    np.testing.assert_array_equal(md.cell_sets["RIS"], np.union1d(md.cell_sets["RIS_left"],
                                                                   md.cell_sets["RIS_right"]))
    np.testing.assert_array_equal(md.cell_sets["OOP+MENT"],
                                  np.union1d(md.cell_sets["OOP"], md.cell_sets["MENT"]))
    np.testing.assert_array_equal(md.cell_sets["7M"], md.cell_sets["oop_7M"])
    fibres = [muscle_own_fibres(model, md, m) for m in model.muscles]
    assert all(isinstance(f, PolylineFibres) for f in fibres)
    assert [len(f.polylines) for f in fibres] == [2, 8, 1, 1]
    # at the risorius' own vertices its fibre field is along its own segments
    p = md.set_polylines["RIS_left"][0]
    d = fibres[3](0.5 * (p[1:] + p[:-1]))
    seg = np.diff(p, axis=0)
    np.testing.assert_allclose(np.abs(np.sum(d * seg, axis=1)), np.linalg.norm(seg, axis=1))
    # the mesh's per-cell field (the 7M ring of the generator) is left as it was
    assert md.cell_fibres is not None


def test_muscle_radius_parameter(tmp_path):
    _, small = _mesh(_raw(tmp_path, ["RIS_left"], radius="2 mm"), tmp_path)
    _, large = _mesh(_raw(tmp_path, ["RIS_left"], radius="6 mm"), tmp_path)
    assert len(small.cell_sets["RIS_left"]) < 40 < len(large.cell_sets["RIS_left"])
    assert set(small.cell_sets["RIS_left"]) <= set(large.cell_sets["RIS_left"])


@pytest.mark.parametrize("name, fragments", [
    ("RISS", ["muscles[0].cell_set = \"RISS\"", "did you mean 'RIS'?",
              "allowed: BUC, BUC_left, BUC_right", "a union: 'A+B'"]),
    ("OOP+MENTT", ["unknown muscle or cell set 'MENTT'", "did you mean 'MENT'?"]),
    ("OOP+", ["empty name in the union"]),
])
def test_unknown_muscle_name(tmp_path, name, fragments):
    raw = _raw(tmp_path, [name])
    with pytest.raises(ModelFileError) as info:
        _mesh(raw, tmp_path)
    for f in fragments:
        assert f in str(info.value), str(info.value)


def test_only_the_face_muscles_a_model_names_are_built(tmp_path):
    """A model on the risorius builds its two sides and no other face muscle; one on the
    7M ring alone (the bundled fig3 files) builds none."""
    _, md = _mesh(_raw(tmp_path, ["RIS_left", "7M"]), tmp_path)
    built = {k for k in md.set_polylines if k.endswith(("_left", "_right"))}
    assert built == {"RIS_left"} and "RIS" in md.cell_sets and "BUC" not in md.cell_sets
    raw = _raw(tmp_path, ["muscle"])
    _, md = _mesh(raw, tmp_path)
    assert not [k for k in md.cell_sets if k.endswith(("_left", "_right"))]
