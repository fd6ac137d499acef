"""Box and fusiform generators: counts, sets, conformity, orientation, volumes, fibres."""

import numpy as np
import pytest

from lambdamuscle.mesh import (
    boundary_faces,
    box_mesh,
    cell_volumes,
    check_and_fix_orientation,
    fusiform_muscle_mesh,
    jacobian_determinants,
    spindle_radius,
    spindle_volume,
)

CELL_TYPES = ["hexahedron", "tetra", "tetra10"]
L, RM, RE = 0.12, 0.015, 0.005  # a spindle 12 cm long, radius 1.5 cm mid, 0.5 cm at the ends


@pytest.mark.parametrize("cell_type", CELL_TYPES)
def test_box_counts_sets_and_conformity(cell_type):
    nx, ny, nz = 3, 2, 4
    md = box_mesh(0.3, 0.2, 0.4, nx, ny, nz, cell_type)
    n_hex = nx * ny * nz
    n_grid = (nx + 1) * (ny + 1) * (nz + 1)
    assert md.num_cells == (n_hex if cell_type == "hexahedron" else 6 * n_hex)
    if cell_type == "tetra10":
        # grid edges + face diagonals + body diagonals, each once (no duplicate mid-nodes)
        n_edges = nx * (ny + 1) * (nz + 1) + ny * (nx + 1) * (nz + 1) + nz * (nx + 1) * (ny + 1)
        n_diag = nx * ny * (nz + 1) + nx * nz * (ny + 1) + ny * nz * (nx + 1) + n_hex
        assert md.num_nodes == n_grid + n_edges + n_diag
        assert len(np.unique(md.points.round(12), axis=0)) == md.num_nodes
    else:
        assert md.num_nodes == n_grid
    np.testing.assert_array_equal(md.cell_sets["all"], np.arange(md.num_cells))
    for axis, c in enumerate("xyz"):
        lo, hi = md.points[:, axis].min(), md.points[:, axis].max()
        np.testing.assert_array_equal(
            md.node_sets[f"{c}min"], np.flatnonzero(np.isclose(md.points[:, axis], lo))
        )
        np.testing.assert_array_equal(
            md.node_sets[f"{c}max"], np.flatnonzero(np.isclose(md.points[:, axis], hi))
        )
    # conforming: only the faces on the box surface belong to a single cell
    per_quad = 1 if cell_type == "hexahedron" else 2
    n_surface = 2 * (nx * ny + ny * nz + nx * nz) * per_quad
    assert len(boundary_faces(md)[0]) == n_surface
    fixed, report = check_and_fix_orientation(md, repair=False)
    assert len(report.flipped_cells) == 0
    assert report.min_scaled_jacobian > 0.3


def test_box_rejects_bad_arguments():
    with pytest.raises(ValueError, match="nx must be a positive integer"):
        box_mesh(1, 1, 1, 0, 1, 1)
    with pytest.raises(ValueError, match="lz must be a positive"):
        box_mesh(1, 1, -1, 1, 1, 1)
    with pytest.raises(ValueError, match="cell_type"):
        box_mesh(1, 1, 1, 1, 1, 1, "wedge")


def test_spindle_volume_formula():
    x = np.linspace(0, L, 200001)
    r = spindle_radius(x, L, RM, RE)
    numeric = np.pi * np.sum((r[1:] ** 2 + r[:-1] ** 2) / 2 * np.diff(x))
    assert spindle_volume(L, RM, RE) == pytest.approx(numeric, rel=1e-9)
    assert spindle_radius(0.0, L, RM, RE) == pytest.approx(RE)
    assert spindle_radius(L / 2, L, RM, RE) == pytest.approx(RM)


@pytest.mark.parametrize("cell_type", CELL_TYPES)
def test_fusiform_mesh_is_valid(cell_type):
    md = fusiform_muscle_mesh(L, RM, RE, 6, 2, 8, cell_type)
    det = jacobian_determinants(md.points, md.cells, cell_type)
    assert det.min() > 0
    _, report = check_and_fix_orientation(md, repair=False)
    assert len(report.flipped_cells) == 0 and len(report.degenerate_cells) == 0
    np.testing.assert_array_equal(md.cell_sets["all"], np.arange(md.num_cells))
    np.testing.assert_allclose(md.points[md.node_sets["xmin"], 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(md.points[md.node_sets["xmax"], 0], L, atol=1e-15)
    # the rim of the end sections carries r = r_end; the lateral set is on the outer surface
    lat = md.points[md.node_sets["lateral"]]
    rho = np.hypot(lat[:, 1], lat[:, 2])
    assert np.all(rho <= spindle_radius(lat[:, 0], L, RM, RE) * (1 + 1e-12))
    assert np.all(rho >= 0.85 * spindle_radius(lat[:, 0], L, RM, RE))
    if cell_type != "tetra10":
        rim = np.isclose(rho, spindle_radius(lat[:, 0], L, RM, RE), rtol=1e-12)
        assert rim.all()
        # O-grid section: a 3 x 3 node square core and 2 rings of 8 nodes
        assert len(md.node_sets["xmin"]) == 9 + 2 * 8
        assert len(md.node_sets["lateral"]) == 7 * 8


@pytest.mark.parametrize("cell_type", CELL_TYPES)
def test_fusiform_volume_converges(cell_type):
    exact = spindle_volume(L, RM, RE)
    errors = []
    for k in (1, 2, 4):
        md = fusiform_muscle_mesh(L, RM, RE, 4 * k, k, 4 * k, cell_type)
        errors.append(abs(cell_volumes(md.points, md.cells, cell_type).sum() / exact - 1))
    assert errors[2] < 0.03  # within discretisation error
    assert errors[0] / errors[1] > 3.5  # second order (inscribed polygons, chords in x)
    assert errors[1] / errors[2] > 3.5


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetra"])
def test_fusiform_fibres_follow_meridians(cell_type):
    md = fusiform_muscle_mesh(L, RM, RE, 8, 2, 8, cell_type)
    f = md.cell_fibres
    assert f.shape == (md.num_cells, 3)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-14)
    c = md.cell_centroids()
    # meridian through the centroid: x -> (x, y_c r(x) / r(x_c), z_c r(x) / r(x_c))
    h = 1e-6
    rc = spindle_radius(c[:, 0], L, RM, RE)
    dr = (spindle_radius(c[:, 0] + h, L, RM, RE) - spindle_radius(c[:, 0] - h, L, RM, RE)) / 2
    t = np.column_stack([np.full(len(c), h), c[:, 1] * dr / rc, c[:, 2] * dr / rc])
    t /= np.linalg.norm(t, axis=1)[:, None]
    np.testing.assert_allclose(np.einsum("ij,ij->i", f, t), 1.0, atol=1e-8)
    # the fibres open up towards the belly and close towards the tendons
    outward = np.einsum("ij,ij->i", f[:, 1:], c[:, 1:])
    first_half = c[:, 0] < L / 2
    assert np.all(outward[first_half] >= -1e-15)
    assert np.all(outward[~first_half] <= 1e-15)
    assert f[:, 0].min() > 0.5


def test_fusiform_rejects_bad_arguments():
    with pytest.raises(ValueError, match="multiple of 4"):
        fusiform_muscle_mesh(L, RM, RE, 4, 1, 6)
    with pytest.raises(ValueError, match="radius_end"):
        fusiform_muscle_mesh(L, RM, 0.0, 4, 1, 8)
