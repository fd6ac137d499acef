"""The same code on several MPI ranks: run it as

    .venv/bin/mpiexec -n 2 .venv/bin/python examples/python/05_parallel.py

The mesh is partitioned when it becomes an FE mesh; assembly, the MUMPS solves, reactions
and probes are collective, so every rank gets the same answers (rank 0 prints them).
A fusiform DFM muscle is stretched 10 % quasi-statically with its command at rest length.
"""
from mpi4py import MPI

import lambdamuscle as lm

comm = MPI.COMM_WORLD
md = lm.fusiform_muscle_mesh(0.03, 0.006, 0.002, n_axial=8, n_radial=2, n_circ=8)
problem = lm.SolidProblem(          # fibres: the mesh's own, along the spindle's meridians
    lm.create_fe_mesh(md, comm),
    [lm.MaterialRegion("all", lm.MooneyRivlin(c10=2500.0, c20=1175.0, kappa=1e6))],
    dirichlet=[*lm.fixed("xmin"), lm.Dirichlet("xmax", 0, lambda t: 0.003 * t)],
    muscles=[lm.Muscle("fusiform", "all", lm.DFM(sigma_max=1e5, k=3.36, lambda_star=1.0))])
summary = lm.run_steps(problem, lm.StepControl(t_end=1.0, dt=0.25))
force = problem.reaction_force("xmax")
if comm.rank == 0:
    print(f"{comm.size} rank(s): {summary.newton_iterations} Newton iterations, "
          f"end force {force[0]:.6f} N")
