"""The pieces of one Newton iteration, timed one by one on a built problem: the residual
(its kernel alone, the Dirichlet check, the whole assembly), the tangent assembly, the
factorisation (forming the condensed S: the sub-matrix copies, D^-1, the triple product;
the symmetry check; the whole of it with MUMPS), the linear solve (and the KSP
back-substitution alone), per rank, in wall and CPU time.

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/newton_pieces.py --case face-dfm
    .venv/bin/python benchmarks/newton_pieces.py --case cube-10 --json out/pieces.json

``face-dfm`` / ``face-hill``: the Badin face (``--t-end`` of protrusion first, default 0.1 s,
with ``linearised_step = true, linearised_rtol = 0.05, convergence = "increment"``);
``cube-N``: the bench cube run to its end. Each piece is repeated ``--repeats`` times (the
factorisation and the tangent a fifth as often) after a barrier; wall and process CPU time
per call are given per rank, with the load average. CPU time under MPI counts the waits
(MPICH polls), so on 2 ranks it is an upper bound of the work.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lambdamuscle  # noqa: F401  (sets up dolfinx)
from lambdamuscle._dolfinx import MPI, dolfinx
from lambdamuscle.bench import machine
from lambdamuscle.bench.instrument import RunTimer
from lambdamuscle.solvers.linear import ReducedSolve, asymmetry


def build(case: str, t_end: float, comm):
    """The problem after its run (a face protrusion to t_end, or the whole cube)."""
    if case.startswith("cube-"):
        from lambdamuscle.bench.cube import cube_control, cube_problem

        pr = cube_problem(int(case.split("-")[1]), comm)
        RunTimer().run(pr, cube_control())
        return pr
    from lambdamuscle.bench.cases import badin_dir
    from lambdamuscle.experiments.protrusion import ProtrusionSettings, protrusion_simulation
    from lambdamuscle.models.face_setup import badin_setup

    newton = dict(linearised_step=True, linearised_rtol=0.05, convergence="increment")
    s = ProtrusionSettings(model=case.split("-")[1], t_end=t_end, dt=0.005,
                           show_progress=False, newton=newton)
    sim, control = protrusion_simulation(badin_setup(badin_dir()), s, comm)
    RunTimer().run(sim.problem, control)
    return sim.problem


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--case", default="face-dfm",
                   help="face-dfm, face-hill or cube-N (N cells a side)")
    p.add_argument("--t-end", type=float, default=0.1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    pr = build(args.case, args.t_end, comm)
    ns = pr._solver
    lin = ns.linear
    out = {"case": args.case, "ranks": comm.size, "load_average_start": machine.load_average(),
           "pieces_ms": {}}

    def timeit(name, f, n):
        f()
        comm.Barrier()
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(n):
            f()
        wall, cpu = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
        comm.Barrier()
        walls, cpus = comm.gather(wall * 1e3), comm.gather(cpu * 1e3)
        if comm.rank == 0:
            out["pieces_ms"][name] = {"wall_per_rank": walls, "cpu_per_rank": cpus}
            print(f"{name:34s} wall ms/rank {[round(x, 2) for x in walls]}  "
                  f"cpu ms/rank {[round(x, 2) for x in cpus]}", flush=True)

    b = ns.b

    def residual_kernel():
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, ns.residual)

    n = max(args.repeats, 1)
    m = max(n // 5, 1)
    timeit("residual kernel (local)", residual_kernel, n)
    timeit("Dirichlet check", ns.dirichlet_values_hold, n)
    timeit("residual assembly (whole)", ns.assemble_residual, n)
    timeit("tangent assembly", ns.assemble_tangent, m)
    if isinstance(lin, ReducedSolve):
        timeit("S: sub-matrix copies", lin._take_blocks, m)
        if lin.condensed:
            timeit("S: D^-1 of the cell blocks", lin._invert_cell_blocks, m)
            timeit("S: triple product", lambda: lin.Krc.matMatMult(lin.Dinv, lin.Kcr,
                                                                    result=lin.T), m)
        ns.assemble_tangent()
        timeit("symmetry check", lambda: asymmetry(lin.S), m)
    timeit("factorisation (whole)", lin.factorise, m)
    timeit("linear solve (whole)", lambda: lin.solve(ns.b, ns.dw), n)
    if isinstance(lin, ReducedSolve):
        timeit("back-substitution (KSP only)",
               lambda: lin.ksp.solve(lin._r[0], lin._work[0]), n)
    F = lin.ksp.getPC().getFactorMatrix()
    out["factor_entries"] = int(F.getMumpsInfog(29))
    out["unknowns_factorised"] = int(lin.operator.getSize()[0])
    out["load_average_end"] = machine.load_average()
    if comm.rank == 0:
        print(f"factor entries {out['factor_entries']}, unknowns {out['unknowns_factorised']},"
              f" load {out['load_average_start']} -> {out['load_average_end']}")
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
