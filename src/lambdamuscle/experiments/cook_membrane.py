"""Cook's membrane (a tapered cantilever under end shear), the locking benchmark.

Plane strain in 3D (one layer of cells, u_z = 0): the trapezoid (0,0)-(48,44)-(48,60)-(0,44)
mm, clamped at x = 0, shear traction on x = 48 with total force ``force_per_thickness`` per
mm of thickness (default 100 N/mm: 6.25 MPa over the 16 mm edge), nearly incompressible
neo-Hookean (E = 240.565 MPa, nu = 0.4999: mu = 80.194 MPa, kappa = 400.9 GPa). The vertical
displacement of the top corner (48, 60) is reported. Q1 displacement elements lock (the tip
barely moves on coarse meshes); the mixed u/p/J elements converge under refinement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet, Traction
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.materials.isotropic import NeoHookean
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.stepping import StepControl, run_steps

MM = 1e-3


@dataclass
class CookResult:
    n: int
    cell_type: str
    formulation: str
    tip_uy: float  # m
    dofs: int
    newton_iterations: int


def cook_mesh(n: int, cell_type: str = "hexahedron", thickness: float = 1.0):
    md = box_mesh(1.0, 1.0, 1.0, n, n, 1, cell_type=cell_type)
    xi, eta, zeta = md.points.T.copy()
    md.points[:, 0] = 48.0 * xi * MM
    md.points[:, 1] = (44.0 * xi + eta * (44.0 - 28.0 * xi)) * MM
    md.points[:, 2] = thickness * zeta * MM
    return md


def run_cook(n: int, *, cell_type: str = "hexahedron", formulation: str = "mixed",
             nu: float = 0.4999, E: float = 240.565e6, force_per_thickness: float = 100.0,
             steps: int = 5, comm=MPI.COMM_WORLD) -> CookResult:
    md = cook_mesh(n, cell_type)
    fm = create_fe_mesh(md, comm)
    mu = E / (2.0 * (1.0 + nu))
    kappa = E / (3.0 * (1.0 - 2.0 * nu))
    mat = NeoHookean(mu=mu, kappa=kappa)
    traction = force_per_thickness / MM / (16.0 * MM)  # (N/mm of thickness) / (16 mm) -> Pa

    def everywhere(x):
        return np.ones(x.shape[1], dtype=bool)

    pr = SolidProblem(
        fm, [MaterialRegion("all", mat)], formulation=formulation,
        dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmin", 1), Dirichlet(everywhere, 2)],
        loads=[Traction("xmax", (0.0, traction, 0.0), scale=lambda t: t)],
    )
    summary = run_steps(pr, StepControl(t_end=1.0, dt=1.0 / steps, dt_max=1.0 / steps))
    sub = pr.W.sub(0).sub(1) if pr.mixed else pr.W.sub(1)
    V, mapping = collapse(sub)
    x = V.tabulate_dof_coordinates()
    near = np.flatnonzero(np.hypot(x[:, 0] - 48 * MM, x[:, 1] - 60 * MM) < 1e-9)
    vals = pr.w.x.array[mapping[near]]
    total = comm.allreduce(float(vals.sum()), op=MPI.SUM)
    count = comm.allreduce(len(near), op=MPI.SUM)
    dofs = pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs
    return CookResult(n, cell_type, formulation, total / count, dofs, summary.newton_iterations)
