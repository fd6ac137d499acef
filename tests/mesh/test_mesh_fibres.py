"""Fibre fields: constants, functions, polylines, centroid loops, error messages."""

import numpy as np
import pytest

from lambdamuscle.mesh import (
    FibreError,
    MeshData,
    box_mesh,
    constant_fibres,
    fibres_from_function,
    fibres_from_polyline,
    loop_through_centroids,
    ring_fibres,
)


def test_constant_fibres():
    f = constant_fibres([0, 3.0, 4.0], 5)
    assert f.shape == (5, 3)
    np.testing.assert_allclose(f, [[0, 0.6, 0.8]] * 5)
    with pytest.raises(FibreError, match="zero or non-finite length"):
        constant_fibres([0, 0, 0], 3)


def test_fibres_from_function():
    pts = np.random.default_rng(0).normal(size=(20, 3))
    f = fibres_from_function(lambda x: 2 * x, pts)
    np.testing.assert_allclose(f, pts / np.linalg.norm(pts, axis=1)[:, None])

    def with_zero(x):
        v = np.ones_like(x)
        v[[3, 11]] = 0.0
        v[7] = np.nan
        return v

    with pytest.raises(FibreError, match=r"3 fibre direction\(s\).* points \[3, 7, 11\]"):
        fibres_from_function(with_zero, pts)
    with pytest.raises(FibreError, match="same shape"):
        fibres_from_function(lambda x: x[:, :2], pts)


def _circle(n, radius=2.0):
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([radius * np.cos(t), radius * np.sin(t), np.zeros(n)])


def _angles(f, exact):
    return np.arccos(np.clip(np.einsum("ij,ij->i", f, exact), -1, 1))


@pytest.mark.parametrize("n", [50, 200])
def test_polyline_tangent_of_a_circle(n):
    rng = np.random.default_rng(1)
    theta = rng.uniform(0, 2 * np.pi, 500)
    exact = np.column_stack([-np.sin(theta), np.cos(theta), np.zeros(500)])
    on = np.column_stack([2 * np.cos(theta), 2 * np.sin(theta), np.zeros(500)])
    f_on = fibres_from_polyline(_circle(n), on, closed=True)
    assert _angles(f_on, exact).max() <= np.pi / n * 1.01  # half the turn between chords
    rho = 2.0 * rng.uniform(0.8, 1.2, 500)
    q = np.column_stack([rho * np.cos(theta), rho * np.sin(theta), rng.uniform(-0.1, 0.1, 500)])
    f = fibres_from_polyline(_circle(n), q, closed=True)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-14)
    angle = _angles(f, exact)
    assert angle.max() <= 2 * np.pi / n * 1.01  # off the curve: at most one chord's turn
    assert np.median(angle) < np.pi / n
    angle_s = _angles(fibres_from_polyline(_circle(n), on, closed=True, smooth=True), exact)
    assert angle_s.max() < 0.1 * np.pi / n  # interpolated tangents: second order
    # an open polyline of the same points misses the closing chord
    open_f = fibres_from_polyline(_circle(n), q, closed=False)
    assert np.einsum("ij,ij->i", open_f, exact).min() > 0  # still oriented along the curve


def test_polyline_errors():
    with pytest.raises(FibreError, match="no segment of non-zero length"):
        fibres_from_polyline(np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(FibreError, match=r"polyline points \[1\] have non-finite"):
        fibres_from_polyline([[0, 0, 0], [np.nan, 0, 0], [1, 0, 0]], np.zeros((2, 3)))
    with pytest.raises(FibreError, match=r"query points \[0\] have non-finite"):
        fibres_from_polyline([[0, 0, 0], [1, 0, 0]], [[np.inf, 0, 0]])
    # repeated points are skipped, not zero-length tangents
    f = fibres_from_polyline([[0, 0, 0], [0, 0, 0], [1, 0, 0]], [[0.5, 0.1, 0]])
    np.testing.assert_allclose(f, [[1, 0, 0]])


def _ring_mesh(n_around=24, tilt=0.3):
    """A ring of hexahedra around the z axis (tilted about x), as a hex mesh."""
    t = 2 * np.pi * np.arange(n_around) / n_around
    r_in, r_out, h = 1.0, 1.3, 0.2
    layers = []
    for z in (0.0, h):
        for r in (r_in, r_out):
            layers.append(np.column_stack([r * np.cos(t), r * np.sin(t), np.full_like(t, z)]))
    pts = np.vstack(layers)  # index: layer * n + i; layers (z0 in, z0 out, z1 in, z1 out)
    rot = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    pts = pts @ rot.T + [0.5, -0.2, 3.0]
    i = np.arange(n_around)
    j = (i + 1) % n_around
    n = n_around
    cells = np.column_stack([i, n + i, n + j, j, 2 * n + i, 3 * n + i, 3 * n + j, 2 * n + j])
    md = MeshData(pts, cells, "hexahedron")
    rng = np.random.default_rng(2)
    md.cell_sets["ring"] = np.sort(rng.permutation(n_around))
    return md, rot


def test_loop_through_centroids_and_ring_fibres():
    md, rot = _ring_mesh()
    loop = loop_through_centroids(md, "ring")
    assert loop.shape == (24, 3)
    seg = np.diff(np.vstack([loop, loop[:1]]), axis=0)
    seg /= np.linalg.norm(seg, axis=1)[:, None]
    assert (np.einsum("ij,ij->i", seg, np.roll(seg, -1, axis=0)) > 0.9).all()  # no zigzag
    f = ring_fibres(md, "ring")
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-14)
    c = md.cell_centroids()
    radial = c - c.mean(axis=0)
    assert (
        np.abs(np.einsum("ij,ij->i", f, radial / np.linalg.norm(radial, axis=1)[:, None])).max()
        < 0.15
    )
    normal = rot @ [0, 0, 1.0]
    assert np.abs(f @ normal).max() < 1e-12  # in the ring's plane
    # counter-clockwise about the plane normal whose largest component is positive
    assert np.all(np.cross(radial, f) @ normal > 0)
    nearest = loop_through_centroids(md, "ring", order="nearest")
    assert {tuple(p) for p in nearest.round(12)} == {tuple(p) for p in loop.round(12)}
    with pytest.raises(ValueError, match="order must be"):
        loop_through_centroids(md, "ring", order="random")


def test_loop_skips_degenerate_cells_and_reports_small_sets():
    md, _ = _ring_mesh(8)
    md.cells[0, 3] = md.cells[0, 2]  # make cell 0 a (bad) degenerate cell: skipped
    md.cells[0, 7] = md.cells[0, 6]
    assert loop_through_centroids(md, "ring").shape == (7, 3)
    assert loop_through_centroids(md, "ring", skip_degenerate=False).shape == (8, 3)
    md.cell_sets["two"] = np.array([1, 2])
    with pytest.raises(FibreError, match="'two' has 2 usable cells"):
        loop_through_centroids(md, "two")
    with pytest.raises(KeyError, match="did you mean 'ring'"):
        loop_through_centroids(md, "rings")


def test_box_fibres_stay_unit():
    md = box_mesh(1, 1, 1, 2, 2, 2)
    md.cell_fibres = constant_fibres([1, 1, 0], md.num_cells)
    np.testing.assert_allclose(np.linalg.norm(md.cell_fibres, axis=1), 1.0)
