"""Interpenetration of a deformed mesh with itself: which nodes lie inside tissue of cells
they do not belong to, and how deep.

A contact formulation reports its own gap g_N over the other surface's facets; where a point
projects past that surface's edge (the lips' commissures), g_N is the distance below the
edge's plane, which need not be tissue at all. This module measures the overlap in the
volume, independently of any contact model.

For each query node q at its current position x_q:

- *inside*: x_q lies in a cell that does not hold q (the cells incident to q contain it on
  their boundary). Each hexahedron (VTK order; a wedge as a hexahedron with repeated nodes)
  is split into the six tetrahedra around its diagonal 0-6, tetrahedra of zero volume (the
  repeated nodes) are dropped, and x_q is inside a tetrahedron (x_0, x_1, x_2, x_3) when its
  barycentric coordinates b = T^-1 (x_q - x_0), T = [x_1 - x_0, x_2 - x_0, x_3 - x_0], and
  1 - sum(b) are all >= -``tolerance``. The split of a curved (non-planar) face differs
  between neighbours by the face's warp, second order in the cell size; the depth threshold
  below keeps that out.
- *depth*: for a node inside, the distance from x_q to the nearest exterior face of the
  deformed mesh that has no node in q's ring (the nodes of the cells incident to q), i.e.
  the surface of the tissue it has entered (its own surface around it is left out). Faces are
  split into two triangles and the point-triangle distance is exact for them.

``overlap_depths`` returns the depth of every query node (0 where it is not inside) and
``max_overlap`` the largest. A node whose depth is below ``min_depth`` counts as touching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.sets import boundary_face_nodes

__all__ = ["OverlapResult", "SelfOverlap", "max_overlap", "overlap_depths"]

#: the six tetrahedra of a hexahedron (VTK order) around the diagonal 0-6
_HEX_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6],
                      [0, 5, 1, 6]])


@dataclass
class OverlapResult:
    """Per query node: ``depth`` (m, 0 where it is in no other cell) and ``cell`` (the index
    of a cell holding it, -1 where none)."""

    nodes: np.ndarray
    depth: np.ndarray
    cell: np.ndarray

    @property
    def max_depth(self) -> float:
        return float(self.depth.max()) if len(self.depth) else 0.0

    @property
    def deepest_node(self) -> int:
        """The query node of the largest depth (-1 when none is inside)."""
        if not len(self.depth) or self.depth.max() <= 0.0:
            return -1
        return int(self.nodes[int(np.argmax(self.depth))])


def _tetrahedra(cells: np.ndarray, cell_type: str) -> tuple[np.ndarray, np.ndarray]:
    """(tetrahedra (T, 4) node indices, their cell (T,))."""
    if cell_type == "hexahedron":
        tets = cells[:, _HEX_TETS].reshape(-1, 4)
        owner = np.repeat(np.arange(len(cells)), len(_HEX_TETS))
    else:
        tets = cells[:, :4]
        owner = np.arange(len(cells))
    distinct = np.array([len(set(t)) == 4 for t in tets.tolist()])
    return tets[distinct], owner[distinct]


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                             ) -> np.ndarray:
    """|p - closest point of triangle abc| for rows of (n, 3) arrays."""
    n = np.cross(b - a, c - a)
    area2 = np.einsum("ij,ij->i", n, n)
    good = area2 > 0
    out = np.full(len(p), np.inf)
    # the plane, where the projection falls inside
    nn = np.where(good[:, None], n / np.sqrt(np.where(good, area2, 1.0))[:, None], 0.0)
    h = np.einsum("ij,ij->i", p - a, nn)
    q = p - h[:, None] * nn
    inside = good.copy()
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, q - u), n) >= 0.0
    out[inside] = np.abs(h[inside])
    # the edges
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        ee = np.einsum("ij,ij->i", e, e)
        t = np.clip(np.einsum("ij,ij->i", p - u, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        d = np.linalg.norm(p - (u + t[:, None] * e), axis=1)
        out = np.minimum(out, d)
    return out


class SelfOverlap:
    """:func:`overlap_depths` for one mesh and query node set, its topology prepared once
    (the tetrahedra, the exterior triangles, each node's ring) for many states."""

    def __init__(self, md: MeshData, nodes: np.ndarray | None = None,
                 tolerance: float = 1e-9, min_depth: float = 0.0):
        self.md = md
        self.tolerance = float(tolerance)
        self.min_depth = float(min_depth)
        faces = boundary_face_nodes(md)
        if nodes is None:
            nodes = np.unique(faces)
        nodes = np.asarray(nodes, dtype=np.int64)
        n = md.num_nodes
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= n):
            raise ValueError(f"overlap: node indices must lie in [0, {n}), got "
                             f"[{nodes.min()}, {nodes.max()}]")
        self.nodes = nodes
        self.tets, self.owner = _tetrahedra(md.cells, md.cell_type)
        tri = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]) \
            if faces.shape[1] == 4 else faces[:, :3]
        self.tri = tri[[len(set(t)) == 3 for t in tri.tolist()]]
        incident: dict[int, list[int]] = {}
        wanted = set(nodes.tolist())
        for c, row in enumerate(md.cells.tolist()):
            for v in set(row) & wanted:
                incident.setdefault(v, []).append(c)
        #: per query node: the nodes of its cells (its own surface around it is left out)
        self.ring = {v: np.unique(md.cells[cs]) for v, cs in incident.items()}

    def __call__(self, x: np.ndarray) -> OverlapResult:
        md, nodes = self.md, self.nodes
        x = np.asarray(x, dtype=float)
        if x.shape != md.points.shape:
            raise ValueError(f"overlap: positions have shape {x.shape}, the mesh's points "
                             f"{md.points.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("overlap: the positions hold NaN or inf")
        depth = np.zeros(len(nodes))
        holder = np.full(len(nodes), -1, dtype=np.int64)
        if not len(nodes):
            return OverlapResult(nodes, depth, holder)
        tets, owner = self.tets, self.owner
        X = x[tets]
        T = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=2)
        det = np.linalg.det(T)
        scale = np.abs(T).max(axis=(1, 2)) ** 3
        keep = np.abs(det) > 1e-12 * scale
        owner, X, T = owner[keep], X[keep], T[keep]
        centre = X.mean(axis=1)
        radius = np.linalg.norm(X - centre[:, None, :], axis=2).max(axis=1)
        # the query nodes within each tetrahedron's ball about its centroid
        near = cKDTree(x[nodes]).query_ball_point(centre, r=radius * (1 + 1e-9))
        counts = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(near))
        t_idx = np.repeat(np.arange(len(near)), counts)
        q_idx = np.concatenate([np.asarray(n, dtype=np.int64) for n in near if n]) \
            if counts.any() else np.zeros(0, dtype=np.int64)
        if len(q_idx):
            # not a cell that holds the node
            own = np.any(md.cells[owner[t_idx]] == nodes[q_idx][:, None], axis=1)
            q_idx, t_idx = q_idx[~own], t_idx[~own]
            b = np.linalg.solve(T[t_idx], (x[nodes[q_idx]] - X[t_idx, 0])[..., None])[..., 0]
            inside = np.all(b >= -self.tolerance, axis=1) & \
                (b.sum(axis=1) <= 1.0 + self.tolerance)
            holder[q_idx[inside]] = owner[t_idx[inside]]
        hit = np.flatnonzero(holder >= 0)
        if len(hit):
            tri = self.tri
            centres = x[tri].mean(axis=1)
            size = float(np.linalg.norm(x[tri] - centres[:, None, :], axis=2).max())
            tree = cKDTree(centres)
            r0 = max(float(radius.max()), 1e-12)
            for k in hit:
                depth[k] = self._depth(x, int(nodes[k]), tree, tri, size, r0)
        depth[depth < self.min_depth] = 0.0
        holder[depth <= 0.0] = -1
        return OverlapResult(nodes, depth, holder)

    def _depth(self, x, q: int, tree, tri, size: float, r: float) -> float:
        """Distance from x_q to the nearest exterior triangle with no node in q's ring."""
        ring = self.ring.get(q, np.array([q]))
        best = np.inf
        # every triangle within distance r of x_q has its centre within r + size: widen r
        # until the nearest triangle outside the ring lies within it
        while True:
            cand = np.asarray(tree.query_ball_point(x[q], r=r + size), dtype=np.int64)
            if len(cand):
                cand = cand[~np.isin(tri[cand], ring).any(axis=1)]
            if len(cand):
                p = np.repeat(x[q][None, :], len(cand), axis=0)
                best = float(_point_triangle_distance(
                    p, x[tri[cand, 0]], x[tri[cand, 1]], x[tri[cand, 2]]).min())
            if best <= r or r > 1e6 * size:
                return best if np.isfinite(best) else 0.0
            r = best if np.isfinite(best) else 2.0 * r


def overlap_depths(md: MeshData, x: np.ndarray, nodes: np.ndarray | None = None,
                   tolerance: float = 1e-9, min_depth: float = 0.0) -> OverlapResult:
    """How deep each query node (default: every exterior node) lies inside cells it does not
    belong to, at current node positions ``x`` (n_nodes, 3) of the mesh ``md`` (module
    docstring). Depths below ``min_depth`` (m) are reported as 0."""
    x = np.asarray(x, dtype=float)
    if x.shape != md.points.shape:
        raise ValueError(f"overlap: positions have shape {x.shape}, the mesh's points "
                         f"{md.points.shape}")
    return SelfOverlap(md, nodes, tolerance, min_depth)(x)


def max_overlap(md: MeshData, x: np.ndarray, nodes: np.ndarray | None = None) -> float:
    """The largest depth (m) of :func:`overlap_depths`."""
    return overlap_depths(md, x, nodes).max_depth
