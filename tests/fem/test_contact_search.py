"""The geometry of contact (``fem.contact_search``): the closest-point projection onto a
bilinear facet (edges and corners included, from any start), the kept candidate search, and
the contact evaluation with the kept search and warm-started projections against a fresh
search and cold projections at every state (the same to round-off)."""

from __future__ import annotations

import numpy as np
import pytest
from contact_meshes import L, blocks_problem
from scipy.spatial import cKDTree

from lambdamuscle.fem.contact_search import FacetSearch, nearest_of, project, shape_functions


def _warped(P: int, seed: int = 0, warp: float = 0.2):
    rng = np.random.default_rng(seed)
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    X = base[None] + warp * rng.standard_normal((P, 4, 3))
    x = rng.uniform(-0.5, 1.5, (P, 3))
    x[:, 2] = rng.uniform(-0.5, 0.5, P)
    return x, X


def _grid_distance(x: np.ndarray, X: np.ndarray, n: int = 201) -> np.ndarray:
    s = np.linspace(-1.0, 1.0, n)
    XI, ETA = np.meshgrid(s, s)
    N, _, _ = shape_functions(XI.ravel(), ETA.ravel())
    S = np.einsum("gi,pij->pgj", N, X)
    return np.linalg.norm(S - x[:, None, :], axis=2).min(axis=1)


def test_projection_is_the_closest_point_inside_on_edges_and_corners():
    """Random points around random warped facets (most project onto an edge or a corner):
    the distance found is never above the smallest over a 201 x 201 grid of the facet (up
    to the grid's own error), and the iteration has stopped (more iterations change
    nothing)."""
    x, X = _warped(300)
    xi, eta, _, _, d, _ = project(x, X)
    dist = np.linalg.norm(d, axis=1)
    grid = _grid_distance(x, X)
    assert np.all(dist <= grid + 1e-12)
    assert np.mean(dist < grid - 1e-9) > 0.5  # the grid's points are only near the minimum
    on_edge = (np.abs(xi) == 1.0) | (np.abs(eta) == 1.0)
    assert on_edge.mean() > 0.3
    xi2, eta2, *_ = project(x, X, iterations=200, xtol=0.0)
    assert np.max(np.abs(xi2 - xi)) < 1e-10 and np.max(np.abs(eta2 - eta)) < 1e-10


def test_projection_from_a_warm_start_gives_the_same_point():
    """Points near their facets (as contact points are): a start near the answer, or at a
    corner, ends at the same closest point as the start at the centre, to round-off."""
    x, X = _warped(300, seed=1, warp=0.1)
    x[:, 2] *= 0.2
    ref = project(x, X)
    rng = np.random.default_rng(2)
    for start in ((ref[0] + 0.05 * rng.standard_normal(300),
                   ref[1] + 0.05 * rng.standard_normal(300)),
                  (np.ones(300), -np.ones(300))):
        got = project(x, X, start=start)
        for a, b in zip(ref, got, strict=True):
            assert np.max(np.abs(a - b)) < 1e-11


def test_nearest_of_breaks_ties_by_the_candidate_order():
    d = np.array([[2.0, 1.0, 1.0 + 1e-14], [1.0 + 1e-14, 1.0, 3.0], [3.0, 2.0, 1.0]])
    assert nearest_of(d).tolist() == [1, 0, 2]


def test_kept_search_gives_the_fresh_search_candidates():
    """Points and facet centres moved in small random steps: the kept search's k nearest
    centres are a fresh kd-tree query's (same facets, same order) at every state; it
    searched again only after moving past its limit, and it did keep its search."""
    rng = np.random.default_rng(4)
    x = rng.uniform(0.0, 1.0, (200, 3))
    c = rng.uniform(0.0, 1.0, (150, 3))
    fs = FacetSearch(k=8, kept=24, move=0.05)
    for _ in range(40):
        x = x + 0.004 * rng.standard_normal(x.shape)
        c = c + 0.004 * rng.standard_normal(c.shape)
        idx, dist = fs.candidates(x, c)
        dref, iref = cKDTree(c).query(x, k=8)
        assert np.array_equal(idx, iref)
        assert np.allclose(dist, dref, rtol=1e-12, atol=0.0)
    assert fs.reused > 0 and fs.searches > 1
    assert fs.searches + fs.reused == 40


