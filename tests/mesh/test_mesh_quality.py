"""Jacobians, volumes, orientation repair and refusal of bad cells (lambdamuscle.mesh.quality)."""

import numpy as np
import pytest

from lambdamuscle.mesh import (
    MeshData,
    MeshQualityError,
    box_mesh,
    cell_volumes,
    check_and_fix_orientation,
    jacobian_determinants,
)
from lambdamuscle.mesh.quality import FLIP_PERMUTATION, quadrature_rule

UNIT_HEX = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    dtype=float,
)
UNIT_TET = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TET10_EDGES = [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)]


def straight_tet10(corners):
    mids = [(corners[a] + corners[b]) / 2 for a, b in TET10_EDGES]
    return np.vstack([corners, mids])


@pytest.mark.parametrize("h", [1.0, 0.25, 3e-3])
def test_unit_cube_hex_jacobian_is_one_eighth(h):
    det = jacobian_determinants(h * UNIT_HEX, np.arange(8)[None], "hexahedron")
    assert det.shape == (1, 8)
    np.testing.assert_allclose(det, h**3 / 8, rtol=1e-13)
    corner = jacobian_determinants(h * UNIT_HEX, np.arange(8)[None], "hexahedron", where="nodes")
    np.testing.assert_allclose(corner, h**3 / 8, rtol=1e-13)


def test_box_hex_jacobian_and_weights():
    det = jacobian_determinants(UNIT_HEX * [2.0, 3.0, 5.0], np.arange(8)[None], "hexahedron")
    np.testing.assert_allclose(det, 30.0 / 8)
    _, w = quadrature_rule("hexahedron")
    assert det @ w == pytest.approx(30.0)


def test_tet_jacobians():
    det = jacobian_determinants(UNIT_TET, np.arange(4)[None], "tetra")
    np.testing.assert_allclose(det, 1.0)
    assert det.shape == (1, 4)
    det10 = jacobian_determinants(straight_tet10(2 * UNIT_TET), np.arange(10)[None], "tetra10")
    np.testing.assert_allclose(det10, 8.0)
    nodes10 = jacobian_determinants(
        straight_tet10(2 * UNIT_TET), np.arange(10)[None], "tetra10", where="nodes"
    )
    np.testing.assert_allclose(nodes10, 8.0)


def test_curved_tet10_volume_is_exact():
    # moving edge node 4 (edge 0-1) by d in y: x = xi + d e_y N_4, so det J = 1 + d dN_4/dy
    # and V = 1/6 + d int_faces N_4 n_y = 1/6 - d (4 x 1/12 x 1/2) = (1 - d)/6, exactly
    pts = straight_tet10(UNIT_TET)
    d = 0.1
    pts[4, 1] += d
    v = cell_volumes(pts, np.arange(10)[None], "tetra10")
    assert v[0] == pytest.approx((1 - d) / 6, rel=1e-13)


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra", "tetra10"])
def test_box_volume_sums(cell_type):
    md = box_mesh(0.3, 0.2, 0.1, 3, 4, 2, cell_type, origin=(1.0, -2.0, 0.5))
    det = jacobian_determinants(md.points, md.cells, cell_type)
    assert det.min() > 0
    assert cell_volumes(md.points, md.cells, cell_type).sum() == pytest.approx(0.006, rel=1e-12)


def _mapped_volume(n, cell_type):
    # the unit cube bent into a quarter of a thick-walled cylinder, radii 1..2, height 1:
    # (x, y, z) -> ((1 + x) cos(pi y / 2), (1 + x) sin(pi y / 2), z), V = 3 pi / 4
    md = box_mesh(1, 1, 1, n, n, 1, cell_type)
    x, y, z = md.points.T
    t = 0.5 * np.pi * y
    mapped = np.column_stack([(1 + x) * np.cos(t), (1 + x) * np.sin(t), z])
    assert jacobian_determinants(mapped, md.cells, cell_type).min() > 0
    return cell_volumes(mapped, md.cells, cell_type).sum()


@pytest.mark.parametrize(("cell_type", "min_rate"), [("hexahedron", 3.8), ("tetra10", 12.0)])
def test_curved_volume_converges(cell_type, min_rate):
    # chords of the arcs: O(h^2) for the trilinear map, O(h^4) for the quadratic one
    errors = [abs(_mapped_volume(n, cell_type) - 0.75 * np.pi) for n in (2, 4, 8)]
    assert errors[0] / errors[1] > min_rate
    assert errors[1] / errors[2] > min_rate


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra", "tetra10"])
def test_inverted_cells_are_repaired(cell_type):
    md = box_mesh(1, 1, 1, 2, 2, 2, cell_type)
    bad = np.array([0, 3, md.num_cells - 1])
    broken = md.copy()
    broken.cells[bad] = broken.cells[bad][:, FLIP_PERMUTATION[cell_type]]
    assert (jacobian_determinants(broken.points, broken.cells, cell_type)[bad] < 0).all()
    fixed, report = check_and_fix_orientation(broken)
    np.testing.assert_array_equal(report.flipped_cells, bad)
    np.testing.assert_array_equal(fixed.cells, md.cells)  # the flips are involutions
    assert report.min_jacobian > 0
    assert len(report.degenerate_cells) == 0
    # the input was not modified
    assert (jacobian_determinants(broken.points, broken.cells, cell_type)[bad] < 0).all()
    with pytest.raises(MeshQualityError, match=r"inverted \(repair=True reverses them\)"):
        check_and_fix_orientation(broken, repair=False)


