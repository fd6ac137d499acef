"""A reference run for the parallel-consistency check: the same large-deformation problem on
any number of MPI ranks must give the same Newton history and reaction forces.

    mpiexec -n 2 python -m lambdamuscle.experiments.mpi_check OUT.json
"""

from __future__ import annotations

import json
import sys

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.materials.isotropic import NeoHookean
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.sets import cell_set_where
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps


def run(n: int = 4) -> dict:
    md = box_mesh(1e-3, 1e-3, 3e-3, n, n, 3 * n)
    upper = cell_set_where(md, lambda x: x[:, 2] > 1.5e-3, name="upper")
    md.cell_sets["lower"] = np.setdiff1d(np.arange(md.num_cells), upper)
    fm = create_fe_mesh(md, MPI.COMM_WORLD)
    muscle = Blemker(g1=500.0, g2=500.0, kappa=1e7, activation=0.02)
    fat = NeoHookean(mu=5e3, kappa=1e7)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 0.6e-3 * t), Dirichlet("zmax", 1, 0.0),
        Dirichlet("zmax", 2, lambda t: 0.9e-3 * t)]
    pr = SolidProblem(fm, [MaterialRegion("upper", muscle), MaterialRegion("lower", fat)],
                      fibres=(0.0, 0.3, 1.0), dirichlet=bcs,
                      newton=NewtonOptions(rtol=1e-11))
    histories = []
    # steps of 0.125: each converges in 5-6 iterations (a first step of 0.25 needs exactly the
    # 20 allowed, and whether it makes it then turns on round-off, not on the partition)
    summary = run_steps(pr, StepControl(t_end=1.0, dt=0.125, dt_max=0.125),
                        on_step=lambda rec: histories.append(rec.residual_norms))
    return {
        "ranks": MPI.COMM_WORLD.size,
        "reaction_top": pr.reaction_force("zmax").tolist(),
        "reaction_bottom": pr.reaction_force("zmin").tolist(),
        "newton_iterations": summary.newton_iterations,
        "histories": histories,
    }


if __name__ == "__main__":
    result = run()
    if MPI.COMM_WORLD.rank == 0:
        with open(sys.argv[1], "w") as f:
            json.dump(result, f)
