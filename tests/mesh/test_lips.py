"""The parametric lips model: sets, OO ring and fibres, open slit, volume, Jacobians, sizes."""

from functools import cache
from itertools import combinations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from lambdamuscle.mesh import cell_volumes, check_and_fix_orientation, jacobian_determinants
from lambdamuscle.mesh.lips import LipsGeometry, lips_mesh
from lambdamuscle.mesh.quality import TET10_EDGES

G = LipsGeometry()
CASES = [(ct, r) for ct in ("hexahedron", "tetra10") for r in (1, 2)]
IDS = [f"{ct}-r{r}" for ct, r in CASES]
CELL_SETS = ("all", "tissue", "orbicularis_oris")
NODE_SETS = (
    "bone",
    "outer_edge",
    "front",
    "upper_lip_front",
    "lower_lip_front",
    "upper_lip_point",
    "lower_lip_point",
    "slit_upper",
    "slit_lower",
)
TOL = 1e-9


@cache
def _mesh(cell_type, resolution):
    return lips_mesh(resolution, cell_type)


@pytest.fixture(params=CASES, ids=IDS)
def md(request):
    return _mesh(*request.param).copy()


def test_sets_present_and_partition(md):
    for name in CELL_SETS:
        assert len(md.cell_sets[name]) > 0, name
    for name in NODE_SETS:
        assert len(md.node_sets[name]) > 0, name
        assert md.node_sets[name].dtype == np.int64
    np.testing.assert_array_equal(md.cell_sets["all"], np.arange(md.num_cells))
    tissue, oo = md.cell_sets["tissue"], md.cell_sets["orbicularis_oris"]
    assert len(np.intersect1d(tissue, oo)) == 0
    np.testing.assert_array_equal(np.union1d(tissue, oo), np.arange(md.num_cells))
    assert len(md.node_sets["upper_lip_point"]) == len(md.node_sets["lower_lip_point"]) == 1


def test_boundary_node_sets(md):
    x, y, z = md.points.T
    np.testing.assert_array_equal(md.node_sets["bone"], np.flatnonzero(np.abs(x - G.depth) < TOL))
    np.testing.assert_array_equal(md.node_sets["front"], np.flatnonzero(np.abs(x) < TOL))
    edge = (np.abs(np.abs(y) - G.width / 2) < TOL) | (np.abs(np.abs(z) - G.height / 2) < TOL)
    np.testing.assert_array_equal(md.node_sets["outer_edge"], np.flatnonzero(edge))
    # the block's extent is as specified, and nothing pokes out of it
    np.testing.assert_allclose(md.points.min(axis=0), [0, -G.width / 2, -G.height / 2], atol=TOL)
    np.testing.assert_allclose(
        md.points.max(axis=0), [G.depth, G.width / 2, G.height / 2], atol=TOL
    )
    for name, sign in (("upper_lip_front", 1), ("lower_lip_front", -1)):
        p = md.points[md.node_sets[name]]
        assert np.all(np.abs(p[:, 0]) < TOL)
        assert np.all(sign * p[:, 2] >= G.slit_radius - TOL)
        assert np.all(np.abs(p[:, 1]) <= G.lip_front_halfwidth + TOL)


def test_lip_points(md):
    b = G.slit_radius
    up = md.points[md.node_sets["upper_lip_point"][0]]
    lo = md.points[md.node_sets["lower_lip_point"][0]]
    np.testing.assert_allclose(up, [0.0, 0.0, b], atol=TOL)  # above the slit, at the front
    np.testing.assert_allclose(lo, [0.0, 0.0, -b], atol=TOL)
    assert md.node_sets["upper_lip_point"][0] in md.node_sets["upper_lip_front"]
    assert md.node_sets["lower_lip_point"][0] in md.node_sets["lower_lip_front"]
    assert md.node_sets["upper_lip_point"][0] in md.node_sets["slit_upper"]
    # the most anterior midsagittal node of the lip near the slit: nothing in front of it
    assert md.points[:, 0].min() >= up[0] - TOL


def _face_neighbours(md, cells):
    corners = md.corner_cells()[cells]
    rows = np.repeat(np.arange(len(cells)), corners.shape[1])
    inc = sp.csr_matrix((np.ones(corners.size), (rows, corners.ravel())))
    shared = (inc @ inc.T).tocoo()
    keep = (shared.data >= 3) & (shared.row != shared.col)
    return sp.csr_matrix((np.ones(keep.sum()), (shared.row[keep], shared.col[keep])))


