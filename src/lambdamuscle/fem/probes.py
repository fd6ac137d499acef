"""What users read off a solved problem: reactions by node set, volume integrals and
averages, and fields evaluated at points.

    reaction(where)    = sum over the dofs of ``where`` of R_u(w)        (N, per component)
    <T>                = 1/V0 int T dV   (reference volume V0)
    field at x         = the FE interpolant at the reference point x (found on any rank)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx, ufl
from lambdamuscle.fem.jit import compile_form


def cell_tree(mesh) -> dolfinx.geometry.BoundingBoxTree:
    """A bounding-box tree of the owned cells (for :func:`evaluate_at`)."""
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    return dolfinx.geometry.bb_tree(mesh, tdim, entities=np.arange(n, dtype=np.int32))


def evaluate_at(f: dolfinx.fem.Function, points, tree=None) -> np.ndarray:
    """``f`` at reference points (n, 3): (n, value size); NaN where no rank's cells hold
    the point. Collective: every rank passes the same points and gets all values.
    ``tree``: a :func:`cell_tree` of f's mesh to reuse (built when None)."""
    mesh = f.function_space.mesh
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    size = int(np.prod(f.function_space.value_shape)) if f.function_space.value_shape else 1
    tree = cell_tree(mesh) if tree is None else tree
    candidates = dolfinx.geometry.compute_collisions_points(tree, pts)
    colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, pts)
    cells = np.full(len(pts), -1, dtype=np.int32)
    for i in range(len(pts)):
        links = colliding.links(i)
        if len(links):
            cells[i] = links[0]
    local = np.zeros((len(pts), size))
    found = cells >= 0
    if found.any():
        local[found] = np.asarray(f.eval(pts[found], cells[found])).reshape(-1, size)
    comm = mesh.comm
    hits = comm.allreduce(found.astype(np.int64), op=MPI.SUM)
    total = comm.allreduce(local, op=MPI.SUM)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / hits[:, None]
    out[hits == 0] = np.nan
    return out


def internal_force_vector(problem) -> PETSc.Vec:
    """R(w) without boundary-condition modification (reaction forces on fixed dofs)."""
    problem.build()
    b = dolfinx.fem.petsc.create_vector(problem.W)
    with b.localForm() as bl:
        bl.set(0.0)
    dolfinx.fem.petsc.assemble_vector(b, problem.residual_form)
    problem.add_nodal_forces(b.array_w)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def reaction_force(problem, where) -> np.ndarray:
    """Sum of the residual (= reaction) over the nodes of ``where``, per component (N)."""
    b = internal_force_vector(problem)
    n_owned = problem.W.dofmap.index_map.size_local * problem.W.dofmap.index_map_bs
    out = np.zeros(3)
    for i in range(3):
        wd, _, _, _ = problem.locate_component_dofs(where, i)
        out[i] = b.array_r[wd[wd < n_owned]].sum()
    b.destroy()
    return problem.mesh.comm.allreduce(out, op=MPI.SUM)


def integrate(problem, expr_per_region: Callable) -> float:
    """sum over regions of int expr(tag, kin, p) dV (reference volume)."""
    u, p, _ = problem.fields()
    kin = problem.kinematics(u)
    total = 0
    for tag in range(len(problem.regions)):
        total = total + expr_per_region(tag, kin, p) * problem.dx(tag)
    val = dolfinx.fem.assemble_scalar(compile_form(total))
    return problem.mesh.comm.allreduce(val, op=MPI.SUM)


class TensorAverages:
    """Reference-volume averages of 3x3 tensor fields, one compiled form each (tested with
    DG0 tensors), cached per name."""

    def __init__(self, problem):
        self.problem = problem
        self._forms: dict[str, tuple] = {}
        self._volume: float | None = None

    def __call__(self, key: str, builder: Callable) -> np.ndarray:
        pr = self.problem
        if key not in self._forms:
            T0 = dolfinx.fem.functionspace(pr.mesh, ("DG", 0, (3, 3)))
            tau = ufl.TestFunction(T0)
            u, p, _ = pr.fields()
            kin = pr.kinematics(u)
            form = sum(ufl.inner(builder(t, kin, p if pr.mixed else None), tau) * pr.dx(t)
                       for t in range(len(pr.regions)))
            self._forms[key] = (compile_form(form), T0.dofmap.index_map.size_local)
        form, n_owned = self._forms[key]
        vec = dolfinx.fem.assemble_vector(form)
        vec.scatter_reverse(dolfinx.la.InsertMode.add)
        local = vec.array[: n_owned * 9].reshape(-1, 9).sum(axis=0)
        total = pr.mesh.comm.allreduce(local, op=MPI.SUM)
        if self._volume is None:
            self._volume = integrate(pr, lambda tag, kin, p: 1.0)
        return total.reshape(3, 3) / self._volume
