"""The Badin face's lip measuring points (the most anterior midsagittal node of each lip), its
teeth-side lip surface, the ``teeth`` settings, and (slow) a short run with the teeth
contact: the upper lip's front point moves forward (-x) under activation."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.cli.main import build_parser
from lambdamuscle.experiments.protrusion import ProtrusionSettings, run_protrusion, teeth_mode
from lambdamuscle.mesh.sets import boundary_face_normals
from lambdamuscle.models.badin_face import (
    LIP_WINDOW,
    MIDSAGITTAL,
    load_badin_face,
    mouth_slit,
)
from lambdamuscle.models.face_setup import FaceSetup, badin_setup, lips_setup
from shared_data import require_badin


@pytest.fixture(scope="module")
def face():
    return load_badin_face(require_badin())


def test_lip_points_are_the_most_anterior_midsagittal_nodes(face):
    md = face.mesh
    p = md.points
    up, lo = p[face.upper_lip_node], p[face.lower_lip_node]
    assert abs(up[1]) < MIDSAGITTAL and abs(lo[1]) < MIDSAGITTAL
    assert lo[2] < face.z_slit < up[2]
    # no midsagittal node of either lip (within the window) lies further forward
    mid = np.flatnonzero(np.abs(p[:, 1]) < MIDSAGITTAL)
    dz = p[mid, 2] - face.z_slit
    assert p[mid[(dz > 0) & (dz <= LIP_WINDOW)], 0].min() == up[0]
    assert p[mid[(dz < 0) & (dz >= -LIP_WINDOW)], 0].min() == lo[0]
    # the labrale superius / inferius of the mesh: on the skin, not on the free (mucosal) lip
    # surface, about 10 mm ahead of the most anterior free lip nodes at the slit
    assert up[0] == pytest.approx(0.03736, abs=1e-4) and lo[0] == pytest.approx(0.04215, abs=1e-4)
    lips = md.node_sets["lips"]
    assert face.upper_lip_node not in lips and face.lower_lip_node not in lips
    lm = lips[np.abs(p[lips, 1]) < MIDSAGITTAL]
    lo_edge, up_edge = mouth_slit(md, lm[np.argsort(p[lm, 2])])
    assert p[up_edge, 0] - up[0] > 8e-3 and p[lo_edge, 0] - lo[0] > 8e-3
    # the slit between z = 94.8 and 98.4 mm; the node sets name the points
    assert face.z_slit == pytest.approx(0.0966, abs=2e-4)
    assert md.node_sets["upper_lip_point"][0] == face.upper_lip_node
    assert md.node_sets["lower_lip_point"][0] == face.lower_lip_node


def test_teeth_surface_faces_backwards(face):
    md = face.mesh
    teeth = md.node_sets["teeth_surface"]
    assert 400 < len(teeth) < 600
    assert np.all(np.isin(teeth, md.node_sets["lips"]))
    fn, n = boundary_face_normals(md)
    on = np.all(np.isin(fn, teeth), axis=1)
    # every teeth node lies on a backward-facing face; the surface sits behind the lip points
    back = on & (n[:, 0] > 0.5)
    assert np.all(np.isin(teeth, fn[back]))
    assert md.points[teeth, 0].min() > md.points[face.upper_lip_node, 0] + 5e-3


def test_teeth_settings_and_defaults():
    lips = lips_setup(1)
    assert lips.teeth == "none" and lips.teeth_set is None
    assert teeth_mode(lips, ProtrusionSettings()) == "none"
    with pytest.raises(ValueError, match="no teeth-side surface"):
        teeth_mode(lips, ProtrusionSettings(teeth="contact"))
    with pytest.raises(ValueError, match="teeth"):
        ProtrusionSettings(teeth="glued")
    with pytest.raises(ValueError, match="teeth_penalty_factor"):
        ProtrusionSettings(teeth_penalty_factor=0.0)
    with pytest.raises(ValueError, match="teeth"):
        FaceSetup("x", lips.mesh, "orbicularis_oris", "tissue", (), 0, 1, teeth="hold-x")
    args = build_parser().parse_args(["face", "--mesh-dir", "d", "--model", "hill",
                                      "--out", "o", "--teeth", "hold-x"])
    assert args.teeth == "hold-x"
    args = build_parser().parse_args(["fig3", "--mesh-dir", "d", "--out", "o"])
    assert args.teeth is None


def test_badin_defaults_to_contact():
    setup = badin_setup(require_badin())
    assert setup.teeth == "contact" and setup.teeth_set == "teeth_surface"
    assert teeth_mode(setup, ProtrusionSettings()) == "contact"
    assert teeth_mode(setup, ProtrusionSettings(teeth="none")) == "none"


@pytest.mark.slow
def test_badin_teeth_contact_upper_lip_protrudes(tmp_path):
    """Dynamic Hill run, 0.3 s in 20 ms steps: with the teeth contact the upper lip's front
    point moves forward, the penetration stays penalty-sized (a small fraction of the
    lip's motion; measured with the default factor 100: ~0.1-0.2 mm against 2-3 mm)."""
    setup = badin_setup(require_badin())
    s = ProtrusionSettings(model="hill", t_end=0.3, dt=0.02, ramp_time=0.2,
                           show_progress=False, teeth="contact")
    info = run_protrusion(setup, s, tmp_path)
    assert info["failed_attempts"] == 0
    assert info["final_upper_lip_protrusion_m"] > 2e-4
    assert 0 <= info["teeth_max_penetration_m"] < 3e-4
    assert info["teeth_max_penetration_m"] < 0.25 * info["final_upper_lip_protrusion_m"]
    assert info["teeth_final_force_N"] > 0