def test_oo_is_a_closed_ring_around_the_slit(md):
    oo = md.cell_sets["orbicularis_oris"]
    c = md.cell_centroids()[oo]
    # angle about the slit centre, in coordinates scaled by the ring's half-extents (the ring
    # is elongated: 0.037 x 0.009 m at its mid-line)
    mid = G.slit_radius + 0.5 * (G.oo_inner + G.oo_outer)
    ang = np.sort(np.degrees(np.arctan2(c[:, 2] / mid, c[:, 1] / (G.slit_core + mid))))
    gaps = np.diff(np.append(ang, ang[0] + 360.0))
    assert gaps.max() < 45.0
    assert np.ptp(ang) > 300.0
    # one connected band of face neighbours
    n_comp, _ = connected_components(_face_neighbours(md, oo), directed=False)
    assert n_comp == 1
    # inside the ring's bounds (tetrahedra: centroids of straight chords, hence the margin)
    d = G.distance_to_slit(c)
    margin = 0.002 if md.cell_type != "hexahedron" else 1e-9
    assert d.min() > G.oo_inner - margin and d.max() < G.oo_outer + 1e-9
    assert c[:, 0].min() > G.oo_front and c[:, 0].max() < G.oo_back
    # a sizeable share of the tissue: the exact ring volume to a few per cent
    v = cell_volumes(md.points, md.cells, md.cell_type)
    assert v[oo].sum() == pytest.approx(G.oo_volume, rel=0.03)


def test_oo_fibres_are_unit_circumferential_and_consistent(md):
    f = md.cell_fibres
    assert f.shape == (md.num_cells, 3)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-12)
    tissue, oo = md.cell_sets["tissue"], md.cell_sets["orbicularis_oris"]
    np.testing.assert_allclose(f[tissue], np.tile([0.0, 1.0, 0.0], (len(tissue), 1)))
    c = md.cell_centroids()[oo]
    fo = f[oo]
    assert np.all(np.abs(fo[:, 0]) < 1e-12)  # in the y-z plane of the ring
    # perpendicular to the radius from the nearest centre of curvature: the slit's core
    # segment (straight parts: the radius is vertical) or the centre of a rounded end
    ends = np.abs(c[:, 1]) > G.slit_core
    centre = np.zeros_like(c)
    centre[ends, 1] = np.sign(c[ends, 1]) * G.slit_core
    centre[~ends, 1] = c[~ends, 1]
    radius = c - centre
    radius[:, 0] = 0.0
    radius /= np.linalg.norm(radius, axis=1)[:, None]
    assert np.abs(np.einsum("ij,ij->i", radius, fo)).max() < 1e-9
    assert ends.any() and (~ends).any()
    # consistently oriented: counter-clockwise about +x seen from the slit centre
    r0 = c.copy()
    r0[:, 0] = 0.0
    circulation = np.cross(r0, fo)[:, 0]
    assert np.all(circulation > 0)
    straight = ~ends
    np.testing.assert_allclose(fo[straight, 1], -np.sign(c[straight, 2]))


def test_slit_is_open(md):
    """No cell bridges the slit: no edge (corner pair) passes through it, and no cell has
    nodes on both lips' slit surfaces."""
    corners = md.corner_cells()
    b = G.slit_radius
    pairs = np.array(list(combinations(range(corners.shape[1]), 2)))
    a, e = md.points[corners[:, pairs[:, 0]]], md.points[corners[:, pairs[:, 1]]]
    for t in np.linspace(0.0, 1.0, 11):
        p = (1 - t) * a + t * e
        d = G.distance_to_slit(p.reshape(-1, 3))
        # straight chords of the rounded ends dip into the slit by at most their sagitta
        assert d.min() > -0.5 * b
    straight = np.abs(md.points[:, 1]) < G.slit_core
    up = np.zeros(md.num_nodes, bool)
    lo = np.zeros(md.num_nodes, bool)
    up[md.node_sets["slit_upper"]] = True
    lo[md.node_sets["slit_lower"]] = True
    up &= straight
    lo &= straight
    assert up.sum() > 0 and lo.sum() > 0
    both = up[md.cells].any(axis=1) & lo[md.cells].any(axis=1)
    assert not both.any()
    # no cell (centroid) in the slit, and the gap at y = 0 is empty of nodes
    assert np.all(G.distance_to_slit(md.cell_centroids()) > 0)
    gap = (np.abs(md.points[:, 1]) < G.slit_core) & (np.abs(md.points[:, 2]) < b - TOL)
    assert not gap.any()


def test_volume_is_block_minus_slit(md):
    v = cell_volumes(md.points, md.cells, md.cell_type)
    assert np.all(v > 0)
    expected = G.depth * (G.width * G.height - G.slit_area)
    assert G.volume == pytest.approx(expected)
    assert v.sum() == pytest.approx(G.volume, rel=0.01)


