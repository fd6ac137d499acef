"""Jacobians of the isoparametric cell maps, orientation repair and mesh validity checks.

For a cell with nodes x_k and shape functions N_k(xi) the map is x(xi) = sum_k N_k(xi) x_k and
its Jacobian matrix J_ab = dx_a/dxi_b = sum_k x_ka dN_k/dxi_b. A cell is positively oriented
when det J > 0 at its interior (quadrature) points; then sum_q w_q det J(xi_q) is its volume.

Reference cells: hexahedron [-1, 1]^3 (VTK corner order, 2x2x2 Gauss rule, weights 1, so a unit
cube has det J = 1/8); tetrahedron with vertices 0, e1, e2, e3 (degree-2 rule with 4 interior
points, weights 1/24, so det J = 6 V for a straight tetrahedron).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .meshdata import CELL_NODES, MeshData

__all__ = [
    "MeshQualityError",
    "OrientationReport",
    "cell_volumes",
    "check_and_fix_orientation",
    "jacobian_determinants",
    "quadrature_rule",
    "shape_function_gradients",
    "valid_wedge_mask",
]


class MeshQualityError(ValueError):
    """The mesh has cells (or nodes) the FE layer cannot use."""


# --- reference elements -------------------------------------------------------------------

_HEX_CORNERS = np.array(
    [
        [-1, -1, -1],
        [1, -1, -1],
        [1, 1, -1],
        [-1, 1, -1],
        [-1, -1, 1],
        [1, -1, 1],
        [1, 1, 1],
        [-1, 1, 1],
    ],
    dtype=float,
)
_TET_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
#: VTK tetra10 edge nodes 4..9 join these corner pairs.
TET10_EDGES = np.array([[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]])
#: The 12 edges of a hexahedron (VTK order).
HEX_EDGES = np.array(
    [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]]
)
#: The 6 edges of a tetrahedron.
TET_EDGES = TET10_EDGES

#: Node permutations that reverse the orientation of a cell.
FLIP_PERMUTATION: dict[str, np.ndarray] = {
    "hexahedron": np.array([4, 5, 6, 7, 0, 1, 2, 3]),
    "tetra": np.array([0, 2, 1, 3]),
    # swapping corners 1 and 2 maps edges 0-1 <-> 0-2 (nodes 4 <-> 6), 1-2 stays (5),
    # 1-3 <-> 2-3 (nodes 8 <-> 9), 0-3 stays (7)
    "tetra10": np.array([0, 2, 1, 3, 6, 5, 4, 7, 9, 8]),
}


def quadrature_rule(cell_type: str) -> tuple[np.ndarray, np.ndarray]:
    """Reference points (n_q, 3) and weights (n_q,) used for the Jacobian checks.

    Hexahedron: 2x2x2 Gauss-Legendre, points +-1/sqrt(3), weights 1 (sum 8 = |[-1,1]^3|).
    Tetrahedra: the degree-2 rule with points (a, b, b, b) permuted in barycentric
    coordinates, a = (5 + 3 sqrt 5)/20, b = (5 - sqrt 5)/20, weights 1/24 (sum 1/6).
    """
    if cell_type == "hexahedron":
        g = 1.0 / np.sqrt(3.0)
        return _HEX_CORNERS * g, np.ones(8)
    if cell_type in ("tetra", "tetra10"):
        a = (5.0 + 3.0 * np.sqrt(5.0)) / 20.0
        b = (5.0 - np.sqrt(5.0)) / 20.0
        pts = np.array([[b, b, b], [a, b, b], [b, a, b], [b, b, a]])
        return pts, np.full(4, 1.0 / 24.0)
    raise ValueError(f"unknown cell_type {cell_type!r}; expected one of {sorted(CELL_NODES)}")


def _corner_points(cell_type: str) -> np.ndarray:
    return _HEX_CORNERS if cell_type == "hexahedron" else _TET_CORNERS


def shape_function_gradients(cell_type: str, xi: np.ndarray) -> np.ndarray:
    """dN_k/dxi_b at reference points xi (n_p, 3): array (n_p, n_nodes, 3).

    Hexahedron: N_k = (1 + xi xi_k)(1 + eta eta_k)(1 + zeta zeta_k)/8.
    Tetra: N = (1 - x - y - z, x, y, z). Tetra10 (L_0..L_3 barycentric): corners
    N_i = L_i (2 L_i - 1), edge nodes N_ij = 4 L_i L_j (VTK edge order).
    """
    xi = np.atleast_2d(np.asarray(xi, dtype=float))
    n_p = xi.shape[0]
    if cell_type == "hexahedron":
        c = _HEX_CORNERS  # (8, 3)
        f = 1.0 + xi[:, None, :] * c[None, :, :]  # (n_p, 8, 3) factors per direction
        grad = np.empty((n_p, 8, 3))
        grad[..., 0] = c[:, 0] * f[..., 1] * f[..., 2] / 8.0
        grad[..., 1] = c[:, 1] * f[..., 0] * f[..., 2] / 8.0
        grad[..., 2] = c[:, 2] * f[..., 0] * f[..., 1] / 8.0
        return grad
    # barycentric coordinates and their (constant) gradients
    dL = np.array([[-1.0, -1.0, -1.0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])  # (4, 3)
    if cell_type == "tetra":
        return np.broadcast_to(dL, (n_p, 4, 3)).copy()
    if cell_type == "tetra10":
        L = np.column_stack([1.0 - xi.sum(axis=1), xi])  # (n_p, 4)
        grad = np.empty((n_p, 10, 3))
        grad[:, :4, :] = (4.0 * L - 1.0)[:, :, None] * dL[None, :, :]
        i, j = TET10_EDGES[:, 0], TET10_EDGES[:, 1]
        grad[:, 4:, :] = 4.0 * (L[:, i, None] * dL[None, j, :] + L[:, j, None] * dL[None, i, :])
        return grad
    raise ValueError(f"unknown cell_type {cell_type!r}; expected one of {sorted(CELL_NODES)}")


def jacobian_determinants(
    points: np.ndarray, cells: np.ndarray, cell_type: str, where: str = "gauss"
) -> np.ndarray:
    """det(dx/dxi) of every cell, shape (n_cells, n_points).

    ``where="gauss"``: at the quadrature points of ``quadrature_rule`` (8 for hexahedra, 4 for
    tetrahedra). ``where="nodes"``: at the corners (8 or 4; zero at the collapsed corners of a
    degenerate hexahedron). Fully vectorised over cells.
    """
    points = np.asarray(points, dtype=float)
    cells = np.asarray(cells, dtype=np.int64)
    if cell_type not in CELL_NODES:
        raise ValueError(f"unknown cell_type {cell_type!r}; expected one of {sorted(CELL_NODES)}")
    if cells.ndim != 2 or cells.shape[1] != CELL_NODES[cell_type]:
        raise ValueError(
            f"cells of type {cell_type!r} must have shape (n, {CELL_NODES[cell_type]}), "
            f"got {cells.shape}"
        )
    if where == "gauss":
        xi = quadrature_rule(cell_type)[0]
    elif where == "nodes":
        xi = _corner_points(cell_type)
    else:
        raise ValueError(f"where must be 'gauss' or 'nodes', got {where!r}")
    dN = shape_function_gradients(cell_type, xi)  # (n_p, k, 3)
    X = points[cells]  # (n_c, k, 3)
    J = np.einsum("cka,pkb->cpab", X, dN, optimize=True)
    return np.linalg.det(J)


def cell_volumes(points: np.ndarray, cells: np.ndarray, cell_type: str) -> np.ndarray:
    """Signed cell volumes sum_q w_q det J(xi_q) (exact for straight tetrahedra, and for
    hexahedra and tetra10 up to the rule's degree)."""
    w = quadrature_rule(cell_type)[1]
    return jacobian_determinants(points, cells, cell_type) @ w


# --- degenerate (collapsed) hexahedra ------------------------------------------------------

_PAIRS = [(i, j) for i in range(8) for j in range(i + 1, 8)]
_PAIR_BIT = {p: 1 << n for n, p in enumerate(_PAIRS)}


def _wedge_patterns() -> np.ndarray:
    """Bit masks (over the 28 node pairs) of the 12 wedge collapses: two parallel hex edges
    that are opposite edges of one face collapse, so that face becomes a line."""
    faces = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    masks = set()
    for a, b, c, d in faces:
        for e1, e2 in (((a, b), (c, d)), ((b, c), (d, a))):
            masks.add(_PAIR_BIT[tuple(sorted(e1))] | _PAIR_BIT[tuple(sorted(e2))])
    return np.array(sorted(masks), dtype=np.int64)


_WEDGE_MASKS = _wedge_patterns()


def _repeat_masks(cells: np.ndarray) -> np.ndarray:
    """Per cell, the bit mask of node pairs (i < j) with equal node ids (0: all distinct)."""
    k = cells.shape[1]
    mask = np.zeros(cells.shape[0], dtype=np.int64)
    n = 0
    for i in range(k):
        for j in range(i + 1, k):
            mask |= (cells[:, i] == cells[:, j]).astype(np.int64) << n
            n += 1
    return mask


def valid_wedge_mask(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For hexahedral connectivity: (has_repeats, is_valid_wedge) boolean arrays per cell."""
    m = _repeat_masks(np.asarray(cells))
    return m != 0, np.isin(m, _WEDGE_MASKS)


# --- orientation check and repair -----------------------------------------------------------


@dataclass
class OrientationReport:
    """Outcome of ``check_and_fix_orientation``.

    Attributes:
        n_cells: number of cells checked.
        flipped_cells: 0-based indices of the cells whose node order was reversed.
        degenerate_cells: 0-based indices of the degenerate hexahedra (wedges) kept.
        min_jacobian: smallest Gauss-point det J after repair (reference-cell units).
        min_scaled_jacobian: smallest det J divided by the det J of a cube / regular
            tetrahedron with the cell's mean edge length (1 for a cube).
    """

    n_cells: int
    flipped_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    degenerate_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    min_jacobian: float = np.nan
    min_scaled_jacobian: float = np.nan

    def __str__(self) -> str:
        return (
            f"{self.n_cells} cells: {len(self.flipped_cells)} flipped, "
            f"{len(self.degenerate_cells)} degenerate (wedges), min det J = "
            f"{self.min_jacobian:.3e}, min scaled det J = {self.min_scaled_jacobian:.3g}"
        )


def _cell_scale(points: np.ndarray, cells: np.ndarray, cell_type: str) -> np.ndarray:
    """det J of an ideal cell with the cell's mean edge length h: h^3/8 for a cube on
    [-1,1]^3, h^3/sqrt(2) (= 6 V) for a regular tetrahedron."""
    edges = HEX_EDGES if cell_type == "hexahedron" else TET_EDGES
    d = points[cells[:, edges[:, 0]]] - points[cells[:, edges[:, 1]]]
    h = np.linalg.norm(d, axis=2).mean(axis=1)
    return h**3 / 8.0 if cell_type == "hexahedron" else h**3 / np.sqrt(2.0)


def _describe(md: MeshData, idx: np.ndarray, values: np.ndarray | None = None, n: int = 5) -> str:
    shown = idx[:n]
    s = f"cells {shown.tolist()}"
    if md.cell_ids is not None:
        s += f" (original ids {md.cell_ids[shown].tolist()})"
    if values is not None:
        s += f", min det J {[float(f'{v:.3g}') for v in values[:n]]}"
    if len(idx) > n:
        s += f", ... ({len(idx) - n} more)"
    return s


_ALLOWED = (
    "Allowed: det J > tol x (det J of an ideal cell of the same mean edge length) at every "
    "Gauss point; cells inverted at all Gauss points are reversed when repair=True; "
    "repeated nodes only in hexahedra collapsed to wedges (two opposite edges of one face)."
)


def check_and_fix_orientation(
    md: MeshData, *, repair: bool = True, tol: float = 1e-6
) -> tuple[MeshData, OrientationReport]:
    """Check a mesh, reversing the node order of inverted cells when ``repair``.

    Returns a new ``MeshData`` (the input is not modified) and an ``OrientationReport``.
    Raises ``MeshQualityError`` for non-finite coordinates, node indices out of range,
    repeated nodes other than wedge collapses of hexahedra, and cells whose Gauss-point
    det J is <= tol * scale or of mixed sign (scale: see ``OrientationReport``).
    """
    ct = md.cell_type
    pts, cells = md.points, md.cells
    bad_nodes = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if len(bad_nodes):
        i = int(bad_nodes[0])
        ids = md.original_node_ids
        raise MeshQualityError(
            f"{len(bad_nodes)} node(s) have non-finite coordinates, e.g. node index {i} "
            f"(id {int(ids[i])}) at {pts[i].tolist()}; indices {bad_nodes[:10].tolist()}"
        )
    out = (cells < 0) | (cells >= md.num_nodes)
    if out.any():
        idx = np.flatnonzero(out.any(axis=1))
        raise MeshQualityError(
            f"{len(idx)} cell(s) refer to node indices outside 0..{md.num_nodes - 1}: "
            f"{_describe(md, idx)}"
        )

    degenerate = np.zeros(0, dtype=np.int64)
    rmask = _repeat_masks(cells)
    repeats = rmask != 0
    if ct == "hexahedron":
        wedge = np.isin(rmask, _WEDGE_MASKS)
        bad = np.flatnonzero(repeats & ~wedge)
        degenerate = np.flatnonzero(wedge)
    else:
        bad = np.flatnonzero(repeats)
    if len(bad):
        raise MeshQualityError(
            f"{len(bad)} of {md.num_cells} {ct} cells have repeated nodes that are not a "
            f"wedge collapse: {_describe(md, bad)}; e.g. nodes {cells[bad[0]].tolist()}. "
            + _ALLOWED
        )

    det = jacobian_determinants(pts, cells, ct)
    scale = _cell_scale(pts, cells, ct)
    flipped = np.zeros(0, dtype=np.int64)
    new_cells = cells
    if repair:
        flipped = np.flatnonzero(np.all(det < 0.0, axis=1))
        if len(flipped):
            new_cells = cells.copy()
            new_cells[flipped] = cells[flipped][:, FLIP_PERMUTATION[ct]]
            det = det.copy()
            det[flipped] = jacobian_determinants(pts, new_cells[flipped], ct)
    dmin = det.min(axis=1) if det.size else np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = np.where(scale > 0, dmin / scale, -np.inf)
    bad = np.flatnonzero(~(scaled > tol))
    if len(bad):
        inverted = np.all(det[bad] < 0, axis=1)
        mixed = np.any(det[bad] > 0, axis=1) & np.any(det[bad] < 0, axis=1)
        hint = []
        if inverted.any():
            hint.append(f"{int(inverted.sum())} inverted (repair=True reverses them)")
        if mixed.any():
            hint.append(f"{int(mixed.sum())} with mixed-sign det J (twisted)")
        flat = len(bad) - int(inverted.sum()) - int(mixed.sum())
        if flat:
            hint.append(f"{flat} flat or nearly flat")
        raise MeshQualityError(
            f"{len(bad)} of {md.num_cells} {ct} cells have a non-positive or mixed-sign "
            f"Jacobian at the Gauss points ({', '.join(hint)}): "
            f"{_describe(md, bad, dmin[bad])}. " + _ALLOWED + f" (tol = {tol:g})"
        )
    fixed = md.copy(cells=new_cells) if len(flipped) else md.copy()
    report = OrientationReport(
        n_cells=md.num_cells,
        flipped_cells=flipped,
        degenerate_cells=degenerate,
        min_jacobian=float(dmin.min()) if dmin.size else np.nan,
        min_scaled_jacobian=float(scaled.min()) if scaled.size else np.nan,
    )
    return fixed, report
