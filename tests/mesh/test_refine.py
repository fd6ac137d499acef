"""Uniform refinement (lambdamuscle.mesh.refine): volumes, counts (Euler), sets, fibres and
node ids carried over, wedges into 8 wedges of the parent's pattern, the Badin face, and the
badin-face generator's ``refine`` parameter."""

from __future__ import annotations

import numpy as np
import pytest

import lambdamuscle as lm
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.quality import MeshQualityError, cell_volumes, valid_wedge_mask
from lambdamuscle.mesh.refine import refine_by_factor, refine_hexahedra
from shared_data import require_badin


def _vol(md: MeshData) -> np.ndarray:
    return cell_volumes(md.points, md.cells, "hexahedron")


def _distorted_box(rng, nx=3, ny=2, nz=2) -> MeshData:
    md = lm.box_mesh(0.03, 0.02, 0.01, nx, ny, nz)
    h = 0.01 / nz
    md.points = md.points + rng.uniform(-0.2 * h, 0.2 * h, md.points.shape)  # warped faces
    md.cell_fibres = rng.normal(size=(md.num_cells, 3))
    md.cell_fibres /= np.linalg.norm(md.cell_fibres, axis=1, keepdims=True)
    return md


def test_children_tile_each_straight_sided_parent_exactly(rng):
    md = _distorted_box(rng)
    r = refine_hexahedra(md)
    per_parent = _vol(r).reshape(md.num_cells, 8).sum(axis=1)
    np.testing.assert_allclose(per_parent, _vol(md), rtol=1e-13)
    assert _vol(r).min() > 0
    # each child's centroid lies in its parent's box of corners
    c = r.cell_centroids().reshape(md.num_cells, 8, 3)
    lo, hi = md.points[md.cells].min(axis=1), md.points[md.cells].max(axis=1)
    assert np.all((c >= lo[:, None]) & (c <= hi[:, None]))


@pytest.mark.parametrize("n", [(1, 1, 1), (3, 2, 4)])
def test_counts_follow_euler_on_a_grid(n):
    nx, ny, nz = n
    md = lm.box_mesh(1.0, 1.0, 1.0, nx, ny, nz)
    vertices = (nx + 1) * (ny + 1) * (nz + 1)
    edges = nx * (ny + 1) * (nz + 1) + (nx + 1) * ny * (nz + 1) + (nx + 1) * (ny + 1) * nz
    faces = nx * ny * (nz + 1) + nx * (ny + 1) * nz + (nx + 1) * ny * nz
    cells = nx * ny * nz
    assert vertices - edges + faces - cells == 1  # Euler characteristic of a ball
    r = refine_hexahedra(md)
    assert r.num_cells == 8 * cells
    assert r.num_nodes == vertices + edges + faces + cells
    assert r.num_nodes == (2 * nx + 1) * (2 * ny + 1) * (2 * nz + 1)
    r2 = refine_hexahedra(md, 2)
    assert r2.num_cells == 64 * cells
    assert r2.num_nodes == (4 * nx + 1) * (4 * ny + 1) * (4 * nz + 1)
    # no two nodes at the same place: shared entities got one node
    assert len(np.unique(np.round(r2.points, 12), axis=0)) == r2.num_nodes
    assert refine_hexahedra(md, 0) is md