def test_twisted_hex_raises_with_cell_index():
    md = box_mesh(1, 1, 1, 2, 1, 1)
    pts = md.points.copy()
    c = md.cells[1]
    # swap the positions of top nodes 6 and 7 of cell 1: a bow-tie top face
    twisted = md.copy()
    twisted.cells[1, [6, 7]] = c[[7, 6]]
    det = jacobian_determinants(pts, twisted.cells, "hexahedron")[1]
    assert det.min() < 0 < det.max()
    with pytest.raises(MeshQualityError, match=r"cells \[1\]") as e:
        check_and_fix_orientation(twisted)
    assert "mixed-sign" in str(e.value)
    assert "Allowed" in str(e.value)


def test_flat_cells_raise():
    flat_tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1e-12]])
    pts = np.vstack([UNIT_TET + 5, flat_tet])
    md = MeshData(pts, [[0, 1, 2, 3], [4, 5, 6, 7]], "tetra", cell_ids=[10, 20])
    with pytest.raises(MeshQualityError, match=r"cells \[1\] \(original ids \[20\]\)") as e:
        check_and_fix_orientation(md)
    assert "flat" in str(e.value)
    # a hexahedron squashed to zero height (distinct nodes)
    squashed = UNIT_HEX.copy()
    squashed[4:, 2] = 0.0
    md = MeshData(squashed, np.arange(8)[None], "hexahedron")
    with pytest.raises(MeshQualityError, match=r"cells \[0\]"):
        check_and_fix_orientation(md)


def _wedge_mesh():
    # the unit cube cut along the diagonal plane through edges 0-4 and 2-6: two prisms,
    # written as hexahedra with nodes 2 = 3 and 6 = 7
    cells = np.array([[0, 1, 2, 2, 4, 5, 6, 6], [0, 2, 3, 3, 4, 6, 7, 7]])
    return MeshData(UNIT_HEX.copy(), cells, "hexahedron")


def test_wedges_are_allowed_and_reported():
    md = _wedge_mesh()
    fixed, report = check_and_fix_orientation(md)
    np.testing.assert_array_equal(report.degenerate_cells, [0, 1])
    assert len(report.flipped_cells) == 0
    det = jacobian_determinants(md.points, md.cells, "hexahedron")
    assert det.min() > 0
    assert cell_volumes(md.points, md.cells, "hexahedron").sum() == pytest.approx(1.0)
    corner = jacobian_determinants(md.points, md.cells, "hexahedron", where="nodes")
    np.testing.assert_allclose(corner[:, [2, 3, 6, 7]], 0.0, atol=1e-15)  # collapsed corners
    # inverted wedges are repaired too
    inv = md.copy()
    inv.cells[:] = inv.cells[:, FLIP_PERMUTATION["hexahedron"]]
    fixed, report = check_and_fix_orientation(inv)
    np.testing.assert_array_equal(report.flipped_cells, [0, 1])
    np.testing.assert_array_equal(report.degenerate_cells, [0, 1])
    np.testing.assert_array_equal(fixed.cells, md.cells)


def test_invalid_repeated_nodes_are_refused():
    md = _wedge_mesh()
    bad = md.copy()
    bad.cells[1] = [0, 1, 2, 3, 4, 5, 0, 7]  # node 6 -> 0: a diagonal, not an edge collapse
    with pytest.raises(MeshQualityError, match=r"not a wedge collapse: cells \[1\]"):
        check_and_fix_orientation(bad)
    pyramid = md.copy()
    pyramid.cells[0] = [0, 1, 2, 3, 4, 4, 4, 4]
    with pytest.raises(MeshQualityError, match=r"cells \[0\]"):
        check_and_fix_orientation(pyramid)
    tets = MeshData(UNIT_TET, [[0, 1, 2, 3], [0, 1, 2, 2]], "tetra")
    with pytest.raises(MeshQualityError, match=r"repeated nodes .* cells \[1\]"):
        check_and_fix_orientation(tets)


def test_non_finite_coordinates_are_refused():
    md = box_mesh(1, 1, 1, 1, 1, 1)
    md.points[5, 1] = np.nan
    with pytest.raises(MeshQualityError, match=r"node index 5 \(id 6\)"):
        check_and_fix_orientation(md)
    md.points[5, 1] = np.inf
    with pytest.raises(MeshQualityError, match="non-finite"):
        check_and_fix_orientation(md)


def test_node_index_out_of_range():
    md = MeshData(UNIT_TET, [[0, 1, 2, 7]], "tetra")
    with pytest.raises(MeshQualityError, match=r"outside 0\.\.3"):
        check_and_fix_orientation(md)


def test_meshdata_validates_shapes():
    with pytest.raises(ValueError, match=r"shape \(n, 8\)"):
        MeshData(UNIT_HEX, [[0, 1, 2, 3]], "hexahedron")
    with pytest.raises(ValueError, match="unknown cell_type"):
        MeshData(UNIT_HEX, [[0, 1, 2, 3]], "quad")
