"""The volumetric self-overlap measure: two blocks of one mesh pushed into each other by a
known depth, a block that only deforms, a fold closed past its hinge (the face crossed
shares a node with the node's ring), wedges, and bad input."""

import numpy as np
import pytest

from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.overlap import _point_triangle_distance, max_overlap, overlap_depths


def two_blocks(gap: float = 1e-3) -> tuple[MeshData, np.ndarray, np.ndarray]:
    """Block A (10 x 10 x 4 mm, 4 x 4 x 2 cells) below block B (the same, 3 x 3 x 2 cells:
    non-matching), ``gap`` apart; returns the mesh and the nodes of A's top and B's bottom."""
    a = box_mesh(0.01, 0.01, 0.004, 4, 4, 2)
    b = box_mesh(0.01, 0.01, 0.004, 3, 3, 2, origin=(0.0, 0.0, 0.004 + gap))
    pts = np.vstack([a.points, b.points])
    cells = np.vstack([a.cells, b.cells + len(a.points)])
    md = MeshData(pts, cells, "hexahedron")
    return md, a.node_sets["zmax"], b.node_sets["zmin"] + len(a.points)


def test_apart_and_touching_blocks_have_no_overlap():
    md, top, bottom = two_blocks(gap=1e-3)
    assert max_overlap(md, md.points) == 0.0
    md, top, bottom = two_blocks(gap=0.0)  # touching, not overlapping
    r = overlap_depths(md, md.points, min_depth=1e-9)
    assert r.max_depth == 0.0 and r.deepest_node == -1


@pytest.mark.parametrize("depth", [1e-4, 3.3e-4, 1.2e-3])
def test_block_pushed_into_the_other_by_a_known_depth(depth):
    md, top, bottom = two_blocks(gap=1e-3)
    x = md.points.copy()
    nb = np.arange(len(md.points)) >= len(box_mesh(0.01, 0.01, 0.004, 4, 4, 2).points)
    x[nb, 2] -= 1e-3 + depth  # B's bottom now lies `depth` inside A
    r = overlap_depths(md, x)
    # B's bottom nodes are inside A, at depth below A's top face; A's top nodes inside B,
    # at depth above B's bottom face
    inner = [i for i, n in enumerate(r.nodes) if n in set(bottom.tolist()) | set(top.tolist())]
    assert r.max_depth == pytest.approx(depth, rel=1e-9)
    got = r.depth[inner]
    # the nodes on the blocks' outer side faces lie on the other block's side faces: touching
    assert np.all(got <= depth * (1 + 1e-9))
    interior = [i for i, n in enumerate(r.nodes) if n in set(bottom.tolist())
                and 0 < x[n, 0] < 0.01 and 0 < x[n, 1] < 0.01]
    assert np.allclose(r.depth[interior], depth, rtol=1e-9)
    assert r.deepest_node in set(bottom.tolist()) | set(top.tolist())
    # the other nodes of the blocks are in no other cell
    far = [i for i, n in enumerate(r.nodes) if abs(x[n, 2] - 0.004) > 2 * depth + 1e-3]
    assert np.all(r.depth[far] == 0.0)


def test_a_deformed_block_alone_does_not_overlap_itself():
    md = box_mesh(0.01, 0.01, 0.01, 4, 4, 4)
    X = md.points
    # a strong but invertible deformation: shear, twist and bulge
    x = X.copy()
    x[:, 0] += 0.5 * X[:, 2]
    th = 40.0 * np.pi / 180.0 * X[:, 2] / 0.01
    c, s = np.cos(th), np.sin(th)
    x[:, 0], x[:, 1] = c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1]
    x[:, 2] *= 1.0 + 0.3 * np.sin(np.pi * X[:, 0] / 0.01)
    assert max_overlap(md, x) == 0.0


def test_a_folded_block_is_found_overlapping_itself():
    md = box_mesh(0.02, 0.004, 0.004, 10, 2, 2)
    X = md.points
    x = X.copy()
    # fold the far half back over the near half, 1 mm too far down: it enters the near half
    far = X[:, 0] > 0.0125
    x[far, 0] = 0.025 - X[far, 0]
    x[far, 2] = 0.007 - X[far, 2]
    # the folded part spans z = 3 .. 7 mm over x = 5 .. 11 mm: its former top (now at
    # z = 3 mm) lies 1 mm inside the near half, whose top (z = 4 mm) lies 1 mm inside it
    r = overlap_depths(md, x)
    assert r.max_depth == pytest.approx(0.001, rel=1e-6)


