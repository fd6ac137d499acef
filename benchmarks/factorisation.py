"""The factorisation Newton pays per tangent refresh: MUMPS LU against LDL^T (the
symmetric factorisation of ``NewtonOptions.symmetric = "auto"``), and the fill-reducing
orderings, on the condensed matrix S of the muscle cube (or the whole K), in one process.

    .venv/bin/python benchmarks/factorisation.py --n 20 --repeats 2 --json out/factor.json
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/factorisation.py --n 20

The cube (lambdamuscle.bench.cube) is solved one step (stretch 1.05), the tangent assembled
and S formed as Newton forms it. Per variant, on a copy of S, a fresh KSP: analysis +
factorisation (``first_s``), a numeric-only refactorisation of new values with the same
pattern (``numeric_s``: what Newton pays after the first, the symbolic analysis kept), one
solve; MUMPS's INFOG(7) (ordering used), INFOG(16/17) (estimated MB, max rank / all ranks),
INFOG(18/19) (MB allocated in the factorisation), INFOG(29) (factor entries), and the
update's difference from LU's. Variants alternate, ``--repeats`` times; the best time is
kept. Timings: the maximum over ranks.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lambdamuscle  # noqa: F401
from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.bench import machine
from lambdamuscle.bench.cube import cube_problem
from lambdamuscle.solvers.linear import asymmetry
from lambdamuscle.solvers.stepping import StepControl, run_steps

ORDERINGS = {"amd": 0, "amf": 2, "scotch": 3, "pord": 4, "metis": 5, "qamd": 6, "auto": 7}


def time_variant(M, rhs, kind: str, ordering: str | None, comm, tag: str) -> dict:
    A = M.duplicate(copy=True)
    if kind == "cholesky":
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        A.setOption(PETSc.Mat.Option.SPD, False)
    x = rhs.duplicate()
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType(kind)
    pc.setFactorSolverType("mumps")
    pc.setFactorSetUpSolverType()
    F = pc.getFactorMatrix()
    if ordering is not None:
        F.setMumpsIcntl(7, ORDERINGS[ordering])
    comm.Barrier()
    t0 = time.perf_counter()
    ksp.setUp()
    pc.setUp()
    t1 = time.perf_counter()
    ksp.solve(rhs, x)
    t2 = time.perf_counter()
    A.scale(2.0)
    A.scale(0.5)
    comm.Barrier()
    t3 = time.perf_counter()
    ksp.setUp()
    pc.setUp()
    t4 = time.perf_counter()
    mx = lambda v: float(comm.allreduce(v, op=MPI.MAX))  # noqa: E731
    out = {"first_s": mx(t1 - t0), "solve_s": mx(t2 - t1), "numeric_s": mx(t4 - t3),
           "ordering_used": int(F.getMumpsInfog(7)),
           "estimated_mb_max_rank": int(F.getMumpsInfog(16)),
           "estimated_mb_all_ranks": int(F.getMumpsInfog(17)),
           "factor_mb_max_rank": int(F.getMumpsInfog(18)),
           "factor_mb_all_ranks": int(F.getMumpsInfog(19)),
           "factor_entries": int(F.getMumpsInfog(29)),
           "reason": int(ksp.getConvergedReason())}
    sol = x.copy()
    for obj in (ksp, A, x):
        obj.destroy()
    return out, sol


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--orderings", default="auto,metis,amd,pord,scotch,qamd,amf")
    p.add_argument("--matrix", choices=("condensed", "full"), default="condensed")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    pr = cube_problem(args.n, comm)
    run_steps(pr, StepControl(t_end=0.1, dt=0.1, dt_max=0.1))
    solver = pr._solver
    solver.assemble_residual()
    solver.assemble_tangent()
    lin = solver.linear
    if args.matrix == "condensed":
        lin.factorise()
        M = lin.S
        rhs = M.createVecLeft()
        rhs.array[:] = 1.0
    else:
        M, rhs = solver.A, solver.b.copy()
    variants = [("lu", o) for o in args.orderings.split(",")] + \
        [("cholesky", o) for o in args.orderings.split(",")]
    res: dict = {}
    ref = None
    for rep in range(args.repeats):
        for kind, order in variants:
            name = f"{kind}/{order}"
            try:
                r, sol = time_variant(M, rhs, kind, None if order == "default" else order,
                                      comm, name)
            except PETSc.Error as exc:
                res[name] = [{"error": f"PETSc error {exc.ierr}"}]
                continue
            if ref is None:
                ref = sol.copy()
            sol.axpy(-1.0, ref)
            r["difference_from_first"] = sol.norm() / ref.norm()
            sol.destroy()
            res.setdefault(name, []).append(r)
            if comm.rank == 0:
                print(f"{name} (repeat {rep}): first {r['first_s']:.3f} s, numeric "
                      f"{r['numeric_s']:.3f} s, solve {r['solve_s']:.4f} s, factor "
                      f"{r['factor_mb_all_ranks']} MB, entries {r['factor_entries']}, "
                      f"ordering {r['ordering_used']}, diff {r['difference_from_first']:.1e}",
                      flush=True)
    best = {k: {key: (min(x[key] for x in v) if key.endswith("_s") else v[-1][key])
                for key in v[-1]} for k, v in res.items() if "error" not in v[-1]}
    out = {"n": args.n, "ranks": comm.size, "matrix": args.matrix,
           "unknowns": M.getSize()[0], "asymmetry": asymmetry(M),
           "machine": machine.describe(), "load_average_end": machine.load_average(),
           "best": best, "runs": res}
    if comm.rank == 0:
        print(json.dumps({k: [round(v["first_s"], 3), round(v["numeric_s"], 3),
                              round(v["solve_s"], 4), v["factor_mb_all_ranks"]]
                          for k, v in best.items()}))
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
