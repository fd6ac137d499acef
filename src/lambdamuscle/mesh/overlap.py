"""Interpenetration of a deformed mesh with itself: which nodes lie inside tissue of cells
they do not belong to, and how deep.

A contact formulation reports its own gap g_N over the other surface's facets; where a point
projects past that surface's edge (the lips' commissures), g_N is the distance below the
edge's plane, which need not be tissue at all. This module measures the overlap in the
volume, independently of any contact model.

For each query node q at its current position x_q:

- *inside*: x_q lies in a cell that does not hold q (the cells incident to q contain it on
  their boundary). Each hexahedron (VTK order; a wedge as a hexahedron with repeated nodes)
  is split into 24 tetrahedra: each face into 4 triangles about its centre (the mean of its
  4 nodes, the bilinear face's own centre), each joined to the cell's centre; tetrahedra of
  zero volume (the repeated nodes) are dropped, and x_q is inside a tetrahedron (x_0, x_1,
  x_2, x_3) when its barycentric coordinates b = T^-1 (x_q - x_0), T = [x_1 - x_0, x_2 -
  x_0, x_3 - x_0], and 1 - sum(b) are all >= -``tolerance``. The exterior faces are split
  the same way. A split along one diagonal (``split = "diagonal"``: 6 tetrahedra about the
  cell diagonal 0-6, faces into 2 triangles) puts a warped face's centre half its warp w
  (the distance between its diagonals' midpoints) off the bilinear face the finite elements
  have, on one side or the other; the face-centred split is exact at the centre and the
  edges and stays within about w / 8 of it (closure gesture, lower-lip nodes 406 and 1626
  at 0.1-0.15 s: 0.13 mm inside by the diagonal split where the contact's exact gap to the
  bilinear upper-lip face was -0.044 and +0.058 mm).
- *depth*: for a node inside, the distance from x_q to the nearest exterior face of the
  deformed mesh that does not hold q (``exclude = "faces"``, the default), i.e. the surface
  of the tissue it has entered; its own faces around it are left out. Faces are split into
  triangles as above and the point-triangle distance is exact for them. At a fold of the
  surface (the lips' commissures) the face a node crosses may share a node with q's ring
  (the nodes of the cells incident to q) without holding q: ``exclude = "ring"`` left out
  every face with a node in the ring (with ``split = "diagonal"``: the measure before) and
  so measured the distance to the tissue beyond that face (the closure gesture's lower-lip
  node 6308: 0.43-0.68 mm where it lay 0.09 mm past the fold face it had crossed). The
  depth is at most about the distance to the next faces of q's own surface, one cell size,
  which is far above the overlaps it is meant to find.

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
#: which faces the depth leaves out (module docstring)
EXCLUDE = ("faces", "ring")
#: how hexahedra and their faces are split into tetrahedra and triangles (module docstring)
SPLITS = ("face-centred", "diagonal")
#: the faces of a hexahedron (VTK order), each cyclic
_HEX_CELL_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5],
                            [2, 3, 7, 6], [3, 0, 4, 7]])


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
                 tolerance: float = 1e-9, min_depth: float = 0.0, exclude: str = "faces",
                 split: str = "face-centred"):
        if exclude not in EXCLUDE:
            raise ValueError(f"overlap: exclude = {exclude!r}; allowed: "
                             + ", ".join(repr(e) for e in EXCLUDE))
        if split not in SPLITS:
            raise ValueError(f"overlap: split = {split!r}; allowed: "
                             + ", ".join(repr(e) for e in SPLITS))
        self.md = md
        self.tolerance = float(tolerance)
        self.min_depth = float(min_depth)
        self.exclude = exclude
        faces = boundary_face_nodes(md)
        if nodes is None:
            nodes = np.unique(faces)
        nodes = np.asarray(nodes, dtype=np.int64)
        n = md.num_nodes
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= n):
            raise ValueError(f"overlap: node indices must lie in [0, {n}), got "
                             f"[{nodes.min()}, {nodes.max()}]")
        self.nodes = nodes
        self.centred = split == "face-centred" and md.cell_type == "hexahedron"
        self.faces = faces
        if self.centred:
            # virtual points after the nodes: each cell's 6 face centres and its centre,
            # then each exterior face's centre
            nc, nf = len(md.cells), len(faces)
            fc = n + 7 * np.arange(nc)[:, None] + np.arange(6)[None, :]   # (C, 6)
            cc = n + 7 * np.arange(nc) + 6
            loc = _HEX_CELL_FACES
            tets, owner = [], []
            for k in range(6):
                for j in range(4):
                    a, b = md.cells[:, loc[k, j]], md.cells[:, loc[k, (j + 1) % 4]]
                    tets.append(np.column_stack([a, b, fc[:, k], cc]))
                    owner.append(np.arange(nc))
            tets, owner = np.concatenate(tets), np.concatenate(owner)
            distinct = np.array([len(set(t)) == 4 for t in tets.tolist()])
            self.tets, self.owner = tets[distinct], owner[distinct]
            ec = n + 7 * nc + np.arange(nf)
            tri = np.concatenate([np.column_stack([faces[:, j], faces[:, (j + 1) % 4], ec])
                                  for j in range(4)])
            tri_face = np.tile(np.arange(nf), 4)
        else:
            self.tets, self.owner = _tetrahedra(md.cells, md.cell_type)
            tri = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]) \
                if faces.shape[1] == 4 else faces[:, :3]
            tri_face = np.tile(np.arange(len(faces)), 2 if faces.shape[1] == 4 else 1)
        proper = np.array([len(set(t)) == 3 for t in tri.tolist()], dtype=bool)
        self.tri = tri[proper]
        #: per triangle: all the nodes of the exterior face it splits
        self.tri_face_nodes = faces[tri_face[proper]]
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
        if self.centred:
            xc = x[md.cells]
            x = np.concatenate([x, np.concatenate(
                [xc[:, _HEX_CELL_FACES].mean(axis=2), xc.mean(axis=1)[:, None, :]],
                axis=1).reshape(-1, 3), x[self.faces].mean(axis=1)])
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
        """Distance from x_q to the nearest exterior triangle not of a face holding q (or,
        ``exclude = "ring"``, with no node in q's ring)."""
        if self.exclude == "ring":  # with split = "diagonal": the measure before
            ring = self.ring.get(q, np.array([q]))
            held = self.tri_face_nodes if self.centred else tri
        else:
            ring, held = np.array([q]), self.tri_face_nodes
        best = np.inf
        # every triangle within distance r of x_q has its centre within r + size: widen r
        # until the nearest triangle outside the ring lies within it
        while True:
            cand = np.asarray(tree.query_ball_point(x[q], r=r + size), dtype=np.int64)
            if len(cand):
                cand = cand[~np.isin(held[cand], ring).any(axis=1)]
            if len(cand):
                p = np.repeat(x[q][None, :], len(cand), axis=0)
                best = float(_point_triangle_distance(
                    p, x[tri[cand, 0]], x[tri[cand, 1]], x[tri[cand, 2]]).min())
            if best <= r or r > 1e6 * size:
                return best if np.isfinite(best) else 0.0
            r = best if np.isfinite(best) else 2.0 * r


def overlap_depths(md: MeshData, x: np.ndarray, nodes: np.ndarray | None = None,
                   tolerance: float = 1e-9, min_depth: float = 0.0,
                   exclude: str = "faces", split: str = "face-centred") -> OverlapResult:
    """How deep each query node (default: every exterior node) lies inside cells it does not
    belong to, at current node positions ``x`` (n_nodes, 3) of the mesh ``md`` (module
    docstring). Depths below ``min_depth`` (m) are reported as 0."""
    x = np.asarray(x, dtype=float)
    if x.shape != md.points.shape:
        raise ValueError(f"overlap: positions have shape {x.shape}, the mesh's points "
                         f"{md.points.shape}")
    return SelfOverlap(md, nodes, tolerance, min_depth, exclude, split)(x)


def max_overlap(md: MeshData, x: np.ndarray, nodes: np.ndarray | None = None) -> float:
    """The largest depth (m) of :func:`overlap_depths`."""
    return overlap_depths(md, x, nodes).max_depth