def _evaluate(cs, fresh: bool):
    """The contact state of the current displacement: with the kept search and warm starts,
    or with a fresh search and cold projections (the kept objects left as they were)."""
    if fresh:
        kept = cs._searches, cs.warm_start, cs._last_proj
        cs._searches = [[FacetSearch(k=s.k, kept=s.k, move=0.0) for s in p] for p in kept[0]]
        cs.warm_start = False
    cs._key = None
    cs.update()
    if fresh:
        cs._searches, cs.warm_start, cs._last_proj = kept
    return [[{k: p[k].copy() for k in ("facet", "g", "N", "n", "share", "pressure", "valid")}
             for p in passes] for passes in cs.state]


def test_kept_search_and_warm_start_change_nothing_beyond_roundoff():
    """Two non-matching blocks in contact, moved in 12 steps: smooth random deformations
    (|du| ~ 0.02 h, the size of Newton's updates) and, every third step, the upper block slid
    by 0.4 h across the interface (so the search is kept for some states and redone for
    others): at every state the contact's facets, gaps, normals, shape functions, shares
    and pressures equal those of a fresh search with cold projections (1e-12 relative to
    h, exact for the facets)."""
    pr = blocks_problem(2, 3, 0.02 * L)
    assert pr.solve().converged
    cs = pr.contact
    assert pr.mesh.comm.size == 1  # surface dofs are local ones here
    h = cs._eps[0][1]
    # fewer candidates than facets (the blocks' interfaces have 4 and 9), so that the kept
    # search has a limit and is redone
    cs._searches = [[FacetSearch(k=1, kept=4, move=0.25 * h) for _ in p] for p in cs._searches]
    V, mapping = pr.displacement_space()
    X = V.tabulate_dof_coordinates()
    upper = X[:, 2] > L * (1 + 1e-9)
    rng = np.random.default_rng(5)
    for step in range(12):
        du = np.zeros((len(X), 3))
        for c in range(3):
            k = rng.standard_normal(3) * 2 * np.pi / L
            du[:, c] = 0.02 * h * np.sin(X @ k + rng.uniform(0, 2 * np.pi))
        pr.w.x.array[mapping] += du.ravel()
        if step % 3 == 2:  # the upper block, its interface (surface_b) too, slides
            slide = 0.4 * h * np.array([np.cos(step), np.sin(step), 0.0])
            pr.w.x.array[mapping.reshape(-1, 3)[upper]] += slide
            pr.w.x.array[cs.surfaces[0][1].gdofs - cs._r0] += slide
        pr.w.x.scatter_forward()
        kept = _evaluate(cs, fresh=False)
        ref = _evaluate(cs, fresh=True)
        for pk, pr_ in zip(kept, ref, strict=True):
            for a, b in zip(pk, pr_, strict=True):
                assert np.array_equal(a["valid"], b["valid"])
                v = a["valid"]
                assert v.any()
                assert np.array_equal(a["facet"][v], b["facet"][v])
                for key in ("g", "N", "n", "share"):
                    tol = 1e-12 * (h if key == "g" else 1.0)
                    assert np.max(np.abs(a[key][v] - b[key][v])) <= tol, key
                assert np.allclose(a["pressure"], b["pressure"], rtol=1e-9,
                                   atol=1e-12 * max(1.0, float(np.abs(b["pressure"]).max())))
    searches = [s for p in cs._searches for s in p]
    assert sum(s.reused for s in searches) > 0
    assert sum(s.searches for s in searches) > len(searches)


@pytest.mark.parametrize("bad", [dict(k=0)])
def test_facet_search_needs_a_candidate(bad):
    with pytest.raises(ValueError, match="k = 0"):
        FacetSearch(**bad)
