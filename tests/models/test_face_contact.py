"""The Badin face's lip contact surfaces (models/face_contact.py): the data's collision PLYs
are mesh nodes, their sets hold whole exterior faces of each lip that face each other, the
fall-back from the mesh's own slit faces, and a PLY that does not match the mesh."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1]))

from lambdamuscle.fem.contact import check_facing, outward_cyclic  # noqa: E402
from lambdamuscle.fem.contact_search import facet_areas  # noqa: E402
from lambdamuscle.mesh.sets import boundary_face_normals  # noqa: E402
from lambdamuscle.models.badin_face import load_badin_face  # noqa: E402
from lambdamuscle.models.face_contact import (  # noqa: E402
    PLY_FILES,
    LipSurfaceError,
    lip_contact_surfaces,
)
from shared_data import require_badin  # noqa: E402


@pytest.fixture(scope="module")
def face():
    return load_badin_face(require_badin())


def _faces(md, name):
    fn, n = boundary_face_normals(md)
    inside = np.all(np.isin(fn, md.node_sets[name]), axis=1)
    return outward_cyclic(fn[inside], md.points, n[inside])


def test_ply_surfaces_are_mesh_faces(face):
    md = face.mesh
    up, lo = md.node_sets["upper_lip_contact"], md.node_sets["lower_lip_contact"]
    assert len(up) == 258 and len(lo) == 274  # every PLY vertex is a mesh node
    assert len(np.intersect1d(up, lo)) == 0
    fu, fl = _faces(md, "upper_lip_contact"), _faces(md, "lower_lip_contact")
    assert len(fu) == 223 and len(fl) == 239  # the quadrilaterals the PLY triangles split
    # each lip's surface lies on its side of the slit, and they face each other
    assert np.median(md.points[up, 2]) > face.z_slit > np.median(md.points[lo, 2])
    h = np.sqrt(np.concatenate([facet_areas(md.points[fu]), facet_areas(md.points[fl])]).mean())
    check_facing("lips", "upper", "lower", md.points, fu, md.points, fl, 3 * h)
    for name in PLY_FILES.values():  # the PLY's triangles cover the same area
        m = meshio.read(require_badin() / name)
        tri = m.points[m.cells_dict["triangle"]]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                    axis=1).sum()
        ours = facet_areas(md.points[fu if "upper" in name else fl]).sum()
        assert area == pytest.approx(ours, rel=0.02)


def test_fallback_slit_faces(tmp_path, face):
    md = face.mesh
    saved = {k: md.node_sets.pop(k) for k in ("upper_lip_contact", "lower_lip_contact")}
    try:
        assert lip_contact_surfaces(md, tmp_path, face.z_slit) == "slit faces"
        up, lo = md.node_sets["upper_lip_contact"], md.node_sets["lower_lip_contact"]
        assert len(up) > 10 and len(lo) > 10
        # faces centred above / below the midline slit height (the slit curves up to the
        # commissures, so single nodes may lie beyond it)
        assert np.median(md.points[up, 2]) > face.z_slit > np.median(md.points[lo, 2])
        fu, fl = _faces(md, "upper_lip_contact"), _faces(md, "lower_lip_contact")
        check_facing("lips", "upper", "lower", md.points, fu, md.points, fl, 5e-3)
    finally:
        md.node_sets.update(saved)


def test_ply_that_does_not_match_the_mesh(tmp_path, face):
    for name in PLY_FILES.values():
        shutil.copy(require_badin() / name, tmp_path / name)
    bad = tmp_path / PLY_FILES["upper_lip_contact"]
    m = meshio.read(bad)
    m.points[0] += 1e-3
    meshio.write(bad, m, binary=False)
    md = face.mesh
    with pytest.raises(LipSurfaceError, match=r"vertex 0 .* lies 0\.99\d mm from the nearest "
                       r"mesh node \(allowed: 0\.01 mm\)"):
        lip_contact_surfaces(md, tmp_path, face.z_slit)
