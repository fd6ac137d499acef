"""Structured meshes in pure NumPy: a box and a fusiform (spindle-shaped) muscle bundle.

All cells come out positively oriented (det J > 0 at the Gauss points).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import permutations

import numpy as np

from .fibres import normalise_directions
from .meshdata import MeshData
from .quality import TET10_EDGES, jacobian_determinants
from .sets import boundary_face_nodes

__all__ = [
    "box_mesh",
    "fusiform_fibre_field",
    "fusiform_muscle_mesh",
    "spindle_radius",
    "spindle_volume",
]

_CELL_TYPES = ("hexahedron", "tetra", "tetra10")

# Corner offsets (i, j, k) of a VTK hexahedron in a structured grid.
_HEX_OFFSETS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
)


def _kuhn_tets() -> np.ndarray:
    """The 6 tetrahedra (local hex corner indices) of the Kuhn split of a hexahedron.

    Each follows a monotone path 000 -> e_a -> e_a + e_b -> 111 for a permutation (a, b, c)
    of the axes; all share the diagonal 0-6, and each face is split along the diagonal
    through its lowest corner, so translated copies match (a conforming mesh). Odd
    permutations get nodes 1 and 2 swapped so that all have det > 0.
    """
    lookup = {tuple(o): n for n, o in enumerate(_HEX_OFFSETS)}
    tets = []
    for perm in permutations(range(3)):
        e = np.eye(3, dtype=int)[list(perm)]
        path = [np.zeros(3, int), e[0], e[0] + e[1], e[0] + e[1] + e[2]]
        t = [lookup[tuple(p)] for p in path]
        if np.linalg.det(e) < 0:
            t[1], t[2] = t[2], t[1]
        tets.append(t)
    return np.array(tets)


_KUHN = _kuhn_tets()


def _check_counts(**counts: int) -> None:
    for name, v in counts.items():
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")


def _check_lengths(**lengths: float) -> None:
    for name, v in lengths.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive finite length, got {v!r}")


def _add_edge_nodes(points: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tetra10 from tetra: one mid-edge node per distinct edge (VTK edge order)."""
    edges = np.sort(tets[:, TET10_EDGES].reshape(-1, 2), axis=1)
    uniq, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = 0.5 * (points[uniq[:, 0]] + points[uniq[:, 1]])
    tets10 = np.hstack([tets, len(points) + inverse.reshape(-1, 6)])
    return np.vstack([points, mid]), tets10


