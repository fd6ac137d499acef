"""The Badin face's lip contact surfaces (models/face_contact.py): the data's collision PLYs
are mesh nodes, their sets hold whole exterior faces of each lip that face each other, the
fall-back from the mesh's own slit faces, a PLY that does not match the mesh, and both grown
over the commissures (the faces the corner nodes entered in closure, the rule face by face,
contested nodes, errors)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1]))

from scipy.spatial import cKDTree  # noqa: E402

import lambdamuscle as lm  # noqa: E402
from lambdamuscle.fem.contact import check_facing, outward_cyclic  # noqa: E402
from lambdamuscle.fem.contact_search import facet_areas  # noqa: E402
from lambdamuscle.mesh.sets import boundary_face_normals  # noqa: E402
from lambdamuscle.models.badin_face import load_badin_face  # noqa: E402
from lambdamuscle.models.face_contact import (  # noqa: E402
    CORNER_FACING,
    CORNER_REACH,
    LIPS,
    PLY_FILES,
    LipSurfaceError,
    extend_over_commissures,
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
    up, lo = md.node_sets["upper_lip_ply"], md.node_sets["lower_lip_ply"]
    assert len(up) == 258 and len(lo) == 274  # every PLY vertex is a mesh node
    assert len(np.intersect1d(up, lo)) == 0
    fu, fl = _faces(md, "upper_lip_ply"), _faces(md, "lower_lip_ply")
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


#: the exterior faces (node sets) nearest to lower-lip nodes 6308 / 1920 outside their ring
#: in the closure gestures before the extension (mesh/overlap.py, exclude = "ring": 0.43-0.68
#: mm at 0.4 s): each has 2 of its 4 nodes in the upper lip's PLY set
BEYOND = ({4873, 6348, 6352, 6231}, {6232, 6231, 6352, 6351}, {1960, 401, 1839, 1964})
#: the fold faces they crossed (the cell behind them holds 6308 / 1920, 0.1-0.17 mm past)
CROSSED = ({6351, 6352, 6314, 6377}, {6348, 6201, 6314, 6352},
           {1989, 1926, 1964, 1963}, {1809, 1960, 1964, 1926})


def _face_set(md, name):
    return {frozenset(f.tolist()) for f in _faces(md, name)}


def test_commissure_extension_on_the_face(face):
    md = face.mesh
    p = md.points
    ply = {k: md.node_sets[k.replace("contact", "ply")] for k in LIPS}
    up, lo = md.node_sets["upper_lip_contact"], md.node_sets["lower_lip_contact"]
    assert np.all(np.isin(ply[LIPS[0]], up)) and np.all(np.isin(ply[LIPS[1]], lo))
    grown, ext = extend_over_commissures(md, ply)
    assert all(np.array_equal(grown[k], md.node_sets[k]) for k in LIPS)
    assert len(ext.contested) == 0
    assert (len(ext.faces[LIPS[0]]), len(ext.faces[LIPS[1]])) == (30, 4)
    # the folds: 10 faces a side, all facing down, so the upper lip's; their lower-lip nodes
    # (the fold lines, with the commissures) are the only shared ones
    assert (len(ext.fold_faces[LIPS[0]]), len(ext.fold_faces[LIPS[1]])) == (20, 0)
    assert (len(up), len(lo)) == (258 + 35 + 20, 274 + 5)
    assert np.array_equal(ext.shared, np.intersect1d(up, lo)) and len(ext.shared) == 20
    left, right = md.node_sets["commissure_left"][0], md.node_sets["commissure_right"][0]
    assert left in ext.shared and right in ext.shared
    fn, n = boundary_face_normals(md)
    fold_nodes = np.unique(fn[ext.fold_faces[LIPS[0]]])
    assert np.all(np.isin(ext.shared, fold_nodes))
    assert not np.isin(ext.shared, ply[LIPS[0]]).any()  # the lower lip's, given to both
    # the corner nodes' crossed faces and the faces beyond are whole upper faces now, not
    # before
    new_up, old_up = _face_set(md, "upper_lip_contact"), _face_set(md, "upper_lip_ply")
    for f in BEYOND + CROSSED:
        assert frozenset(f) in new_up and frozenset(f) not in old_up
    for f in BEYOND:
        assert len(f & set(ply[LIPS[0]].tolist())) == 2
    for q in (6308, 1920):
        assert q in ply[LIPS[1]] and q not in up
    # every ring face obeys the rule: all its nodes in its lip, none in the other's grown
    # set but the fold lines, facing the other lip, its centroid within reach of it
    for k, other, sign in ((LIPS[0], LIPS[1], -1.0), (LIPS[1], LIPS[0], 1.0)):
        f = ext.faces[k]
        assert len(f) > 0
        assert np.all(np.isin(fn[f], md.node_sets[k]))
        assert not np.isin(fn[f], np.setdiff1d(md.node_sets[other], ext.shared)).any()
        assert np.all(sign * n[f, 2] > CORNER_FACING)
        d, _ = cKDTree(p[md.node_sets[other]]).query(p[fn[f]].mean(axis=1))
        assert d.max() < CORNER_REACH
    # a shared node is a vertex of facets of both surfaces: the contact leaves it out as a
    # slave (fem/contact.py: not its own master; tests/fem/test_contact_fold.py)
    fu, fl = _faces(md, LIPS[0]), _faces(md, LIPS[1])
    for F in (fu, fl):
        assert np.all(np.isin(ext.shared, F))
    # the grown surfaces are valid contact surfaces: they face each other
    h = np.sqrt(np.concatenate([facet_areas(p[fu]), facet_areas(p[fl])]).mean())
    check_facing("lips", "upper", "lower", p, fu, p, fl, 3 * h)
    # no rings, no folds: the sets as given
    same, none = extend_over_commissures(md, ply, rings=0, fold=False)
    assert all(np.array_equal(same[k], ply[k]) for k in LIPS)
    assert not any(len(v) for v in none.faces.values()) and len(none.shared) == 0


def test_commissure_extension_on_the_lips_block():
    """The parametric lips' slit (mesh/lips.py): lip sets cut at |y| < 15 mm grow ring by
    ring towards the slit's ends (one cell column a ring), the slit's end nodes that both
    would take are left to neither, and the sets stay disjoint."""
    md = lm.lips_mesh(resolution=2)
    p = md.points
    su, sl = md.node_sets["slit_upper"], md.node_sets["slit_lower"]
    cut = {LIPS[0]: su[np.abs(p[su, 1]) < 0.015], LIPS[1]: sl[np.abs(p[sl, 1]) < 0.015]}
    reach = []
    for rings in (1, 2):
        grown, ext = extend_over_commissures(md, cut, rings=rings, reach=5e-3)
        reach.append(np.abs(p[grown[LIPS[0]], 1]).max())
        assert np.all(np.isin(grown[LIPS[0]], su)) and np.all(np.isin(grown[LIPS[1]], sl))
    assert reach == pytest.approx([0.018, 0.024])  # the grid lines at |y| = 12, 18, 24 mm
    # the other lip 3.6 mm from the first faces past the cut: the default 3 mm reach stops it
    grown, ext = extend_over_commissures(md, cut, rings=5)
    assert all(np.array_equal(grown[k], cut[k]) for k in LIPS)
    # far reach: both grow round to the slit's ends; its end line (z = 0) is contested
    grown, ext = extend_over_commissures(md, cut, rings=10, reach=0.02, facing=0.0)
    assert len(ext.contested) == 12
    assert np.allclose(np.abs(p[ext.contested, 1]), 0.025) and \
        np.allclose(p[ext.contested, 2], 0.0)
    assert len(np.intersect1d(grown[LIPS[0]], grown[LIPS[1]])) == 0 and len(ext.shared) == 0
    assert not np.isin(ext.contested, np.concatenate(list(grown.values()))).any()
    assert np.all(np.isin(su, grown[LIPS[0]])) and np.all(np.isin(sl, grown[LIPS[1]]))


@pytest.mark.parametrize("kw, match", [
    ({"rings": -1}, r"rings = -1 must be a whole number >= 0"),
    ({"rings": 1.5}, r"rings = 1\.5 must be a whole number"),
    ({"rings": True}, r"rings = True must be a whole number"),
    ({"reach": 0.0}, r"reach = 0\.0 must be a finite length > 0 \(m\)"),
    ({"reach": float("nan")}, r"reach = nan must be a finite length"),
    ({"facing": 1.0}, r"facing = 1\.0 must lie in \[-1, 1\)"),
])
def test_commissure_extension_errors(kw, match):
    md = lm.lips_mesh(resolution=1)
    sets = {LIPS[0]: md.node_sets["slit_upper"], LIPS[1]: md.node_sets["slit_lower"]}
    with pytest.raises(LipSurfaceError, match=match):
        extend_over_commissures(md, sets, **kw)


def test_commissure_extension_bad_sets():
    md = lm.lips_mesh(resolution=1)
    su, sl = md.node_sets["slit_upper"], md.node_sets["slit_lower"]
    with pytest.raises(LipSurfaceError, match=r"no node set 'lower_lip_contact' \(given: "
                       r"upper_lip_contact\)"):
        extend_over_commissures(md, {LIPS[0]: su})
    with pytest.raises(LipSurfaceError, match="share nodes before it"):
        extend_over_commissures(md, {LIPS[0]: su, LIPS[1]: np.append(sl, su[0])})


def test_fallback_slit_faces(tmp_path, face):
    md = face.mesh
    names = ("upper_lip_contact", "lower_lip_contact", "upper_lip_slit", "lower_lip_slit")
    saved = {k: md.node_sets.pop(k) for k in names if k in md.node_sets}
    try:
        assert lip_contact_surfaces(md, tmp_path, face.z_slit) == "slit faces"
        up, lo = md.node_sets["upper_lip_contact"], md.node_sets["lower_lip_contact"]
        assert len(up) > 10 and len(lo) > 10
        # grown over the commissures as the PLY surfaces are; disjoint
        slit = md.node_sets["upper_lip_slit"], md.node_sets["lower_lip_slit"]
        assert np.all(np.isin(slit[0], up)) and np.all(np.isin(slit[1], lo))
        assert len(up) + len(lo) > len(slit[0]) + len(slit[1])
        _, ext = extend_over_commissures(md, {LIPS[0]: slit[0], LIPS[1]: slit[1]})
        assert np.array_equal(np.intersect1d(up, lo), ext.shared)
        # faces centred above / below the midline slit height (the slit curves up to the
        # commissures, so single nodes may lie beyond it; the sets before they are
        # commissures: grown, the lower lip's faces reach above it there, as the PLY's)
        assert np.median(md.points[slit[0], 2]) > face.z_slit > \
            np.median(md.points[slit[1], 2])
        fu, fl = _faces(md, "upper_lip_contact"), _faces(md, "lower_lip_contact")
        check_facing("lips", "upper", "lower", md.points, fu, md.points, fl, 5e-3)
    finally:
        for k in names:
            md.node_sets.pop(k, None)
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