@pytest.mark.parametrize("drop", [5e-5, 2e-4])
def test_a_fold_closed_past_its_hinge(drop):
    """Two cells joined at one edge, the hinge: A the 1 mm cube [0, 1]^3 mm, B above it,
    its bottom face F running from the hinge (x = 1, z = 1 mm) to x = -0.5 mm at z = 1 mm -
    ``drop`` (widening to y = -0.5 .. 1.5 mm there), its top 1 mm higher. A's top node
    q = (0, 0, 1) mm lies inside B, at the distance drop / sqrt(1.5^2 + drop^2) (mm) from
    the plane of F. F holds the hinge nodes,
    which are in q's ring (A's nodes): the ring exclusion measures to B's far end instead."""
    mm = 1e-3
    a = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    t = drop / mm
    b_new = np.array([[-0.5, -0.5, 1 - t], [-0.5, 1.5, 1 - t],
                      [1, 0, 2], [-0.5, -0.5, 2 - t], [-0.5, 1.5, 2 - t], [1, 1, 2]])
    pts = np.vstack([a, b_new]) * mm
    cells = np.array([[0, 1, 2, 3, 4, 5, 6, 7],
                      [5, 8, 9, 6, 10, 11, 12, 13]])
    md = MeshData(pts, cells, "hexahedron")
    q = 4
    exact = t / np.sqrt(1.5 ** 2 + t * t) * mm
    r = overlap_depths(md, md.points, nodes=np.array([q]))
    assert r.depth[0] == pytest.approx(exact, rel=1e-9)
    assert r.cell[0] == 1
    ring = overlap_depths(md, md.points, nodes=np.array([q]), exclude="ring")
    assert ring.depth[0] == pytest.approx(0.5 * mm, rel=1e-9)  # B's far end, x = -0.5 mm


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_warped_face_by_its_bilinear_centre(side):
    """A 1 mm cube with its top face warped into a saddle (nodes 4 and 6 raised by w = 0.2
    mm): the bilinear face's centre lies at z = 1 + w/2 mm, the diagonal 4-6's midpoint at
    1 + w. A node of a second cube placed eps = 0.02 mm above that centre is outside the
    bilinear face: the face-centred split says so, the diagonal split finds it inside; eps
    below, both find it inside, the face-centred split within eps of the face."""
    mm, w, eps = 1e-3, 0.2, 0.02
    a = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1 + w], [1, 0, 1], [1, 1, 1 + w], [0, 1, 1]], dtype=float)
    z = 1 + w / 2 + side * eps
    b = np.array([[0.5, 0.5, z], [1.5, 0.5, z], [1.5, 1.5, z], [0.5, 1.5, z],
                  [0.5, 0.5, z + 1], [1.5, 0.5, z + 1], [1.5, 1.5, z + 1], [0.5, 1.5, z + 1]])
    md = MeshData(np.vstack([a, b]) * mm, np.array([np.arange(8), 8 + np.arange(8)]),
                  "hexahedron")
    q = np.array([8])
    centred = overlap_depths(md, md.points, nodes=q).depth[0]
    diagonal = overlap_depths(md, md.points, nodes=q, split="diagonal").depth[0]
    assert diagonal > 0.5 * (w / 2 - eps) * mm
    if side > 0:
        assert centred == 0.0
    else:
        assert 0.5 * eps * mm < centred <= eps * mm * (1 + 1e-9)


def test_wedges_as_degenerate_hexahedra():
    # a wedge (a hexahedron with nodes 2 = 3 and 6 = 7) standing 0.2 mm into a block's top,
    # 2 mm or more from its sides
    a = box_mesh(0.01, 0.01, 0.004, 2, 2, 1)
    wedge = np.array([[2e-3, 2e-3, 0.0], [8e-3, 2e-3, 0.0], [8e-3, 8e-3, 0.0],
                      [2e-3, 2e-3, 0.004], [8e-3, 2e-3, 0.004], [8e-3, 8e-3, 0.004]])
    wedge[:, 2] += 0.004 - 2e-4  # 0.2 mm into the block
    pts = np.vstack([a.points, wedge])
    o = len(a.points)
    cell = np.array([[o, o + 1, o + 2, o + 2, o + 3, o + 4, o + 5, o + 5]])
    md = MeshData(pts, np.vstack([a.cells, cell]), "hexahedron")
    r = overlap_depths(md, md.points, nodes=np.arange(o, o + 6))
    assert r.depth[:3] == pytest.approx([2e-4] * 3, rel=1e-9)
    assert np.all(r.depth[3:] == 0.0)


def test_point_triangle_distance_against_brute_force():
    rng = np.random.default_rng(3)
    a, b, c = (rng.normal(size=(200, 3)) for _ in range(3))
    p = 2 * rng.normal(size=(200, 3))
    s, t = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    keep = s + t <= 1
    s, t = s[keep], t[keep]
    brute = np.array([np.linalg.norm(a[i] + s[:, None] * (b[i] - a[i]) + t[:, None]
                                     * (c[i] - a[i]) - p[i], axis=1).min()
                      for i in range(len(p))])
    d = _point_triangle_distance(p, a, b, c)
    assert np.all(d <= brute + 1e-12)
    assert np.allclose(d, brute, atol=2e-2)


def test_bad_input_is_refused():
    md, _, _ = two_blocks()
    with pytest.raises(ValueError, match="shape"):
        overlap_depths(md, md.points[:-1])
    x = md.points.copy()
    x[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        overlap_depths(md, x)
    with pytest.raises(ValueError, match="node indices"):
        overlap_depths(md, md.points, nodes=np.array([len(md.points)]))
    with pytest.raises(ValueError, match=r"exclude = 'cells'; allowed: 'faces', 'ring'"):
        overlap_depths(md, md.points, exclude="cells")
    with pytest.raises(ValueError, match=r"split = 'mid'; allowed: 'face-centred', 'diag"):
        overlap_depths(md, md.points, split="mid")


def test_exported_in_the_package_namespace():
    import lambdamuscle as lm

    md, _, _ = two_blocks(gap=1e-3)
    x = md.points.copy()
    x[len(box_mesh(0.01, 0.01, 0.004, 4, 4, 2).points):, 2] -= 1.5e-3  # 0.5 mm into A
    check = lm.SelfOverlap(md)
    assert check(x).max_depth == pytest.approx(5e-4, rel=1e-9)
    assert lm.overlap_depths(md, x).max_depth == check(x).max_depth
    assert "SelfOverlap" in lm.__all__ and "overlap_depths" in lm.__all__