def test_sets_fibres_and_ids_carried_over(rng):
    md = _distorted_box(rng)
    md.cell_sets["front"] = np.array([0, 4, 5])
    md.node_ids = np.arange(md.num_nodes) * 3 + 10
    r = refine_hexahedra(md)
    np.testing.assert_array_equal(r.cell_sets["front"],
                                  [0, 1, 2, 3, 4, 5, 6, 7, *range(32, 48)])
    np.testing.assert_array_equal(r.cell_sets["all"], np.arange(r.num_cells))
    np.testing.assert_array_equal(r.cell_fibres, np.repeat(md.cell_fibres, 8, axis=0))
    assert r.cell_ids is None
    np.testing.assert_array_equal(r.node_ids[: md.num_nodes], md.node_ids)
    assert len(np.unique(r.node_ids)) == r.num_nodes and r.node_ids.min() == 10
    np.testing.assert_array_equal(r.points[: md.num_nodes], md.points)
    # a flat box face's set: exactly the refined nodes on that plane (before distortion)
    flat = refine_hexahedra(lm.box_mesh(0.03, 0.02, 0.01, 3, 2, 2))
    for name, axis, value in (("xmin", 0, 0.0), ("zmax", 2, 0.01)):
        on_plane = np.flatnonzero(np.abs(flat.points[:, axis] - value) < 1e-12)
        np.testing.assert_array_equal(flat.node_sets[name], on_plane)
    # the rule: a new node joins when all nodes of its edge/face/cell are in the set
    one = lm.box_mesh(1.0, 1.0, 1.0, 1, 1, 1)
    one.node_sets["edge"] = np.array([0, 1])       # the nodes of one edge
    one.node_sets["corner"] = np.array([0])
    r1 = refine_hexahedra(one)
    assert len(r1.node_sets["edge"]) == 3 and len(r1.node_sets["corner"]) == 1
    mid = r1.node_sets["edge"][2]
    np.testing.assert_allclose(r1.points[mid], 0.5 * (one.points[0] + one.points[1]))
    assert len(r1.node_sets["xmin"]) == 9  # a face's 4 corners, 4 midpoints, its centre


def _prism(pattern: str) -> MeshData:
    """One prism (bottom a b c at z = 0, top at z = h, slanted) as a degenerate hexahedron."""
    pts = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.5, 1.5, 0.0],
                    [0.1, 0.2, 1.0], [2.2, 0.1, 1.1], [0.7, 1.6, 0.9]])
    a, b, c, a2, b2, c2 = range(6)
    cells = {"top-bottom": [a, b, c, c, a2, b2, c2, c2],   # faces 0123 / 4567 triangles
             "front-back": [a, b, b2, a2, c, c, c2, c2]}[pattern]
    md = MeshData(pts, np.array([cells]), "hexahedron", cell_sets={"w": np.array([0])},
                  node_sets={"bottom": np.array([0, 1, 2])},
                  cell_fibres=np.array([[0.0, 0.6, 0.8]]))
    if _vol(md)[0] < 0:
        md.cells = md.cells[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    return md


@pytest.mark.parametrize("pattern", ["top-bottom", "front-back"])
def test_a_wedge_into_eight_wedges_of_its_pattern_and_volume(pattern):
    md = _prism(pattern)
    r = refine_hexahedra(md, wedges="wedges")
    assert r.num_cells == 8
    has_rep, is_wedge = valid_wedge_mask(r.cells)
    assert has_rep.all() and is_wedge.all()
    parent_same = md.cells[0][:, None] == md.cells[0][None, :]
    for child in r.cells:  # the same slots repeat as in the parent
        np.testing.assert_array_equal(child[:, None] == child[None, :], parent_same)
    # 6 corners + 9 edge midpoints + 3 side-face centres; no point inside a triangle
    assert r.num_nodes == 18
    np.testing.assert_allclose(_vol(r).sum(), _vol(md)[0], rtol=1e-13)
    assert _vol(r).min() > 0
    assert len(r.node_sets["bottom"]) == 6  # bottom triangle: 3 corners + 3 midpoints
    np.testing.assert_array_equal(r.cell_fibres, np.repeat(md.cell_fibres, 8, axis=0))
    np.testing.assert_array_equal(r.cell_sets["w"], np.arange(8))


@pytest.mark.parametrize("pattern", ["top-bottom", "front-back"])
def test_a_wedge_into_six_hexahedra_by_default(pattern):
    md = _prism(pattern)
    r = refine_hexahedra(md)
    assert r.num_cells == 6 and not valid_wedge_mask(r.cells)[0].any()
    # 6 corners + 9 edge midpoints + 3 side-face centres + 2 triangle centroids + 1 centre
    assert r.num_nodes == 21
    np.testing.assert_allclose(_vol(r).sum(), _vol(md)[0], rtol=1e-13)
    assert _vol(r).min() > 0
    centroid = r.points[r.node_sets["bottom"]]  # 3 corners, 3 midpoints, the centroid
    assert len(centroid) == 7
    assert np.any(np.all(np.isclose(centroid, md.points[:3].mean(axis=0)), axis=1))
    np.testing.assert_array_equal(r.cell_fibres, np.repeat(md.cell_fibres, 6, axis=0))
    np.testing.assert_array_equal(r.cell_sets["w"], np.arange(6))


@pytest.mark.parametrize("wedges, cells", [("wedges", 64), ("hexahedra", 6 * 8)])
def test_a_right_prism_keeps_its_closed_form_volume(wedges, cells):
    pts = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 2.0, 0.0],
                    [0.0, 0.0, 5.0], [3.0, 0.0, 5.0], [0.0, 2.0, 5.0]])
    md = MeshData(pts, np.array([[0, 1, 2, 2, 3, 4, 5, 5]]), "hexahedron")
    r = refine_hexahedra(md, 2, wedges)
    assert r.num_cells == cells
    assert _vol(r).sum() == pytest.approx(0.5 * 3.0 * 2.0 * 5.0, rel=1e-13)


