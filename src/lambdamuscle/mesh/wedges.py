"""Wedges (triangular prisms) written as degenerate hexahedra, arranged for DOLFINx.

A prism (a, b, c | a', b', c') is stored as the hexahedron [a, b, c, c, a', b', c', c'] (VTK
order): one vertical edge c-c' is doubled, and the hexahedron face (c, c, c', c') collapses
to that edge. DOLFINx identifies facets by their vertices, so two prisms that collapse the
same edge share that zero-area "facet" and its topology breaks (memory corruption in
DOLFINx 0.11). Which vertical edge is doubled is free: this module rewrites the prisms so that
no edge is doubled by two of them, keeping the doubled vertex consistent across the triangle
faces that stacked prisms share (a column of prisms doubles the same vertical line).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.quality import jacobian_determinants, valid_wedge_mask

_FACES = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
_OPPOSITE = {0: 1, 1: 0, 2: 4, 4: 2, 3: 5, 5: 3}
# hex edges joining face i to its opposite: slot k of face i joins slot k of the opposite face
_FACE_SLOTS = {
    (0, 1): ((0, 1, 2, 3), (4, 5, 6, 7)),
    (2, 4): ((0, 1, 5, 4), (3, 2, 6, 7)),
    (3, 5): ((1, 2, 6, 5), (0, 3, 7, 4)),
}


class WedgeArrangementError(ValueError):
    """The prisms cannot be arranged without two of them doubling the same edge."""


def prism_of(cell: np.ndarray) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """(bottom triangle, top triangle) of a wedge-degenerate hexahedron, matching vertices
    in the same positions (bottom[i] - top[i] is a vertical edge)."""
    for f0, f1 in _FACE_SLOTS:
        s0, s1 = _FACE_SLOTS[(f0, f1)]
        b = [int(cell[i]) for i in s0]
        t = [int(cell[i]) for i in s1]
        if len(set(b)) == 3 and len(set(t)) == 3:
            # drop the repeated slot (the same slot repeats in both faces for a prism)
            keep = []
            for k in range(4):
                if b[k] != b[(k - 1) % 4]:
                    keep.append(k)
            if len(keep) != 3:
                continue
            bt = tuple(b[k] for k in keep)
            tt = tuple(t[k] for k in keep)
            if len(set(tt)) == 3:
                return bt, tt  # type: ignore[return-value]
    raise ValueError(f"cell {cell.tolist()} is not a prism written as a hexahedron")


def _hex_of(bottom, top, doubled: int) -> list[int]:
    """VTK hexahedron of the prism with vertical line ``doubled`` (0, 1, 2) doubled."""
    r = [(doubled + 1) % 3, (doubled + 2) % 3, doubled]
    b = [bottom[i] for i in r]
    t = [top[i] for i in r]
    return [b[0], b[1], b[2], b[2], t[0], t[1], t[2], t[2]]


def arrange_wedges(md: MeshData) -> MeshData:
    """A copy of ``md`` whose wedges double distinct edges (see the module docstring);
    orientation is preserved (checked)."""
    has_rep, is_wedge = valid_wedge_mask(md.cells)
    idx = np.flatnonzero(has_rep & is_wedge)
    if len(idx) == 0:
        return md
    prisms = [prism_of(md.cells[i]) for i in idx]
    # columns: prisms connected through shared triangles; the choice of the doubled vertical
    # line propagates through a shared triangle by its global vertex
    tri_owner: dict[tuple[int, ...], list[tuple[int, int]]] = {}
    for k, (b, t) in enumerate(prisms):
        tri_owner.setdefault(tuple(sorted(b)), []).append((k, 0))
        tri_owner.setdefault(tuple(sorted(t)), []).append((k, 1))
    choice = np.full(len(prisms), -1)
    used_edges: set[tuple[int, int]] = set()

    def vertical(k: int, line: int) -> tuple[int, int]:
        b, t = prisms[k]
        return tuple(sorted((b[line], t[line])))  # type: ignore[return-value]

    for start in range(len(prisms)):
        if choice[start] >= 0:
            continue
        # collect the column and, for each member, how its line maps from the start's line
        column = {start: (0, 1, 2)}  # member -> its line for start line 0, 1, 2
        stack = [start]
        while stack:
            k = stack.pop()
            b, t = prisms[k]
            for tri in (b, t):
                for j, jside in tri_owner[tuple(sorted(tri))]:
                    if j == k or j in column:
                        continue
                    tri_j = prisms[j][jside]
                    # the vertex in k's line L is tri[L]; in j it is at tri_j.index(tri[L])
                    column[j] = tuple(tri_j.index(tri[column[k][s]]) for s in range(3))
                    stack.append(j)
        for s in range(3):
            edges = [vertical(j, lines[s]) for j, lines in column.items()]
            if len(set(edges)) == len(edges) and not (set(edges) & used_edges):
                for j, lines in column.items():
                    choice[j] = lines[s]
                used_edges.update(edges)
                break
        else:
            raise WedgeArrangementError(
                f"{len(column)} stacked wedges (cells {sorted(int(idx[j]) for j in column)[:5]}"
                "...) cannot double an edge that no other wedge doubles")
    cells = md.cells.copy()
    for k, i in enumerate(idx):
        cells[i] = _hex_of(*prisms[k], int(choice[k]))
    det = jacobian_determinants(md.points, cells[idx], "hexahedron").min(axis=1)
    flip = det < 0
    if np.any(flip):
        c = cells[idx[flip]]
        cells[idx[flip]] = c[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    return md.copy(cells=cells)
