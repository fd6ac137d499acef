"""Geometry of node-to-surface contact: closest-point projection of points onto bilinear
surface facets, and the candidate (slave node, master facet) pairs.

A facet is four surface nodes in cyclic order (a triangle repeats its last node), with the
bilinear map over (xi, eta) in [-1, 1]^2

    S(xi, eta) = sum_i N_i(xi, eta) x_i,   N_i = (1 + xi_i xi)(1 + eta_i eta) / 4,

ordered so that n = S_xi x S_eta / |S_xi x S_eta| is the body's outward normal. The closest
point of a point x minimises |x - S|^2: Newton's method on

    r = [(S - x) . S_xi, (S - x) . S_eta] = 0,
    H = [[S_xi . S_xi, S_xi . S_eta + (S - x) . S_xieta], [sym., S_eta . S_eta]]

(S_xixi = S_etaeta = 0 for a bilinear map), each iterate clamped to the square, so a point
beyond an edge projects onto the edge. The gap of x over the facet is

    g_N = (x - S(xi*)) . n(xi*)       (< 0: x has penetrated the facet's body).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: the corners of the square in cyclic order
_XI = np.array([-1.0, 1.0, 1.0, -1.0])
_ETA = np.array([-1.0, -1.0, 1.0, 1.0])


def shape_functions(xi: np.ndarray, eta: np.ndarray):
    """(N, N_xi, N_eta), each (P, 4), of the bilinear square at (xi, eta) (P,)."""
    a = 1.0 + np.multiply.outer(xi, _XI)
    b = 1.0 + np.multiply.outer(eta, _ETA)
    return 0.25 * a * b, 0.25 * _XI * b, 0.25 * a * _ETA


def project(x: np.ndarray, X: np.ndarray, iterations: int = 12):
    """Closest points of points x (P, 3) on facets X (P, 4, 3), one facet a point.

    Returns (xi (P,), eta (P,), N (P, 4), n (P, 3) unit normal, d (P, 3) = x - S, the gap
    g = d . n (P,))."""
    P = len(x)
    xi = np.zeros(P)
    eta = np.zeros(P)
    cross = 0.25 * (X[:, 0] - X[:, 1] + X[:, 2] - X[:, 3])  # S_xieta
    for _ in range(iterations):
        N, Nx, Ne = shape_functions(xi, eta)
        S = np.einsum("pi,pij->pj", N, X)
        Sx = np.einsum("pi,pij->pj", Nx, X)
        Se = np.einsum("pi,pij->pj", Ne, X)
        r = S - x
        g1 = np.einsum("pj,pj->p", r, Sx)
        g2 = np.einsum("pj,pj->p", r, Se)
        h11 = np.einsum("pj,pj->p", Sx, Sx)
        h22 = np.einsum("pj,pj->p", Se, Se)
        h12 = np.einsum("pj,pj->p", Sx, Se) + np.einsum("pj,pj->p", r, cross)
        det = h11 * h22 - h12 * h12
        tiny = 1e-14 * (h11 * h22 + 1e-300)
        det = np.where(np.abs(det) > tiny, det, tiny)
        dxi = (h22 * g1 - h12 * g2) / det
        deta = (h11 * g2 - h12 * g1) / det
        xi = np.clip(xi - dxi, -1.0, 1.0)
        eta = np.clip(eta - deta, -1.0, 1.0)
    N, Nx, Ne = shape_functions(xi, eta)
    S = np.einsum("pi,pij->pj", N, X)
    n = np.cross(np.einsum("pi,pij->pj", Nx, X), np.einsum("pi,pij->pj", Ne, X))
    ln = np.linalg.norm(n, axis=1)
    bad = ln < 1e-300
    if bad.any():  # a collapsed corner (triangle apex): the normal of the whole facet
        nf = np.cross(X[bad, 2] - X[bad, 0], X[bad, 3] - X[bad, 1])
        nf += np.cross(X[bad, 1] - X[bad, 0], X[bad, 2] - X[bad, 0])
        n[bad] = nf
        ln[bad] = np.linalg.norm(nf, axis=1)
    n = n / np.where(ln > 0, ln, 1.0)[:, None]
    d = x - S
    return xi, eta, N, n, d, np.einsum("pj,pj->p", d, n)


def facet_normals(X: np.ndarray) -> np.ndarray:
    """Unit normals (F, 3) of facets X (F, 4, 3) at their centres (diagonal cross product)."""
    n = np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1])
    return n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]


def facet_areas(X: np.ndarray) -> np.ndarray:
    """Areas (F,) of the bilinear facets X (F, 4, 3) (2 x 2 Gauss points)."""
    g = 1.0 / np.sqrt(3.0)
    area = np.zeros(len(X))
    for xi in (-g, g):
        for eta in (-g, g):
            _, Nx, Ne = shape_functions(np.array([xi]), np.array([eta]))
            n = np.cross(np.einsum("i,fij->fj", Nx[0], X), np.einsum("i,fij->fj", Ne[0], X))
            area += np.linalg.norm(n, axis=1)
    return area


def nodal_normals(facets: np.ndarray, X: np.ndarray, n_nodes: int) -> np.ndarray:
    """Unit area-weighted normals (n_nodes, 3) at the nodes of facets (F, 4) of geometry X
    (n_nodes, 3); zero at nodes of no facet."""
    Xf = X[facets]
    n = np.cross(Xf[:, 2] - Xf[:, 0], Xf[:, 3] - Xf[:, 1])  # |n| = 2 x area (planar)
    out = np.zeros((n_nodes, 3))
    for k in range(4):
        first = np.ones(len(facets), dtype=bool) if k == 0 else \
            ~np.any(facets[:, :k] == facets[:, k:k + 1], axis=1)
        np.add.at(out, facets[first, k], n[first])
    ln = np.linalg.norm(out, axis=1)
    return out / np.where(ln > 0, ln, 1.0)[:, None]


def closest_facets(x: np.ndarray, facets: np.ndarray, X: np.ndarray, k: int = 8):
    """For each point x (P, 3), its closest point on the surface of ``facets`` (F, 4) over
    geometry X: the best of the k facets with the nearest centres.

    Returns (facet index (P,), xi, eta, N (P, 4), n (P, 3), d = x - S (P, 3), g (P,))."""
    Xf = X[facets]
    k = int(min(k, len(facets)))
    _, cand = cKDTree(Xf.mean(axis=1)).query(x, k=k)
    cand = cand.reshape(len(x), k)
    P = len(x)
    xs = np.repeat(x, k, axis=0)
    xi, eta, N, n, d, g = project(xs, Xf[cand.ravel()])
    dist = np.linalg.norm(d, axis=1).reshape(P, k)
    best = np.argmin(dist, axis=1)
    sel = np.arange(P) * k + best
    return cand[np.arange(P), best], xi[sel], eta[sel], N[sel], n[sel], d[sel], g[sel]


def candidate_pairs(xs: np.ndarray, facets: np.ndarray, X: np.ndarray, radius: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(slave index, facet index) of every point xs (P, 3) and facet whose nearest node
    lies within ``radius`` of it (in the geometry X)."""
    tree = cKDTree(X)
    near = tree.query_ball_point(xs, r=radius)
    node_facets: dict[int, list[int]] = {}
    for f, nodes in enumerate(facets):
        for v in set(nodes.tolist()):
            node_facets.setdefault(v, []).append(f)
    s_idx, f_idx = [], []
    for s, nodes in enumerate(near):
        fs = sorted({f for v in nodes for f in node_facets.get(v, ())})
        s_idx.extend([s] * len(fs))
        f_idx.extend(fs)
    return np.asarray(s_idx, dtype=np.int64), np.asarray(f_idx, dtype=np.int64)
