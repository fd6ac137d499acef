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


def bilinear_coefficients(X: np.ndarray):
    """(a, b, c, d), each (P, 3), of facets X (P, 4, 3) written as
    S(xi, eta) = a + b xi + c eta + d xi eta: a = sum X_i / 4, b = sum xi_i X_i / 4,
    c = sum eta_i X_i / 4, d = sum xi_i eta_i X_i / 4 (so S_xi = b + d eta, S_eta = c + d xi,
    S_xieta = d)."""
    X0, X1, X2, X3 = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
    return (0.25 * (X0 + X1 + X2 + X3), 0.25 * (-X0 + X1 + X2 - X3),
            0.25 * (-X0 - X1 + X2 + X3), 0.25 * (X0 - X1 + X2 - X3))


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def project(x: np.ndarray, X: np.ndarray, iterations: int = 30, xtol: float = 1e-13,
            start: tuple[np.ndarray, np.ndarray] | None = None):
    """Closest points of points x (P, 3) on facets X (P, 4, 3), one facet a point.

    Minimises f = |S(xi, eta) - x|^2 / 2 over the square from the facet's centre (or from
    ``start`` = (xi0, eta0), e.g. the last projection of a point that moved little). Each
    iteration takes the better (smaller f) of two candidates: Newton's step on r = 0
    (module docstring) clamped to the square, and one sweep of exact minimisation along
    xi, then eta (S is linear in each, so each is a convex quadratic in one variable,
    minimised in closed form and clamped). The sweep never increases f, so the iteration
    cannot cycle, and it finds a minimum on an edge of the square, where the clamped
    Newton step does not; near an interior minimum Newton's step wins and converges
    quadratically. A point stops once its iterate moved by at most ``xtol`` (in xi, eta);
    the others go on, to ``iterations`` at most.

    Returns (xi (P,), eta (P,), N (P, 4), n (P, 3) unit normal, d (P, 3) = x - S, the gap
    g = d . n (P,))."""
    P = len(x)
    if start is None:
        xi, eta = np.zeros(P), np.zeros(P)
    else:
        xi = np.clip(np.asarray(start[0], dtype=float), -1.0, 1.0)
        eta = np.clip(np.asarray(start[1], dtype=float), -1.0, 1.0)
    a, b, c, dd = bilinear_coefficients(X)
    todo = np.arange(P)

    def point(at, bt, ct, dt, xt, et):
        return at + bt * xt[:, None] + ct * et[:, None] + dt * (xt * et)[:, None]

    for _ in range(iterations):
        if len(todo) == 0:
            break
        if len(todo) == P:
            xt, et, at, bt, ct, dt, x_t = xi, eta, a, b, c, dd, x
        else:
            xt, et, at, bt, ct, dt, x_t = (xi[todo], eta[todo], a[todo], b[todo], c[todo],
                                           dd[todo], x[todo])
        Sx = bt + dt * et[:, None]
        Se = ct + dt * xt[:, None]
        r = point(at, bt, ct, dt, xt, et) - x_t
        g1 = _dot(r, Sx)
        g2 = _dot(r, Se)
        h11 = _dot(Sx, Sx)
        h22 = _dot(Se, Se)
        h12 = _dot(Sx, Se) + _dot(r, dt)
        det = h11 * h22 - h12 * h12
        tiny = 1e-14 * (h11 * h22 + 1e-300)
        det = np.where(np.abs(det) > tiny, det, tiny)
        nxi = np.clip(xt - (h22 * g1 - h12 * g2) / det, -1.0, 1.0)
        neta = np.clip(et - (h11 * g2 - h12 * g1) / det, -1.0, 1.0)
        rn = point(at, bt, ct, dt, nxi, neta) - x_t
        # the sweep: xi exactly at this eta, then eta exactly at that xi
        cxi = np.clip(xt - g1 / np.maximum(h11, 1e-300), -1.0, 1.0)
        rc = r + Sx * (cxi - xt)[:, None]
        Se_c = ct + dt * cxi[:, None]
        ceta = np.clip(et - _dot(rc, Se_c) / np.maximum(_dot(Se_c, Se_c), 1e-300), -1.0, 1.0)
        rc = rc + Se_c * (ceta - et)[:, None]
        newton = _dot(rn, rn) <= _dot(rc, rc)
        nxi = np.where(newton, nxi, cxi)
        neta = np.where(newton, neta, ceta)
        moved = np.maximum(np.abs(nxi - xt), np.abs(neta - et))
        xi[todo] = nxi
        eta[todo] = neta
        todo = todo[moved > xtol]
    N, _, _ = shape_functions(xi, eta)
    S = point(a, b, c, dd, xi, eta)
    n = np.cross(b + dd * eta[:, None], c + dd * xi[:, None])
    ln = np.linalg.norm(n, axis=1)
    bad = ln < 1e-300
    if bad.any():  # a collapsed corner (triangle apex): the normal of the whole facet
        nf = np.cross(X[bad, 2] - X[bad, 0], X[bad, 3] - X[bad, 1])
        nf += np.cross(X[bad, 1] - X[bad, 0], X[bad, 2] - X[bad, 0])
        n[bad] = nf
        ln[bad] = np.linalg.norm(nf, axis=1)
    n = n / np.where(ln > 0, ln, 1.0)[:, None]
    d = x - S
    return xi, eta, N, n, d, _dot(d, n)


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
    best = nearest_of(np.linalg.norm(d, axis=1).reshape(P, k))
    sel = np.arange(P) * k + best
    return cand[np.arange(P), best], xi[sel], eta[sel], N[sel], n[sel], d[sel], g[sel]