def test_a_refined_fan_of_wedges_cannot_be_arranged_for_dolfinx():
    # 5 prisms around the z axis: as 8 wedges each, 20 columns on 16 vertical lines
    from lambdamuscle.mesh.wedges import WedgeArrangementError, arrange_wedges

    ang = 2 * np.pi * np.arange(5) / 5
    ring = np.c_[np.cos(ang), np.sin(ang), np.zeros(5)]
    pts = np.vstack([[0, 0, 0], ring, [0, 0, 1], ring + [0, 0, 1]])
    cells = [[0, 1 + i, 1 + (i + 1) % 5, 1 + (i + 1) % 5, 6, 7 + i, 7 + (i + 1) % 5,
              7 + (i + 1) % 5] for i in range(5)]
    md = MeshData(pts, np.array(cells), "hexahedron")
    arrange_wedges(md)  # the base fan can be arranged
    with pytest.raises(WedgeArrangementError):
        arrange_wedges(refine_hexahedra(md, wedges="wedges"))
    fine = refine_hexahedra(md)
    assert fine.num_cells == 30 and not valid_wedge_mask(fine.cells)[0].any()


@pytest.mark.parametrize("wedges, new", [("wedges", 2 + 5 + 2), ("hexahedra", 2 + 5 + 2 + 2 + 1)])
def test_a_wedge_beside_a_hexahedron_stays_conforming(wedges, new):
    # a unit cube and a prism on its x = 1 face (the face (1, 2, 6, 5) shared)
    cube = lm.box_mesh(1.0, 1.0, 1.0, 1, 1, 1)
    pts = np.vstack([cube.points, [[2.0, 0.0, 0.0], [2.0, 0.0, 1.0]]])
    idx = {tuple(p): i for i, p in enumerate(np.round(pts, 9))}
    n = [idx[p] for p in [(1, 0, 0), (1, 1, 0), (1, 0, 1), (1, 1, 1)]]
    prism = [n[0], 8, n[1], n[1], n[2], 9, n[3], n[3]]
    md = MeshData(pts, np.vstack([cube.cells, prism]), "hexahedron")
    if _vol(md)[1] < 0:
        md.cells[1] = md.cells[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    r = refine_hexahedra(md, wedges=wedges)
    assert len(np.unique(np.round(r.points, 12), axis=0)) == r.num_nodes
    # the cube's lattice + the prism's 2 corners, 5 edge midpoints, 2 side-face centres
    # (+ 2 triangle centroids and its centre when split into hexahedra)
    assert r.num_nodes == 27 + new
    np.testing.assert_allclose(_vol(r).sum(), 1.5, rtol=1e-13)


def test_bad_input_is_a_clear_error(rng):
    with pytest.raises(ValueError, match="refine = 3; allowed: 1"):
        refine_by_factor(lm.box_mesh(1, 1, 1, 1, 1, 1), 3)
    with pytest.raises(ValueError, match="wedges = 'prisms'"):
        refine_hexahedra(lm.box_mesh(1, 1, 1, 1, 1, 1), wedges="prisms")
    with pytest.raises(ValueError, match="levels = -1"):
        refine_hexahedra(lm.box_mesh(1, 1, 1, 1, 1, 1), -1)
    with pytest.raises(ValueError, match="cell_type = 'tetra'"):
        refine_hexahedra(lm.box_mesh(1, 1, 1, 1, 1, 1, "tetra"))
    pyramid = MeshData(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [.5, .5, 1]],
                                float), np.array([[0, 1, 2, 3, 4, 4, 4, 4]]), "hexahedron")
    with pytest.raises(ValueError, match="not a wedge collapse"):
        refine_hexahedra(pyramid)
    md = lm.box_mesh(1, 1, 1, 1, 1, 1)
    md.cells = md.cells[:, [4, 5, 6, 7, 0, 1, 2, 3]]  # inverted: its children too
    with pytest.raises(MeshQualityError, match="non-positive"):
        refine_hexahedra(md)