def _orient_tets(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    neg = jacobian_determinants(points, tets, "tetra")[:, 0] < 0
    tets = tets.copy()
    tets[neg, 1], tets[neg, 2] = tets[neg, 2], tets[neg, 1].copy()
    return tets


def box_mesh(
    lx: float,
    ly: float,
    lz: float,
    nx: int,
    ny: int,
    nz: int,
    cell_type: str = "hexahedron",
    origin=(0.0, 0.0, 0.0),
) -> MeshData:
    """The box origin + [0, lx] x [0, ly] x [0, lz] with nx x ny x nz hexahedra, each split
    into 6 Kuhn tetrahedra for ``tetra`` (plus mid-edge nodes for ``tetra10``).

    Node sets ``xmin xmax ymin ymax zmin zmax`` (the nodes on each face), cell set ``all``.
    Node (i, j, k) of the grid has index i + (nx + 1) (j + (ny + 1) k).
    """
    if cell_type not in _CELL_TYPES:
        raise ValueError(f"cell_type must be one of {_CELL_TYPES}, got {cell_type!r}")
    _check_lengths(lx=lx, ly=ly, lz=lz)
    _check_counts(nx=nx, ny=ny, nz=nz)
    o = np.asarray(origin, dtype=float).reshape(3)
    x = o[0] + np.linspace(0.0, lx, nx + 1)
    y = o[1] + np.linspace(0.0, ly, ny + 1)
    z = o[2] + np.linspace(0.0, lz, nz + 1)
    Z, Y, X = np.meshgrid(z, y, x, indexing="ij")  # C order: i fastest
    points = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    base = np.column_stack([i.ravel(), j.ravel(), k.ravel()])  # (n_hex, 3)
    ijk = base[:, None, :] + _HEX_OFFSETS[None, :, :]
    hexes = ijk[..., 0] + (nx + 1) * (ijk[..., 1] + (ny + 1) * ijk[..., 2])
    if cell_type == "hexahedron":
        cells = hexes
    else:
        cells = hexes[:, _KUHN].reshape(-1, 4)
        if cell_type == "tetra10":
            points, cells = _add_edge_nodes(points, cells)
    node_sets = {}
    h = min(lx / nx, ly / ny, lz / nz)
    for axis, name, lo, hi in ((0, "x", x[0], x[-1]), (1, "y", y[0], y[-1]), (2, "z", z[0], z[-1])):
        node_sets[name + "min"] = np.flatnonzero(np.abs(points[:, axis] - lo) < 1e-9 * h)
        node_sets[name + "max"] = np.flatnonzero(np.abs(points[:, axis] - hi) < 1e-9 * h)
    return MeshData(
        points=points,
        cells=cells,
        cell_type=cell_type,
        cell_sets={"all": np.arange(len(cells))},
        node_sets=node_sets,
    )


# --- fusiform muscle --------------------------------------------------------------------


def spindle_radius(x, length: float, radius_mid: float, radius_end: float) -> np.ndarray:
    """r(x) = r_end + (r_mid - r_end) sin(pi x / L), 0 <= x <= L."""
    return radius_end + (radius_mid - radius_end) * np.sin(np.pi * np.asarray(x) / length)


def spindle_volume(length: float, radius_mid: float, radius_end: float) -> float:
    """pi int_0^L r^2 dx = pi L (r_e^2 + 4 r_e (r_m - r_e)/pi + (r_m - r_e)^2 / 2)."""
    re, dr = radius_end, radius_mid - radius_end
    return float(np.pi * length * (re**2 + 4.0 * re * dr / np.pi + 0.5 * dr**2))


def fusiform_fibre_field(
    length: float, radius_mid: float, radius_end: float
) -> Callable[[np.ndarray], np.ndarray]:
    """f(points) -> unit tangents of the meridians x -> (x, s r(x) cos phi, s r(x) sin phi)
    through the points: t = (1, y r'(x)/r(x), z r'(x)/r(x)) / |.|."""

    def f(points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        x = p[:, 0]
        r = spindle_radius(x, length, radius_mid, radius_end)
        dr = (radius_mid - radius_end) * np.pi / length * np.cos(np.pi * x / length)
        v = np.column_stack([np.ones(len(p)), p[:, 1] * dr / r, p[:, 2] * dr / r])
        return normalise_directions(v)

    return f


def _ogrid_disk(n_radial: int, n_circ: int, core: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Quad O-grid of the unit disk: a square core [-a, a]^2 (a = core / sqrt 2, m x m cells,
    m = n_circ / 4) and n_radial rings of n_circ cells between the square and the circle.

    Returns (uv (n, 2), quads (q, 4) counter-clockwise, index of the first rim node).
    """
    m = n_circ // 4
    a = core / np.sqrt(2.0)
    s = np.linspace(-a, a, m + 1)
    V, U = np.meshgrid(s, s, indexing="ij")
    core_uv = np.column_stack([U.ravel(), V.ravel()])  # index i + (m + 1) j
    ci, cj = np.meshgrid(np.arange(m), np.arange(m), indexing="xy")
    c0 = (ci + (m + 1) * cj).ravel()
    quads = [np.column_stack([c0, c0 + 1, c0 + m + 2, c0 + m + 1])]
    # square boundary, counter-clockwise from the corner (-a, -a)
    r = np.arange(m)
    bi = np.concatenate([r, np.full(m, m), m - r, np.zeros(m, int)])
    bj = np.concatenate([np.zeros(m, int), r, np.full(m, m), m - r])
    loop = bi + (m + 1) * bj  # (4m,)
    theta = -0.75 * np.pi + 2.0 * np.pi * np.arange(4 * m) / (4 * m)
    circle = np.column_stack([np.cos(theta), np.sin(theta)])
    t = np.arange(1, n_radial + 1) / n_radial
    ring_uv = (1.0 - t)[:, None, None] * core_uv[loop][None] + t[:, None, None] * circle[None]
    n_core = len(core_uv)
    layer = np.vstack([loop[None, :], n_core + np.arange(n_radial * 4 * m).reshape(n_radial, -1)])
    nxt = np.roll(np.arange(4 * m), -1)
    for rr in range(n_radial):
        a0, a1 = layer[rr], layer[rr + 1]
        quads.append(np.column_stack([a0, a1, a1[nxt], a0[nxt]]))
    uv = np.vstack([core_uv, ring_uv.reshape(-1, 2)])
    return uv, np.vstack(quads), n_core + (n_radial - 1) * 4 * m


def _prism_tets(tri: np.ndarray, n2: int, n_layers: int) -> np.ndarray:
    """Split triangle x layer prisms into 3 tetrahedra each, with the triangle's nodes
    sorted (a < b < c): (A B C C'), (A B B' C'), (A A' B' C'); every quad face is cut along
    the diagonal from its lower-index bottom node to its higher-index top node, so
    neighbouring prisms match."""
    tri = np.sort(tri, axis=1)
    off = (np.arange(n_layers) * n2)[:, None, None]
    a, b, c = (tri[None, :, i] + off[..., 0] for i in range(3))
    A, B, C = a, b, c
    A1, B1, C1 = a + n2, b + n2, c + n2
    t = np.stack(
        [
            np.stack([A, B, C, C1], axis=-1),
            np.stack([A, B, B1, C1], axis=-1),
            np.stack([A, A1, B1, C1], axis=-1),
        ],
        axis=2,
    )  # (layers, tris, 3, 4)
    return t.reshape(-1, 4)


def fusiform_muscle_mesh(
    length: float,
    radius_mid: float,
    radius_end: float,
    n_axial: int,
    n_radial: int,
    n_circ: int,
    cell_type: str = "hexahedron",
    core: float = 0.5,
) -> MeshData:
    """A spindle along x, 0 <= x <= L, cross-section radius r(x) (``spindle_radius``).

    Cross-section: an O-grid of the disk (square core with n_circ/4 x n_circ/4 cells,
    corners at radius ``core`` x r, and n_radial rings of n_circ cells), so no cell is
    degenerate at the axis; n_axial uniform layers along x. ``tetra``/``tetra10``: each
    quad is cut along its shorter diagonal and each prism into 3 tetrahedra (6 per hex).
    Node sets ``xmin``, ``xmax``, ``lateral`` (the outer surface); cell set ``all``;
    ``cell_fibres`` along the meridian through each cell centroid (``fusiform_fibre_field``).
    """
    if cell_type not in _CELL_TYPES:
        raise ValueError(f"cell_type must be one of {_CELL_TYPES}, got {cell_type!r}")
    _check_lengths(length=length, radius_mid=radius_mid, radius_end=radius_end)
    _check_counts(n_axial=n_axial, n_radial=n_radial, n_circ=n_circ)
    if n_circ % 4:
        raise ValueError(f"n_circ must be a multiple of 4 (O-grid), got {n_circ}")
    if not 0.0 < core < 1.0:
        raise ValueError(f"core must lie in (0, 1), got {core}")
    uv, quads, first_rim = _ogrid_disk(n_radial, n_circ, core)
    n2 = len(uv)
    x = np.linspace(0.0, length, n_axial + 1)
    r = spindle_radius(x, length, radius_mid, radius_end)
    points = np.empty((n_axial + 1, n2, 3))
    points[..., 0] = x[:, None]
    points[..., 1] = r[:, None] * uv[None, :, 0]
    points[..., 2] = r[:, None] * uv[None, :, 1]
    points = points.reshape(-1, 3)
    if cell_type == "hexahedron":
        off = (np.arange(n_axial) * n2)[:, None, None]
        cells = np.concatenate([quads[None] + off, quads[None] + off + n2], axis=2).reshape(-1, 8)
    else:
        d02 = np.linalg.norm(uv[quads[:, 0]] - uv[quads[:, 2]], axis=1)
        d13 = np.linalg.norm(uv[quads[:, 1]] - uv[quads[:, 3]], axis=1)
        use02 = (d02 <= d13)[:, None]
        t1 = np.where(use02, quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
        t2 = np.where(use02, quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
        cells = _orient_tets(points, _prism_tets(np.vstack([t1, t2]), n2, n_axial))
        if cell_type == "tetra10":
            points, cells = _add_edge_nodes(points, cells)
    md = MeshData(
        points=points,
        cells=cells,
        cell_type=cell_type,
        cell_sets={"all": np.arange(len(cells))},
    )
    tol = 1e-9 * length / n_axial
    md.node_sets["xmin"] = np.flatnonzero(points[:, 0] < tol)
    md.node_sets["xmax"] = np.flatnonzero(points[:, 0] > length - tol)
    faces = boundary_face_nodes(md)
    fx = points[faces, 0]
    end = np.all(fx < tol, axis=1) | np.all(fx > length - tol, axis=1)
    md.node_sets["lateral"] = np.unique(faces[~end])
    md.cell_fibres = fusiform_fibre_field(length, radius_mid, radius_end)(md.cell_centroids())
    return md
