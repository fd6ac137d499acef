"""Cells and fibre directions from fibre polylines: the cells a muscle's fibres pass through
or come near, and the direction of the nearest fibre segment at any point.

For a set of polylines (the fibres of one muscle), with segments [a_i, b_i]:

- distance of x to segment i: |x - (a_i + t (b_i - a_i))| with
  t = clip((x - a_i).(b_i - a_i) / |b_i - a_i|^2, 0, 1);
- the fibre direction at x: (b_i - a_i) / |b_i - a_i| of the nearest segment (the sign does
  not matter to a fibre stretch |F a0|);
- the cells of the muscle (:func:`cells_near_polylines`): the cells that contain a point of
  a fibre (each segment sampled at least every ``step``), and the cells whose centroid lies
  within ``radius`` of a fibre (ArtiSynth's ``addElementsNearFibres`` criterion, which
  BadinFemMuscleFaceDemo uses with 6 mm);
- a point is in a cell when it lies in one of the cell's tetrahedra (a hexahedron split into
  six along its 0-6 diagonal; a degenerate hexahedron's collapsed tetrahedra are skipped);
- a point outside every cell is at the distance of the nearest point of the mesh's boundary
  faces (quadrilaterals split into two triangles).

Pure NumPy and SciPy (KD-trees); nothing here imports DOLFINx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.sets import boundary_face_nodes

__all__ = ["PolylineFibres", "cells_near_polylines", "distance_to_boundary", "locate_points",
           "segment_distances"]

#: a hexahedron (VTK order) as six tetrahedra around the 0-6 diagonal
_HEX_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6],
                      [0, 5, 1, 6]])


def _segments(polylines) -> tuple[np.ndarray, np.ndarray]:
    a, b = [], []
    for p in polylines:
        p = np.asarray(p, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            raise ValueError(f"a fibre polyline needs shape (k >= 2, 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("a fibre polyline has non-finite coordinates")
        a.append(p[:-1])
        b.append(p[1:])
    if not a:
        raise ValueError("no fibre polylines")
    a, b = np.vstack(a), np.vstack(b)
    keep = np.linalg.norm(b - a, axis=1) > 0.0
    if not keep.any():
        raise ValueError("the fibre polylines have no segment of non-zero length")
    return a[keep], b[keep]


def segment_distances(x: np.ndarray, a: np.ndarray, b: np.ndarray,
                      chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """(distance, index of the nearest segment) of points x (n, 3) to segments [a_i, b_i]."""
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    dist = np.empty(len(x))
    idx = np.empty(len(x), dtype=np.int64)
    for s in range(0, len(x), chunk):
        xs = x[s:s + chunk]
        num = np.einsum("nij,ij->ni", xs[:, None, :] - a[None], d)
        t = np.clip(np.divide(num, dd, out=np.zeros_like(num), where=dd > 0), 0.0, 1.0)
        r = xs[:, None, :] - (a[None] + t[..., None] * d[None])
        r2 = np.einsum("nij,nij->ni", r, r)
        k = np.argmin(r2, axis=1)
        idx[s:s + chunk] = k
        dist[s:s + chunk] = np.sqrt(r2[np.arange(len(xs)), k])
    return dist, idx


@dataclass
class PolylineFibres:
    """Fibre directions from polylines: ``fibres(x)`` with x of shape (3, n) (DOLFINx's
    layout) or (n, 3) gives (n, 3) unit vectors along the nearest segment."""

    polylines: list

    def __post_init__(self) -> None:
        self.polylines = [np.asarray(p, dtype=float) for p in self.polylines]
        self._a, self._b = _segments(self.polylines)
        d = self._b - self._a
        self._dir = d / np.linalg.norm(d, axis=1)[:, None]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        pts = x.T if x.ndim == 2 and x.shape[0] == 3 and x.shape[1] != 3 else x.reshape(-1, 3)
        _, k = segment_distances(pts, self._a, self._b)
        return self._dir[k]

    def distance(self, x: np.ndarray) -> np.ndarray:
        """Distance (m) of points (n, 3) to the nearest fibre."""
        return segment_distances(x, self._a, self._b)[0]


def _cell_tets(md: MeshData) -> np.ndarray:
    """(n_cells, n_tets, 4) node indices of each cell's tetrahedra."""
    if md.cell_type == "hexahedron":
        return md.cells[:, _HEX_TETS]
    return md.corner_cells()[:, None, :]


