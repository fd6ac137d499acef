"""Uniform refinement of hexahedral meshes: every hexahedron into 8; every wedge (a prism
written as a degenerate hexahedron) into 6 hexahedra (the default) or into 8 wedges.

**Hexahedron** (VTK order, reference corners (0|2, 0|2, 0|2) on the lattice {0, 1, 2}^3):
the 27 lattice points are the 8 corners, the 12 edge midpoints (the mean of the edge's two
nodes), the 6 face centres (the mean of the face's four nodes) and the centre (the mean of
the eight). Child (a, b, c) in {0, 1}^3 has corner s at lattice point (a, b, c) + corner_s / 2.
For a straight-sided hexahedron, x(xi) trilinear, these are the values of the parent's map at
the lattice points, and each child's trilinear map is the parent's map restricted to one
octant of the reference cube: the children tile the parent exactly (volume preserved to
round-off, non-planar faces included).

**Wedge** (bottom triangle b0 b1 b2, top t0 t1 t2, vertical edges b_i t_i), on three levels
(bottom, the vertical edges' midpoints, top) whose "edge midpoints" on the mid level are the
centres of the prism's quadrilateral side faces:

- ``wedges="hexahedra"`` (default): each level's triangle into 3 quadrilaterals (V_i, E_ij,
  centroid, E_ik), two layers: 6 hexahedra with no repeated node. The triangle centroids
  are the means of the triangle's 3 nodes (the mid level's: of all 6).
- ``wedges="wedges"``: each triangle split at its edge midpoints into the corner triangles
  (V0, E01, E02), (E01, V1, E12), (E02, E12, V2) and the centre one (E12, E02, E01), all of
  the parent's orientation: 8 wedges, each keeping the parent's repeated-node pattern
  (hexahedron slot s of the child holds the child's prism vertex that slot s of the parent
  held: the same layer and triangle position).

Why hexahedra by default: DOLFINx 0.11 needs every wedge to collapse a vertical edge that no
other wedge collapses (:mod:`lambdamuscle.mesh.wedges`), and a stack of wedges collapses the
same vertical line throughout. Split into 8 wedges, a closed fan of m prisms around one
vertical edge becomes 4 m wedge columns on only 3 m + 1 vertical lines (the axis, m rim
vertices, m spoke and m rim midpoints): for m >= 2 no arrangement exists. The Badin face has
such fans (its wedges refined into 8 each cannot be arranged: a fan of 5 gives 20 columns on
16 lines), so its refinement uses hexahedra.
Either way the children's outer faces are the sub-patches of the parent's (planar triangles,
bilinear quadrilaterals), so the volume is preserved exactly.

New nodes are shared: an edge midpoint is identified by its two nodes, a face centre by its
four nodes. The parent's nodes keep their indices (and ids); the new ones follow.

**Carried over** (the children of cell ``p`` follow those of cell ``p - 1``: child ``8 p + k``
when every cell has 8 children):
- cell sets: the children of their cells;
- per-cell fibres: **inherited**: each child takes its parent's direction (the fibre field
  stays the same piecewise-constant field, so a refinement study changes the discretisation
  of the displacement only);
- node sets: their nodes, and each new node whose parent entity (edge, face, triangle, or
  cell for a centre) has **all** its nodes in the set. On such an entity the base mesh's
  interpolation is fixed by the set's nodes alone, so a Dirichlet condition on the refined
  set constrains exactly what it constrained on the base mesh;
- muscle fibre polylines (``set_polylines``): unchanged (they are geometry, not mesh);
- ``cell_ids`` are dropped (the children are new elements); ``node_ids`` go on past the
  largest.

After refinement the mesh is checked (:func:`check_and_fix_orientation` without repair): a
child that is inverted or flat raises :class:`MeshQualityError`.
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.quality import (
    check_and_fix_orientation,
    jacobian_determinants,
    valid_wedge_mask,
)
from lambdamuscle.mesh.wedges import prism_of

__all__ = ["refine_by_factor", "refine_hexahedra"]

#: reference corners of the VTK hexahedron on the {0, 2}^3 lattice
_CORNERS = np.array([(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0),
                     (0, 0, 2), (2, 0, 2), (2, 2, 2), (0, 2, 2)])
_SLOT_OF = {tuple(c): s for s, c in enumerate(_CORNERS)}


def _lattice_slots() -> dict[tuple[int, int, int], tuple[int, ...]]:
    """Lattice point -> the parent corner slots whose mean it is (1, 2, 4 or 8 of them)."""
    out = {}
    for i in range(3):
        for j in range(3):
            for k in range(3):
                choices = [(0, 2) if v == 1 else (v,) for v in (i, j, k)]
                out[(i, j, k)] = tuple(sorted(_SLOT_OF[(a, b, c)] for a in choices[0]
                                              for b in choices[1] for c in choices[2]))
    return out


_LATTICE = _lattice_slots()
#: the 8 children: child (a, b, c), corner s -> lattice point
_CHILDREN = [[tuple(int(v) for v in np.array((a, b, c)) + _CORNERS[s] // 2) for s in range(8)]
             for c in (0, 1) for b in (0, 1) for a in (0, 1)]
#: child triangles in level-local labels: ("V", i) corner i, ("E", i, j) midpoint of i-j
_CHILD_TRIANGLES = [(("V", 0), ("E", 0, 1), ("E", 0, 2)), (("E", 0, 1), ("V", 1), ("E", 1, 2)),
                    (("E", 0, 2), ("E", 1, 2), ("V", 2)), (("E", 1, 2), ("E", 0, 2), ("E", 0, 1))]


class _Entities:
    """New nodes keyed by the sorted parent nodes of their entity (edges, faces)."""

    def __init__(self, n_nodes: int):
        self.keys: dict[tuple[int, ...], int] = {}
        self.next = n_nodes
        self.parents: list[tuple[int, ...]] = []

    def node(self, nodes) -> int:
        key = tuple(sorted({int(n) for n in nodes}))
        if len(key) == 1:
            return key[0]
        got = self.keys.get(key)
        if got is None:
            got = self.keys[key] = self.next
            self.next += 1
            self.parents.append(key)
        return got


def _refine_hex(cell: np.ndarray, ent: _Entities) -> list[list[int]]:
    lattice = {p: ent.node(cell[list(slots)]) for p, slots in _LATTICE.items()}
    return [[lattice[p] for p in child] for child in _CHILDREN]


def _refine_wedge(cell: np.ndarray, ent: _Entities) -> list[list[int]]:
    bottom, top = prism_of(cell)
    # slot -> (layer 0 bottom | 1 top, triangle position)
    where = {}
    for s, n in enumerate(cell):
        n = int(n)
        where[s] = (0, bottom.index(n)) if n in bottom else (1, top.index(n))

    def level_point(level: int, label) -> int:
        if label[0] == "V":
            i = label[1]
            if level == 1:
                return ent.node((bottom[i], top[i]))
            return bottom[i] if level == 0 else top[i]
        i, j = label[1], label[2]
        if level == 0:
            return ent.node((bottom[i], bottom[j]))
        if level == 2:
            return ent.node((top[i], top[j]))
        return ent.node((bottom[i], bottom[j], top[i], top[j]))

    children = []
    for layer in (0, 1):
        for tri in _CHILD_TRIANGLES:
            children.append([level_point(layer + where[s][0], tri[where[s][1]])
                             for s in range(8)])
    return children


def _wedge_to_hexahedra(cell: np.ndarray, ent: _Entities) -> list[list[int]]:
    """A prism into 6 hexahedra: each level's triangle into 3 quadrilaterals (corner, edge
    midpoint, centroid, edge midpoint), two layers (module docstring)."""
    bottom, top = prism_of(cell)

    def corner(level: int, i: int) -> int:
        return (bottom[i], ent.node((bottom[i], top[i])), top[i])[level]

    def mid(level: int, i: int, j: int) -> int:
        keys = ((bottom[i], bottom[j]), (bottom[i], bottom[j], top[i], top[j]),
                (top[i], top[j]))
        return ent.node(keys[level])

    def centroid(level: int) -> int:
        return ent.node((tuple(bottom), (*bottom, *top), tuple(top))[level])

    children = []
    for layer in (0, 1):
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            quads = [[corner(lv, i), mid(lv, i, j), centroid(lv), mid(lv, i, k)]
                     for lv in (layer, layer + 1)]
            children.append(quads[0] + quads[1])
    return children


def _refine_once(md: MeshData, wedges: str) -> MeshData:
    if md.cell_type != "hexahedron":
        raise ValueError(f"refine_hexahedra: cell_type = {md.cell_type!r}; allowed: "
                         "'hexahedron' (wedges as degenerate hexahedra included)")
    has_rep, is_wedge = valid_wedge_mask(md.cells)
    bad = np.flatnonzero(has_rep & ~is_wedge)
    if len(bad):
        raise ValueError(f"refine_hexahedra: {len(bad)} cell(s) have repeated nodes that are "
                         f"not a wedge collapse (e.g. cell {int(bad[0])}: nodes "
                         f"{md.cells[bad[0]].tolist()}); allowed: hexahedra and wedges")
    ent = _Entities(md.num_nodes)
    n_before = md.num_nodes
    kids: list[list[int]] = []
    counts = np.empty(md.num_cells, dtype=np.int64)
    as_hex = np.zeros(0, dtype=bool)
    flags: list[bool] = []  # per child: a hexahedron made from a wedge (orientation set below)
    for p, cell in enumerate(md.cells):
        if not has_rep[p]:
            children = _refine_hex(cell, ent)
        elif wedges == "wedges":
            children = _refine_wedge(cell, ent)
        else:
            children = _wedge_to_hexahedra(cell, ent)
        kids += children
        counts[p] = len(children)
        flags += [bool(has_rep[p]) and wedges == "hexahedra"] * len(children)
    cells = np.array(kids, dtype=np.int64).reshape(-1, 8)
    as_hex = np.array(flags, dtype=bool)
    parents = ent.parents
    new_pts = np.array([md.points[list(k)].mean(axis=0) for k in parents]).reshape(-1, 3)
    points = np.vstack([md.points, new_pts])
    if as_hex.any():  # a prism's bottom/top order may be either: orient its hexahedra
        sub = np.flatnonzero(as_hex)
        det = jacobian_determinants(points, cells[sub], "hexahedron").min(axis=1)
        flip = sub[det < 0]
        cells[flip] = cells[flip][:, [4, 5, 6, 7, 0, 1, 2, 3]]
    node_sets = {}
    for name, ids in md.node_sets.items():
        member = np.zeros(md.num_nodes, dtype=bool)
        member[ids] = True
        joins = [n_before + i for i, k in enumerate(parents) if member[list(k)].all()]
        node_sets[name] = np.union1d(ids, np.array(joins, dtype=np.int64))
    first = np.concatenate([[0], np.cumsum(counts)])
    cell_sets = {}
    for name, ids in md.cell_sets.items():
        ids = np.asarray(ids, dtype=np.int64)
        cell_sets[name] = np.concatenate(
            [np.arange(first[i], first[i + 1]) for i in ids]).astype(np.int64) \
            if len(ids) else np.zeros(0, dtype=np.int64)
    fibres = None if md.cell_fibres is None else np.repeat(md.cell_fibres, counts, axis=0)
    node_ids = None
    if md.node_ids is not None:
        start = int(md.node_ids.max()) + 1 if md.num_nodes else 1
        node_ids = np.concatenate([md.node_ids, start + np.arange(len(parents))])
    out = MeshData(points, cells, "hexahedron", cell_sets, node_sets, fibres, None, node_ids,
                   set_polylines={k: [q.copy() for q in v] for k, v in md.set_polylines.items()})
    check_and_fix_orientation(out, repair=False)
    return out


WEDGES = ("hexahedra", "wedges")


def refine_hexahedra(md: MeshData, levels: int = 1, wedges: str = "hexahedra") -> MeshData:
    """``md`` refined uniformly ``levels`` times (see the module docstring).

    Hexahedra split into 8 hexahedra; wedges (degenerate hexahedra) into 6 hexahedra
    (``wedges="hexahedra"``) or into 8 wedges with the parent's repeated-node pattern
    (``"wedges"``); sets, fibres and node ids carried over; the result is checked for
    inverted or flat children (:class:`MeshQualityError`)."""
    if isinstance(levels, bool) or not isinstance(levels, int | np.integer) or levels < 0:
        raise ValueError(f"refine_hexahedra: levels = {levels!r}; allowed: a whole number "
                         ">= 0 (0: the mesh unchanged)")
    if wedges not in WEDGES:
        raise ValueError(f"refine_hexahedra: wedges = {wedges!r}; allowed: "
                         f"{', '.join(map(repr, WEDGES))}")
    for _ in range(int(levels)):
        md = _refine_once(md, wedges)
    return md


def refine_by_factor(md: MeshData, factor: int = 1, wedges: str = "hexahedra") -> MeshData:
    """``md`` with every cell edge split into ``factor`` parts (1, 2, 4, ...: a power of 2;
    ``factor ** 3`` times the cells): :func:`refine_hexahedra` with log2(factor) levels."""
    f = int(factor) if isinstance(factor, int | np.integer) and not isinstance(factor, bool) \
        else 0
    if f < 1 or f & (f - 1):
        raise ValueError(f"refine = {factor!r}; allowed: 1 (the mesh unchanged), 2, 4, ... "
                         "(a power of 2: each cell edge split into that many parts)")
    return refine_hexahedra(md, f.bit_length() - 1, wedges)