def test_badin_face_refined():
    from lambdamuscle.models.badin_face import load_badin_face

    folder = require_badin()
    base = load_badin_face(folder)
    fine = load_badin_face(folder, refine=2)
    b, f = base.mesh, fine.mesh
    wedge = valid_wedge_mask(b.cells)[1]
    assert wedge.sum() == 318
    assert f.num_cells == 8 * (b.num_cells - 318) + 6 * 318 == 50100
    counts = np.where(wedge, 6, 8)
    parent = np.repeat(np.arange(b.num_cells), counts)
    np.testing.assert_allclose(np.bincount(parent, _vol(f)), _vol(b), rtol=1e-12)
    assert _vol(f).min() > 0 and not valid_wedge_mask(f.cells)[0].any()
    for name, ids in b.cell_sets.items():
        np.testing.assert_array_equal(np.unique(parent[f.cell_sets[name]]), ids)
        assert len(f.cell_sets[name]) == counts[ids].sum()
    for name, ids in b.node_sets.items():
        assert np.isin(ids, f.node_sets[name]).all()
        assert len(f.node_sets[name]) >= len(ids)
    assert (fine.upper_lip_node, fine.lower_lip_node) == (base.upper_lip_node,
                                                          base.lower_lip_node)
    np.testing.assert_array_equal(f.cell_fibres, b.cell_fibres[parent])
    # the fixed sets stay free of lip nodes
    for name in base.fixed_sets:
        assert not np.isin(f.node_sets[name], f.node_sets["lips"]).any()


def test_generator_parameter_refine(tmp_path):
    from lambdamuscle.modelfile import ModelFileError, build_mesh, load_model
    from lambdamuscle.models import bundled_model_path

    folder = require_badin()
    path = bundled_model_path("badin_face_dfm")
    base = build_mesh(load_model(path, [f'data_folder="{folder}"']))
    md = build_mesh(load_model(path, [f'data_folder="{folder}"', "mesh.parameters.refine=2"]))
    assert md.num_cells == 50100
    assert len(md.cell_sets["muscle"]) >= 6 * len(base.cell_sets["muscle"]) > 0
    assert len(md.node_sets["teeth_surface"]) > len(base.node_sets["teeth_surface"])
    bad = load_model(path, [f'data_folder="{folder}"', "mesh.parameters.refine=3"])
    with pytest.raises(ModelFileError, match=r"mesh.parameters.refine = 3: allowed: 1"):
        build_mesh(bad)
