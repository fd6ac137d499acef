"""Meshes and problems of the contact tests: two blocks stacked in one mesh (the patch
test) and a cylinder-like indenter on a block (Hertz)."""

from __future__ import annotations

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.contact import ContactPair
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.solvers.newton import NewtonOptions

L = 1e-3  # block edge (m)
NH = dict(mu=5e3, kappa=1e6)  # E ~ 15 kPa, like the face tissue
E = 9 * NH["kappa"] * NH["mu"] / (3 * NH["kappa"] + NH["mu"])
TIGHT = NewtonOptions(rtol=1e-12, atol=1e-15)
UP, DOWN = ((0.0, 0.0, 1.0), 0.5), ((0.0, 0.0, -1.0), 0.5)


def _merge(a: MeshData, b: MeshData) -> MeshData:
    pts = np.vstack([a.points, b.points])
    cells = np.vstack([a.cells, b.cells + len(a.points)])
    return MeshData(pts, cells, "hexahedron",
                    cell_sets={"all": np.arange(len(cells)),
                               "lower": np.arange(len(a.cells)),
                               "upper": len(a.cells) + np.arange(len(b.cells))})


def two_blocks(n_lower: int, n_upper: int, gap: float = 0.0) -> MeshData:
    """[0, L]^3 (n_lower^3 hexahedra) and [0, L]^2 x [L + gap, 2 L + gap] (n_upper^3) in one
    mesh; node sets bottom, top, x0, y0, interface_lower (z = L of the lower block),
    interface_upper (z = L + gap of the upper block)."""
    a = box_mesh(L, L, L, n_lower, n_lower, n_lower)
    b = box_mesh(L, L, L, n_upper, n_upper, n_upper, origin=(0.0, 0.0, L + gap))
    md = _merge(a, b)
    p, na = md.points, len(a.points)
    tol = 1e-9 * L
    md.node_sets = {
        "bottom": np.flatnonzero(np.abs(p[:, 2]) < tol),
        "top": np.flatnonzero(np.abs(p[:, 2] - 2 * L - gap) < tol),
        "x0": np.flatnonzero(np.abs(p[:, 0]) < tol),
        "y0": np.flatnonzero(np.abs(p[:, 1]) < tol),
        "interface_lower": np.flatnonzero(np.abs(a.points[:, 2] - L) < tol),
        "interface_upper": na + np.flatnonzero(np.abs(b.points[:, 2] - L - gap) < tol),
    }
    return md


def blocks_problem(n_lower: int, n_upper: int, push: float, gap: float = 0.0,
                   newton: NewtonOptions = TIGHT, comm=None, **pair_kw) -> SolidProblem:
    """The two blocks on symmetry planes x = 0, y = 0, the bottom held in z and the top
    pushed down by ``push``; contact between the interface faces."""
    from lambdamuscle._dolfinx import MPI

    fm = create_fe_mesh(two_blocks(n_lower, n_upper, gap), comm or MPI.COMM_WORLD)
    kw = dict(modulus=E, factor=100.0) | pair_kw
    pair = ContactPair("blocks", "interface_lower", "interface_upper", facing_a=UP,
                       facing_b=DOWN, **kw)
    return SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **NH))],
                        dirichlet=[Dirichlet("bottom", 2), Dirichlet("x0", 0),
                                   Dirichlet("y0", 1), Dirichlet("top", 2, -push)],
                        contacts=[pair], newton=newton)


def graded(n: int, length: float, ratio: float) -> np.ndarray:
    """n + 1 coordinates on [0, length], the first interval 1 / ratio of the last (geometric)."""
    if ratio == 1.0:
        return np.linspace(0.0, length, n + 1)
    q = ratio ** (1.0 / (n - 1))
    d = q ** np.arange(n)
    return np.concatenate([[0.0], np.cumsum(d)]) * length / d.sum()


def structured(xs: np.ndarray, zs: np.ndarray, thickness: float) -> MeshData:
    """One layer of hexahedra over the grid xs x zs (ascending), y in [0, thickness]."""
    nx, nz = len(xs) - 1, len(zs) - 1
    md = box_mesh(1.0, thickness, 1.0, nx, 1, nz)
    p = md.points
    i = np.rint(p[:, 0] * nx).astype(int)
    k = np.rint(p[:, 2] * nz).astype(int)
    p[:, 0] = xs[i]
    p[:, 2] = zs[k]
    return md
