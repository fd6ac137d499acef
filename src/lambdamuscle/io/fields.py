"""Derived fields of a solid problem, sampled per cell (DG0) for output:

    J                 det F
    fibre_stretch     lam = |F a0|
    fibre_stress      Cauchy stress along the current fibre, a . sigma a (Pa)
    von_mises         sqrt(3/2 dev(sigma) : dev(sigma)) (Pa)
and the displacement, interpolated into Lagrange of the mesh's geometric degree. The cell
values are quadrature-weighted averages over the problem's own quadrature points (where the
per-point muscle history lives).

The fibre fields exist only where fibres mean something: on the cells of regions whose
material has fibres or that carry an active muscle (:func:`fibre_regions`); elsewhere they
are NaN (ParaView leaves NaN cells out of the colour range and draws them in its NaN colour).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import basix, dolfinx, ufl
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.fem.solid import collapse


def muscle_cells(problem) -> dict[str, np.ndarray]:
    """Name -> local cells (owned and ghost) of each active muscle of the problem
    (``problem.muscles``), and of any other fibre stress added to a region (named by the
    region's cell set)."""
    out: dict[str, np.ndarray] = {m.name: np.asarray(m.cells, dtype=np.int32)
                                  for m in problem.muscles}
    owned_by_muscles = {m.region for m in problem.muscles}
    for region in sorted(set(problem.fibre_terms) - owned_by_muscles):
        out[problem.regions[region].cell_set] = np.asarray(problem.region_cells[region],
                                                           dtype=np.int32)
    return out


def fibre_regions(problem) -> list[int]:
    """Regions with fibres: an anisotropic material or an active muscle."""
    active = set(problem.fibre_terms)
    return [t for t, r in enumerate(problem.regions)
            if r.material.has_fibres or t in active]


class FieldSampler:
    """Displacement (nodal) and cell fields (DG0) of a solid problem, updated on demand."""

    def __init__(self, problem):
        self.problem = problem
        mesh = problem.mesh
        self.Vu = dolfinx.fem.functionspace(mesh, ("Lagrange", problem.output_degree, (3,)))
        self.u = dolfinx.fem.Function(self.Vu, name="displacement")
        Q0 = dolfinx.fem.functionspace(mesh, ("DG", 0))
        names = ["J", "von_mises"]
        if problem.a0 is not None:
            names += ["fibre_stretch", "fibre_stress"]
        self.cell_fields = {n: dolfinx.fem.Function(Q0, name=n) for n in names}
        for n in names[2:]:
            self.cell_fields[n].x.array[:] = np.nan  # no fibres: no value
        pts, wts = basix.make_quadrature(mesh.basix_cell(), problem.quadrature_degree)
        self._weights = wts / wts.sum()
        fibres = fibre_regions(problem)
        u, p, _ = problem.fields()
        kin = problem.kinematics(u)
        self._exprs = []
        for tag in range(len(problem.regions)):
            sigma = problem.cauchy(tag, kin, p if problem.mixed else None)
            dev = sigma - ufl.tr(sigma) / 3.0 * ufl.Identity(3)
            e = {"J": kin.J, "von_mises": ufl.sqrt(1.5 * ufl.inner(dev, dev))}
            if problem.a0 is not None and tag in fibres:
                e["fibre_stretch"] = kin.lam
                e["fibre_stress"] = ufl.dot(kin.a, sigma * kin.a)
            cells = problem.region_cells[tag]
            self._exprs.append(
                (cells, {n: compile_expression(x, pts) for n, x in e.items()}))
        if problem.mixed:
            V, self._u_map = collapse(problem.W.sub(0))
            self._u_src = dolfinx.fem.Function(V)

    def update(self) -> None:
        pr = self.problem
        if pr.mixed:
            self._u_src.x.array[:] = pr.w.x.array[self._u_map]
            self.u.interpolate(self._u_src)
        else:
            self.u.interpolate(pr.w)
        mesh = pr.mesh
        for cells, exprs in self._exprs:
            if len(cells) == 0:
                continue
            for name, ex in exprs.items():
                f = self.cell_fields[name]
                vals = np.asarray(ex.eval(mesh, cells)).reshape(len(cells), -1)
                dofs = f.function_space.dofmap.list[cells, 0]
                f.x.array[dofs] = vals @ self._weights
        for f in self.cell_fields.values():
            f.x.scatter_forward()

    def functions(self) -> list:
        return [self.u, *self.cell_fields.values()]

    def cell_values(self, name: str) -> np.ndarray:
        f = self.cell_fields[name]
        n = f.function_space.dofmap.index_map.size_local
        return f.x.array[:n]