def test_jacobians_positive(md):
    fixed, report = check_and_fix_orientation(md, repair=False)
    assert len(report.flipped_cells) == 0 and len(report.degenerate_cells) == 0
    assert report.min_scaled_jacobian > 0.02
    for where in ("gauss", "nodes"):
        assert jacobian_determinants(md.points, md.cells, md.cell_type, where).min() > 0
    np.testing.assert_array_equal(fixed.cells, md.cells)


def test_nodes_used_and_distinct(md):
    np.testing.assert_array_equal(np.unique(md.cells), np.arange(md.num_nodes))
    assert len(np.unique(md.points.round(12), axis=0)) == md.num_nodes


def test_tetra10_edge_nodes_in_vtk_order():
    md = _mesh("tetra10", 1)
    p, c = md.points, md.cells
    for slot, (i, j) in enumerate(TET10_EDGES):
        mid = 0.5 * (p[c[:, i]] + p[c[:, j]])
        length = np.linalg.norm(p[c[:, i]] - p[c[:, j]], axis=1)
        off = np.linalg.norm(p[c[:, 4 + slot]] - mid, axis=1) / length
        assert np.median(off) < 1e-12  # interior edges are straight
        assert off.max() < 0.3  # curved boundary edges stay close to their chords


def test_hexahedra_are_structured():
    md = _mesh("hexahedron", 1)
    # every interior node of a structured hex mesh is shared by 8 cells
    counts = np.bincount(md.cells.ravel(), minlength=md.num_nodes)
    assert set(np.unique(counts)) <= {1, 2, 4, 8}
    assert md.num_cells == 400


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra10"])
def test_size_grows_with_resolution(cell_type):
    m1, m2 = _mesh(cell_type, 1), _mesh(cell_type, 2)
    assert m2.num_cells > 1.5 * m1.num_cells and m2.num_nodes > m1.num_nodes
    if cell_type == "hexahedron":
        m3 = lips_mesh(3, cell_type)
        assert m3.num_cells > m2.num_cells
        assert 200 <= m1.num_cells <= 1000 and 1000 <= m2.num_cells <= 3000


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra10"])
def test_deterministic(cell_type):
    a, b = lips_mesh(1, cell_type), lips_mesh(1, cell_type)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.cell_fibres, b.cell_fibres)
    assert a.cell_sets.keys() == b.cell_sets.keys() and a.node_sets.keys() == b.node_sets.keys()
    for k in a.cell_sets:
        np.testing.assert_array_equal(a.cell_sets[k], b.cell_sets[k])
    for k in a.node_sets:
        np.testing.assert_array_equal(a.node_sets[k], b.node_sets[k])


def test_linear_tetra_and_custom_geometry():
    g = LipsGeometry(width=0.06, height=0.04, depth=0.015, slit_half_width=0.015, oo_back=0.01)
    for ct in ("tetra", "hexahedron"):
        md = lips_mesh(1, ct, g)
        check_and_fix_orientation(md, repair=False)
        v = cell_volumes(md.points, md.cells, ct)
        assert v.sum() == pytest.approx(g.volume, rel=0.01)
        assert md.points[:, 1].max() == pytest.approx(0.03)
        assert md.points[md.node_sets["bone"], 0] == pytest.approx(0.015)


def test_respects_an_initialised_gmsh():
    gmsh = pytest.importorskip("gmsh")
    owner = not gmsh.isInitialized()
    if owner:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("caller_model")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.5)
        md = lips_mesh(1, "tetra10")
        assert gmsh.isInitialized()
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 0.5
        assert gmsh.model.getCurrent() == "caller_model"
        np.testing.assert_array_equal(md.cells, _mesh("tetra10", 1).cells)
    finally:
        if owner:
            gmsh.finalize()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"width": -0.1},
        {"depth": float("nan")},
        {"oo_inner": 0.012, "oo_outer": 0.004},
        {"oo_back": 0.03},
        {"width": 0.07},  # the OO ring (0.025 + 0.012) does not fit laterally
        {"slit_height": 0.06},
    ],
)
def test_invalid_geometry(kwargs):
    with pytest.raises(ValueError):
        LipsGeometry(**kwargs)


def test_invalid_arguments():
    with pytest.raises(ValueError, match="resolution"):
        lips_mesh(0)
    with pytest.raises(ValueError, match="resolution"):
        lips_mesh(1.5)
    with pytest.raises(ValueError, match="cell_type"):
        lips_mesh(1, "wedge")
    with pytest.raises(TypeError):
        lips_mesh(1, "hexahedron", params={"width": 0.1})
