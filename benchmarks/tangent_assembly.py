"""Tangent assembly: PETSc insertion per cell against DOLFINx's CSR matrix + one COO copy.

The muscle cube of ``benchmarks/cube.py`` (N^3 hexahedra, Q1/P0/P0), taken two quasi-static
steps (stretch 1.1) so that the tangent is that of a deformed state. Then, alternately, in the
same process and on the same state:

- ``petsc``: ``A.zeroEntries()``, ``dolfinx.fem.petsc.assemble_matrix`` (``MatSetValuesLocal``
  for each cell's element matrix), ``A.assemble()``;
- ``csr+coo``: :class:`lambdamuscle.fem.matrix_assembly.CSRMatrixAssembler`, what Newton uses
  (the cells into a ``dolfinx.la.MatrixCSR``, then one ``MatSetValuesCOO``).

Run: .venv/bin/python benchmarks/tangent_assembly.py [N ...]            (default 10 20)
     .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/tangent_assembly.py [N ...]
Prints per N: cells per rank, the mean time of each path over the repeats (the maximum over
ranks), their ratio, and |A_csr+coo - A_petsc| / |A_petsc|.
"""

from __future__ import annotations

import sys
import time

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx
from lambdamuscle.bench.cube import cube_problem
from lambdamuscle.fem.matrix_assembly import CSRMatrixAssembler
from lambdamuscle.solvers.stepping import StepControl, run_steps

REPEATS = 20


def measure(n: int, comm=MPI.COMM_WORLD) -> dict:
    pr = cube_problem(n, comm)
    pr.build()
    run_steps(pr, StepControl(t_end=0.2, dt=0.1, dt_max=0.1))
    form, bcs = pr.jacobian_form, pr.bcs
    A = dolfinx.fem.petsc.create_matrix(form)
    csr = CSRMatrixAssembler(form)

    def petsc():
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, form, bcs=bcs, diag=1.0)
        A.assemble()

    def coo():
        csr.assemble(bcs, diag=1.0)

    petsc()
    coo()  # first calls: allocation, not timed
    times = {"petsc": 0.0, "csr+coo": 0.0}
    for _ in range(REPEATS):
        for name, fn in (("petsc", petsc), ("csr+coo", coo)):
            comm.Barrier()
            t0 = time.perf_counter()
            fn()
            times[name] += time.perf_counter() - t0
    times = {k: comm.allreduce(v / REPEATS, op=MPI.MAX) for k, v in times.items()}
    D = A.copy()
    D.axpy(-1.0, csr.A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    diff = D.norm() / A.norm()
    cells = pr.mesh.topology.index_map(3).size_local
    for m in (A, D):
        m.destroy()
    csr.destroy()
    return {"n": n, "ranks": comm.size, "cells_per_rank_max": comm.allreduce(cells, op=MPI.MAX),
            **times, "ratio": times["petsc"] / times["csr+coo"], "difference": diff}


def main(sizes: list[int]) -> None:
    comm = MPI.COMM_WORLD
    measure(2, comm)  # compile the forms
    for n in sizes:
        r = measure(n, comm)
        if comm.rank == 0:
            print(f"N = {n:3d}, {r['ranks']} rank(s), <= {r['cells_per_rank_max']} cells a rank: "
                  f"petsc {1e3 * r['petsc']:8.2f} ms, csr+coo {1e3 * r['csr+coo']:8.2f} ms, "
                  f"ratio {r['ratio']:.2f}, difference {r['difference']:.1e}", flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [10, 20])