class _Geometry:
    """Per-mesh data the searches share: centroids, their KD-tree, boundary triangles."""

    _cache: dict[int, tuple] = {}

    def __init__(self, md: MeshData):
        self.md = md
        self.centroids = md.cell_centroids()
        self.tree = cKDTree(self.centroids)
        self._tris = None

    @classmethod
    def of(cls, md: MeshData) -> _Geometry:
        key = id(md)
        hit = cls._cache.get(key)
        if hit is not None and hit[0] is md.points and hit[1] is md.cells:
            return hit[2]
        g = cls(md)
        cls._cache.clear()
        cls._cache[key] = (md.points, md.cells, g)
        return g

    def triangles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._tris is None:
            faces = boundary_face_nodes(self.md)
            if faces.shape[1] >= 4 and self.md.cell_type == "hexahedron":
                tris = np.vstack([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
            else:
                tris = faces[:, :3]
            P = self.md.points
            self._tris = (P[tris[:, 0]], P[tris[:, 1]], P[tris[:, 2]])
        return self._tris


def locate_points(md: MeshData, x: np.ndarray, candidates: int = 16) -> np.ndarray:
    """The cell containing each point (n, 3), or -1 (searched among the ``candidates``
    cells with the nearest centroids)."""
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    k = min(candidates, md.num_cells)
    _, near = _Geometry.of(md).tree.query(x, k=k)
    near = near.reshape(len(x), k)
    tets = _cell_tets(md)
    out = np.full(len(x), -1, dtype=np.int64)
    P = md.points
    for j in range(k):
        todo = np.flatnonzero(out < 0)
        if len(todo) == 0:
            break
        c = near[todo, j]
        T = P[tets[c]]                      # (m, n_tets, 4, 3)
        M = np.stack([T[:, :, 1] - T[:, :, 0], T[:, :, 2] - T[:, :, 0],
                      T[:, :, 3] - T[:, :, 0]], axis=-1)   # (m, n_tets, 3, 3)
        det = np.linalg.det(M)
        ok = np.abs(det) > 1e-30
        rhs = x[todo][:, None, :] - T[:, :, 0]
        lam = np.zeros(rhs.shape)
        Msafe = np.where(ok[..., None, None], M, np.eye(3))
        lam = np.linalg.solve(Msafe, rhs[..., None])[..., 0]
        tol = -1e-10
        inside = ok & np.all(lam >= tol, axis=-1) & (lam.sum(axis=-1) <= 1.0 - tol)
        hit = inside.any(axis=1)
        out[todo[hit]] = c[hit]
    return out


def _point_triangle_distance(p: np.ndarray, A: np.ndarray, B: np.ndarray,
                             C: np.ndarray) -> float:
    """Smallest distance of one point to triangles (A, B, C) (each (m, 3))."""
    n = np.cross(B - A, C - A)
    nn = np.linalg.norm(n, axis=1)
    good = nn > 0
    best = np.inf
    if good.any():
        nu = n[good] / nn[good, None]
        h = np.einsum("ij,ij->i", p - A[good], nu)
        q = p - h[:, None] * nu
        inside = np.ones(len(q), dtype=bool)
        for U, V in ((A, B), (B, C), (C, A)):
            e = np.cross(V[good] - U[good], q - U[good])
            inside &= np.einsum("ij,ij->i", e, nu) >= 0
        if inside.any():
            best = float(np.abs(h[inside]).min())
    for U, V in ((A, B), (B, C), (C, A)):
        d, _ = segment_distances(p[None], U, V)
        best = min(best, float(d.min()))
    return best


def distance_to_boundary(md: MeshData, x: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (n, 3) to the mesh's boundary surface."""
    A, B, C = _Geometry.of(md).triangles()
    return np.array([_point_triangle_distance(p, A, B, C)
                     for p in np.asarray(x, float).reshape(-1, 3)])


def cells_near_polylines(md: MeshData, polylines, radius: float, step: float = 0.25e-3
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(cells, through): the sorted cells a set of fibres passes through or whose centroid
    lies within ``radius`` (m) of a fibre, and the subset the fibres pass through."""
    if not (np.isfinite(radius) and radius >= 0.0):
        raise ValueError(f"radius = {radius!r}: must be a finite length >= 0 (m)")
    if not (np.isfinite(step) and step > 0.0):
        raise ValueError(f"step = {step!r}: must be a finite length > 0 (m)")
    a, b = _segments(polylines)
    samples = []
    for ai, bi in zip(a, b, strict=True):
        m = max(1, int(np.ceil(np.linalg.norm(bi - ai) / step)))
        t = np.linspace(0.0, 1.0, m + 1)[:, None]
        samples.append(ai + t * (bi - ai))
    pts = np.vstack(samples)
    hit = locate_points(md, pts)
    through = np.unique(hit[hit >= 0])
    if radius > 0.0:
        d, _ = segment_distances(_Geometry.of(md).centroids, a, b)
        near = np.flatnonzero(d <= radius)
    else:
        near = np.zeros(0, dtype=np.int64)
    return np.union1d(through, near).astype(np.int64), through.astype(np.int64)