def nearest_of(dist: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Per row of distances (P, k) to the candidate facets (nearest centre first), the
    column of the closest: the first of those within rtol of the row's smallest distance,
    so a point whose closest point is an edge or corner shared by two facets (equal
    distances up to round-off) takes the facet with the nearer centre, whatever the
    round-off."""
    dmin = dist.min(axis=1, keepdims=True)
    return np.argmax(dist <= dmin * (1.0 + rtol), axis=1)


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


def facet_reach(X: np.ndarray) -> float:
    """The largest distance (m) from a facet's centre to its nodes, over facets X (F, 4, 3):
    every point of a bilinear facet (a convex combination of its nodes) lies within it of
    the centre."""
    if len(X) == 0:
        return 0.0
    return float(np.linalg.norm(X - X.mean(axis=1)[:, None, :], axis=2).max())


class FacetSearch:
    """The k facets with the nearest centres of each slave point (as :func:`closest_facets`
    picks them), with the kd-tree search skipped while nothing has moved far.

    A search at positions (x0, c0) (points, facet centres) keeps each point's K > k nearest
    centres, at distances r_1 <= ... <= r_K. While every point and every centre lies within
    m = min(``move``, min_p (r_K - r_k) / 4) of where it was at the search, a centre outside
    the kept K was farther than r_k + 4 m then and is farther than r_k + 2 m now, while the
    old k nearest are within r_k + 2 m now: the current k nearest are among the kept K, and
    sorting the kept K by their current distances gives exactly the k a new search would
    give. Past m, or with new surfaces (other sizes), the search is redone."""

    def __init__(self, k: int = 8, kept: int = 24, move: float = 0.0):
        if int(k) < 1 or int(kept) < int(k) or not (np.isfinite(move) and move >= 0.0):
            raise ValueError(f"FacetSearch: k = {k}, kept = {kept}, move = {move}: k >= 1, "
                             "kept >= k and a finite move >= 0 (m)")
        self.k = int(k)
        self.kept = int(kept)
        #: the movement (m) past which the search is redone (0: a search every time)
        self.move = float(move)
        self._x0: np.ndarray | None = None
        self.searches = 0
        self.reused = 0

    def _search(self, x: np.ndarray, c: np.ndarray) -> None:
        K = int(min(self.kept, len(c)))
        k = int(min(self.k, len(c)))
        dist, idx = cKDTree(c).query(x, k=K)
        dist = dist.reshape(len(x), K)
        self._idx = idx.reshape(len(x), K)
        if len(c) == K:  # every facet kept: valid for any movement
            self._limit = np.inf
        else:
            self._limit = float(np.min(dist[:, K - 1] - dist[:, k - 1])) / 4.0 \
                if len(x) else np.inf
        self._limit = min(self._limit, self.move)
        self._x0, self._c0 = x.copy(), c.copy()
        self.searches += 1

    def _moved(self, x: np.ndarray, c: np.ndarray) -> float:
        dx = np.sqrt(np.max(_dot(x - self._x0, x - self._x0))) if len(x) else 0.0
        dc = np.sqrt(np.max(_dot(c - self._c0, c - self._c0))) if len(c) else 0.0
        return float(max(dx, dc))

    def kept_candidates(self, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The kept candidates (P, K) of points x (P, 3) among the facet centres c (F, 3),
        searched again first when something moved past the limit (class docstring): the
        current k nearest are among them."""
        fresh = (self._x0 is None or self._x0.shape != x.shape or self._c0.shape != c.shape
                 or not self._moved(x, c) <= self._limit)
        if fresh:
            self._search(x, c)
        else:
            self.reused += 1
        return self._idx

    def candidates(self, x: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(facet indices (P, k), centre distances (P, k)) of the k nearest centres c (F, 3)
        of each point x (P, 3), nearest first; equal distances in the kept order (as the
        compiled pass of :mod:`.contact_kernels` orders them)."""
        k = int(min(self.k, len(c)))
        idx = self.kept_candidates(x, c)
        diff = c[idx] - x[:, None, :]
        dist = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]
                       + diff[..., 2] * diff[..., 2])
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]
        return np.take_along_axis(idx, order, axis=1), np.take_along_axis(dist, order, axis=1)
