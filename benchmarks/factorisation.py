"""The factorisation Newton pays per tangent refresh: MUMPS LU against LDL^T (the
symmetric factorisation of ``NewtonOptions.symmetric = "auto"``), the fill-reducing
orderings and MUMPS's block low-rank (BLR) factorisation, on the condensed matrix S of the
muscle cube or of the Badin face (or the whole K), in one process.

    .venv/bin/python benchmarks/factorisation.py --n 20 --repeats 2 --json out/factor.json
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/factorisation.py --n 20
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/factorisation.py --case face-dfm \
        --variant cholesky --variant cholesky:35=2,cntl7=1e-8

``--ab ldlt,auto --t-end 0.3 --repeats 2`` instead runs the cube's first steps by Newton
with each ``NewtonOptions.factorisation`` in turns: CPU time per Newton iteration, the factor
time per iteration, fallbacks, the answers' difference.

``--newton 35=2,cntl7=1e-8`` instead runs the cube's step twice by Newton, with the exact
factor and with these controls in ``NewtonOptions.petsc_options``: iterations, residual
norms, CPU time and the solutions' relative difference.

PARDISO (MKL, ``NewtonOptions.direct_solver = "pardiso"``, solvers/pardiso.py) on the same
S: ``--variant pardiso-spd`` (mtype 2, L L^T), ``pardiso-ldlt`` (mtype -2, Bunch-Kaufman
pivoting), ``pardiso-lu`` (mtype 11), each ``[:threads=T,K=V,...]`` (K a 0-based iparm
index), timed as MUMPS's variants (analysis + factorisation, numeric-only refactorisation,
solve; iparm[17] factor entries, iparm[18] MFlop, iparm[22] negative pivots, MKL's memory
iparm[14..16]), alternating with them:

    .venv/bin/python benchmarks/factorisation.py --n 20 --repeats 3 --variant spd \
        --variant cholesky --variant pardiso-spd --variant pardiso-ldlt \
        --variant pardiso-spd:threads=2 --json out/pardiso_factor.json

and ``--ab auto,auto@pardiso`` runs Newton with each direct solver in turns
(``KIND@SOLVER``: NewtonOptions.factorisation @ direct_solver).

``--variant KIND[:KEY=VALUE,...]`` (repeatable; KIND ``lu``, ``cholesky`` (the matrix
flagged symmetric: MUMPS SYM = 2, LDL^T with pivoting, what Newton uses) or ``spd``
(flagged positive definite too: SYM = 1, LDL^T without pivoting); KEY an ICNTL
number, ``7=5`` for METIS, or ``cntlN``) replaces the default list (LU and LDL^T under each
of ``--orderings``). BLR (ICNTL(35) = 1 automatic, 2 BLR factors in the solve too, 3 BLR in
the factorisation only; CNTL(7) the dropping tolerance eps; ICNTL(36) 0 UFSC / 1 UCFS;
ICNTL(37) compressed contribution blocks) makes the factor approximate: each variant's
update is compared with the first variant's (``difference_from_first``) and its residual
||S x - b|| / ||b|| is given (``residual``), with INFOG(12) (negative pivots: the
inertia), INFOG(13) (delayed pivots) and RINFOG(3) (the factorisation's flops).

The cube (lambdamuscle.bench.cube) is solved one step (stretch 1.05), the tangent assembled
and S formed as Newton forms it. Per variant, on a copy of S, a fresh KSP: analysis +
factorisation (``first_s``), a numeric-only refactorisation of new values with the same
pattern (``numeric_s``: what Newton pays after the first, the symbolic analysis kept), the
solve (``solve_s``: the faster of the first and the mean of 5 more); MUMPS's INFOG(7)
(ordering used), INFOG(16/17) (estimated MB, max rank / all ranks), INFOG(18/19) (MB
allocated in the factorisation), INFOG(29) (factor entries; INFOG(35) with BLR's
compression), and the update's difference from the first variant's. Variants alternate,
``--repeats`` times; the best time is kept. Timings: the maximum over ranks; ``*_cpu_s``:
process CPU time summed over ranks (MPICH's polling waits included). ``face-dfm`` /
``face-hill``: the face protruded ``--t-end`` s with the fast face's Newton settings (as
``newton_pieces.py``), its last tangent.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import lambdamuscle  # noqa: F401
from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.bench import machine
from lambdamuscle.bench.cube import cube_problem
from lambdamuscle.solvers.linear import asymmetry
from lambdamuscle.solvers.stepping import StepControl, run_steps


def dgemm_rate(sizes=(256, 512, 1024, 2048, 4096), seconds: float = 0.5) -> dict:
    """GFlop/s of C = A B (n x n, double) with the OpenBLAS that PETSc and MUMPS link
    (dolfinx_solver/lib/libopenblas.so.0, cblas_dgemm), one thread: the best of the calls
    made in ``seconds`` per size, 2 n^3 flops a call. The hardware's rate for MUMPS's
    dense kernels (its fronts are dense blocks of ~100-3000 rows)."""
    import ctypes
    import glob
    import os

    import numpy as np
    import petsc4py

    site = os.path.dirname(os.path.dirname(petsc4py.__file__))
    lib = ctypes.CDLL(glob.glob(os.path.join(site, "dolfinx_solver", "lib",
                                             "libopenblas.so*"))[0])
    out = {}
    for n in sizes:
        a, b = np.random.default_rng(0).random((2, n, n))
        c = np.zeros((n, n))
        p = [x.ctypes.data_as(ctypes.c_void_p) for x in (a, b, c)]
        args = (101, 111, 111, n, n, n, ctypes.c_double(1.0), p[0], n, p[1], n,
                ctypes.c_double(0.0), p[2], n)  # row-major, no transposes
        best, t_end = float("inf"), time.perf_counter() + seconds
        while time.perf_counter() < t_end or best == float("inf"):
            t0 = time.perf_counter()
            lib.cblas_dgemm(*args)
            best = min(best, time.perf_counter() - t0)
        out[str(n)] = 2.0 * n ** 3 / best / 1e9
    if np.abs(c - a @ b).max() > 1e-8 * n:  # the last size: the call computed A B
        raise RuntimeError("cblas_dgemm gave a wrong product")
    return out


ORDERINGS = {"amd": 0, "amf": 2, "scotch": 3, "pord": 4, "metis": 5, "qamd": 6, "auto": 7}


PARDISO_KINDS = {"pardiso-spd": 2, "pardiso-ldlt": -2, "pardiso-lu": 11}


def parse_variant(text: str) -> tuple[str, dict, dict]:
    """``KIND[:N=V,cntlN=V,...]`` -> (kind, {icntl N: int}, {cntl N: float}); for a
    PARDISO kind ({iparm index: int} with "threads", {})."""
    kind, _, rest = text.partition(":")
    if kind not in ("lu", "cholesky", "spd", *PARDISO_KINDS):
        raise SystemExit(f"--variant {text!r}: the kind must be lu, cholesky, spd or "
                         f"{', '.join(PARDISO_KINDS)}")
    if kind in PARDISO_KINDS:
        conf: dict = {}
        for item in filter(None, rest.split(",")):
            key, _, value = item.partition("=")
            conf[key if key == "threads" else int(key)] = int(value)
        return kind, conf, {}
    icntl, cntl = {}, {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        if key.startswith("cntl"):
            cntl[int(key[4:])] = float(value)
        else:
            icntl[int(key)] = int(value)
    return kind, icntl, cntl


def time_variant(M, rhs, kind: str, ordering: str | None, comm, tag: str,
                 icntl: dict | None = None, cntl: dict | None = None) -> dict:
    A = M.duplicate(copy=True)
    if kind in ("cholesky", "spd"):
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        A.setOption(PETSc.Mat.Option.SPD, kind == "spd")
        kind = "cholesky"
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
    for k, v in (icntl or {}).items():
        F.setMumpsIcntl(k, v)
    for k, v in (cntl or {}).items():
        F.setMumpsCntl(k, v)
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
    c3, t3 = time.process_time(), time.perf_counter()
    ksp.setUp()
    pc.setUp()
    t4, c4 = time.perf_counter(), time.process_time()
    n_solves = 5
    for _ in range(n_solves):
        ksp.solve(rhs, x)
    t5, c5 = time.perf_counter(), time.process_time()
    r = rhs.duplicate()
    M.mult(x, r)
    r.axpy(-1.0, rhs)
    residual = r.norm() / rhs.norm()
    r.destroy()
    mx = lambda v: float(comm.allreduce(v, op=MPI.MAX))  # noqa: E731
    sm = lambda v: float(comm.allreduce(v, op=MPI.SUM))  # noqa: E731
    out = {"first_s": mx(t1 - t0), "numeric_s": mx(t4 - t3),
           "solve_s": min(mx(t2 - t1), mx((t5 - t4) / n_solves)),
           "numeric_cpu_s": sm(c4 - c3), "solve_cpu_s": sm((c5 - c4) / n_solves),
           "residual": residual, "icntl": dict(icntl or {}), "cntl": dict(cntl or {}),
           "blr": int(F.getMumpsIcntl(35)),
           "ordering_used": int(F.getMumpsInfog(7)),
           "estimated_mb_max_rank": int(F.getMumpsInfog(16)),
           "estimated_mb_all_ranks": int(F.getMumpsInfog(17)),
           "factor_mb_max_rank": int(F.getMumpsInfog(18)),
           "factor_mb_all_ranks": int(F.getMumpsInfog(19)),
           "factor_entries": int(F.getMumpsInfog(29)),
           # INFOG(29): the full-rank factor's entries; with BLR, INFOG(35) is the
           # entries after compression (negative: millions)
           "factor_entries_blr": int(F.getMumpsInfog(35)),
           "negative_pivots": int(F.getMumpsInfog(12)),
           "delayed_pivots": int(F.getMumpsInfog(13)),
           "flops_factorisation": float(F.getMumpsRinfog(3)),
           # RINFOG(3) (all ranks) over the numeric factorisation's wall / summed CPU time
           "gflops_numeric": float(F.getMumpsRinfog(3)) / mx(t4 - t3) / 1e9,
           "gflops_per_cpu_s": float(F.getMumpsRinfog(3)) / sm(c4 - c3) / 1e9,
           "reason": int(ksp.getConvergedReason())}
    sol = x.copy()
    for obj in (ksp, A, x):
        obj.destroy()
    return out, sol


def time_pardiso(M, rhs, kind: str, conf: dict, comm) -> tuple[dict, PETSc.Vec]:
    """A PARDISO variant on a copy of M's values (one rank), as time_variant: analysis +
    factorisation, a numeric-only refactorisation, the solve (5 more, the mean), with MKL's
    figures. ``conf``: "threads" and iparm overrides (0-based index -> value)."""
    from lambdamuscle.solvers import pardiso as pds

    if comm.size > 1:
        raise SystemExit("PARDISO variants run on one rank")
    conf = dict(conf)
    pds.set_pardiso_threads(conf.pop("threads", 1))  # (MKL's setting is process-wide)
    mtype = PARDISO_KINDS[kind]
    indptr, indices, vals = M.getValuesCSR()
    pat = pds._Pattern(indptr, indices, mtype != pds.MTYPE_NONSYMMETRIC)
    values = pat.values(vals)
    h = pds.PardisoHandle(mtype, pat.indptr, pat.indices)
    for k, v in conf.items():
        h.iparm[k] = v
    b = rhs.getArray(readonly=True).copy()
    try:
        t0 = time.perf_counter()
        h.factorise(values)
        t1 = time.perf_counter()
        xa = h.solve(b)
        t2 = time.perf_counter()
        c3, t3 = time.process_time(), time.perf_counter()
        h.factorise(values * 1.0)
        t4, c4 = time.perf_counter(), time.process_time()
        n_solves = 5
        for _ in range(n_solves):
            xa = h.solve(b)
        t5, c5 = time.perf_counter(), time.process_time()
        x = rhs.duplicate()
        x.array[:] = xa
        r = rhs.duplicate()
        M.mult(x, r)
        r.axpy(-1.0, rhs)
        residual = r.norm() / rhs.norm()
        r.destroy()
        mflop = h.mflop
        out = {"first_s": t1 - t0, "numeric_s": t4 - t3,
               "solve_s": min(t2 - t1, (t5 - t4) / n_solves),
               "numeric_cpu_s": c4 - c3, "solve_cpu_s": (c5 - c4) / n_solves,
               "residual": residual, "iparm": {str(k): v for k, v in conf.items()},
               "threads": pds.pardiso_threads(), "mtype": mtype,
               "factor_entries": h.factor_entries, "mflop_factorisation": mflop,
               "flops_factorisation": mflop * 1e6,
               "gflops_numeric": mflop / 1e3 / (t4 - t3),
               "gflops_per_cpu_s": mflop / 1e3 / (c4 - c3),
               "perturbed_pivots": h.perturbed_pivots,
               "negative_pivots": h.inertia[1] if mtype == pds.MTYPE_INDEFINITE else 0,
               "memory_kb": h.memory_kb(),
               "factor_mb_all_ranks": round(h.memory_kb()["peak_kb"] * 1024 / 1e6),
               "factor_entries_blr": 0, "ordering_used": "metis", "reason": 4,
               "mkl": pds.mkl_version()}
    except pds.PardisoError as exc:
        h.release()
        raise PETSc.Error(int(exc.ierr)) from exc
    h.release()
    return out, x


def newton_check(n: int, variant: str, comm) -> dict:
    """The cube's one step (as above) by Newton with the exact factor and with ``variant``'s
    MUMPS controls in ``NewtonOptions.petsc_options`` (LDL^T both): iterations, residual
    norms, CPU time summed over ranks, and the solutions' difference."""
    from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS

    _, icntl, cntl = parse_variant("cholesky:" + variant)
    extra = {f"mat_mumps_icntl_{k}": v for k, v in icntl.items()} | \
        {f"mat_mumps_cntl_{k}": v for k, v in cntl.items()}
    out, w = {}, {}
    for name, opts in (("exact", {}), (variant, extra)):
        pr = cube_problem(n, comm, petsc_options=dict(DEFAULT_PETSC_OPTIONS) | opts)
        c0, t0 = time.process_time(), time.perf_counter()
        summary = run_steps(pr, StepControl(t_end=0.1, dt=0.1, dt_max=0.1))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        F = pr._solver.ksp.getPC().getFactorMatrix()
        step = summary.steps[-1]
        out[name] = {"iterations": int(sum(s.iterations for s in summary.steps)),
                     "residual_norms": [float(r) for r in step.residual_norms],
                     "factorisations": int(step.newton.factorisations),
                     "wall_s": float(comm.allreduce(wall, op=MPI.MAX)),
                     "cpu_s_all_ranks": float(comm.allreduce(cpu, op=MPI.SUM)),
                     "icntl_35": int(F.getMumpsIcntl(35)),
                     "factor_entries": int(F.getMumpsInfog(29)),
                     "factor_entries_blr": int(F.getMumpsInfog(35))}
        w[name] = pr.w.x.petsc_vec.copy()
        if comm.rank == 0:
            print(name, out[name], flush=True)
    d = w[variant].copy()
    d.axpy(-1.0, w["exact"])
    out["solution_difference_relative"] = d.norm() / w["exact"].norm()
    return out


def factorisation_ab(n: int, kinds: list[str], t_end: float, rounds: int, comm) -> dict:
    """The cube's first ``t_end`` (steps of 0.1) by Newton with each of ``kinds``
    (NewtonOptions.factorisation), in turns, ``rounds`` times, in this process: iterations,
    CPU time of the stepping loop summed over ranks (less load-sensitive than the wall
    time) per Newton iteration, Newton's factor time per iteration (wall), the SYM = 2
    fallbacks and indefinite factors, and the final w's difference from the first kind's."""
    out: dict = {k: [] for k in kinds}
    first = None
    for rnd in range(rounds):
        for name in kinds:
            kind, _, direct = name.partition("@")
            pr = cube_problem(n, comm)
            pr.newton_options.factorisation = kind
            pr.newton_options.direct_solver = direct or "mumps"
            pr.build()
            c0, t0 = time.process_time(), time.perf_counter()
            summary = run_steps(pr, StepControl(t_end=t_end, dt=0.1, dt_max=0.1))
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            its = int(sum(st.iterations for st in summary.steps))
            factor = sum(st.newton.timings["factor"] for st in summary.steps)
            choice = pr._solver.linear.factor_choice
            w = pr.w.x.petsc_vec.copy()
            if first is None:
                first = w.copy()
            w.axpy(-1.0, first)
            r = {"iterations": its,
                 "cpu_per_iteration_s_all_ranks": float(comm.allreduce(cpu, op=MPI.SUM)) / its,
                 "wall_per_iteration_s": float(comm.allreduce(wall, op=MPI.MAX)) / its,
                 "factor_per_iteration_s": float(comm.allreduce(factor, op=MPI.MAX)) / its,
                 "used_last": choice.used, "fallbacks": int(choice.fallbacks),
                 "indefinite_factors": int(choice.indefinite),
                 "difference_from_first": w.norm() / first.norm(),
                 "load_average": machine.load_average()}
            out[name].append(r)
            if comm.rank == 0:
                print(f"round {rnd} {name}: {its} it., CPU/it "
                      f"{r['cpu_per_iteration_s_all_ranks']:.3f} s, wall/it "
                      f"{r['wall_per_iteration_s']:.3f} s, factor/it "
                      f"{r['factor_per_iteration_s']:.3f} s, fallbacks {r['fallbacks']}, "
                      f"indefinite {r['indefinite_factors']}, diff {r['difference_from_first']:.1e}"
                      f", load {r['load_average']}", flush=True)
            w.destroy()
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--case", default=None,
                   help="face-dfm or face-hill (the face's S); default the cube of --n")
    p.add_argument("--t-end", type=float, default=0.05,
                   help="face: the protrusion before the tangent is taken; --ab: the cube's "
                   "pseudo-time (0.3: 3 of its 10 steps)")
    p.add_argument("--variant", action="append", default=[])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--orderings", default="auto,metis,amd,pord,scotch,qamd,amf")
    p.add_argument("--matrix", choices=("condensed", "full"), default="condensed")
    p.add_argument("--json", default=None)
    p.add_argument("--ab", default=None, metavar="KIND,KIND",
                   help="e.g. ldlt,auto: the cube's first --t-end by Newton with these "
                   "NewtonOptions.factorisation values in turns (--repeats rounds)")
    p.add_argument("--dgemm", action="store_true",
                   help="also time OpenBLAS's dgemm (one thread) for the hardware's rate")
    p.add_argument("--newton", default=None, metavar="ICNTL/CNTL",
                   help="e.g. 35=2,cntl7=1e-8: the cube's step by Newton with these MUMPS "
                   "controls against the exact factor (instead of the factor variants)")
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    if args.ab:
        res = {"case": f"cube-{args.n}", "ranks": comm.size, "t_end": args.t_end,
               "load_average_start": machine.load_average(),
               "runs": factorisation_ab(args.n, args.ab.split(","), args.t_end, args.repeats,
                                        comm)}
        res |= {"machine": machine.describe(), "load_average_end": machine.load_average()}
        if comm.rank == 0 and args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(res, indent=1))
        return
    if args.newton:
        res = newton_check(args.n, args.newton, comm)
        res |= {"case": f"cube-{args.n}", "ranks": comm.size, "machine": machine.describe(),
                "load_average_end": machine.load_average()}
        if comm.rank == 0:
            print(json.dumps({k: v for k, v in res.items() if k != "machine"}))
            if args.json:
                Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                Path(args.json).write_text(json.dumps(res, indent=1))
        return
    if args.case:
        sys.path.insert(0, str(Path(__file__).parent))
        from newton_pieces import build

        pr = build(args.case, args.t_end, comm)
    else:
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
    if args.variant:
        variants = [(v, *parse_variant(v)) for v in args.variant]
    else:
        variants = [(f"{k}/{o}", k, {7: ORDERINGS[o]}, {}) for k in ("lu", "cholesky")
                    for o in args.orderings.split(",")]
    res: dict = {}
    ref = None
    load_start = machine.load_average()
    for rep in range(args.repeats):
        for name, kind, icntl, cntl in variants:
            try:
                if kind in PARDISO_KINDS:
                    r, sol = time_pardiso(M, rhs, kind, icntl, comm)
                else:
                    r, sol = time_variant(M, rhs, kind, None, comm, name, icntl, cntl)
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
                      f"{r['numeric_s']:.3f} s (cpu {r['numeric_cpu_s']:.3f}), solve "
                      f"{r['solve_s']:.4f} s (cpu {r['solve_cpu_s']:.4f}), factor "
                      f"{r['factor_mb_all_ranks']} MB, entries {r['factor_entries']} "
                      f"(BLR {r['factor_entries_blr']}), ordering {r['ordering_used']}, "
                      f"diff {r['difference_from_first']:.1e}, res {r['residual']:.1e}, "
                      f"{r['flops_factorisation'] / 1e9:.2f} GFlop: "
                      f"{r['gflops_per_cpu_s']:.1f} GFlop/s CPU, "
                      f"load {machine.load_average()}", flush=True)
    best = {k: {key: (min(x[key] for x in v) if key.endswith("_s") else v[-1][key])
                for key in v[-1]} for k, v in res.items() if "error" not in v[-1]}
    gemm = dgemm_rate() if args.dgemm and comm.rank == 0 else None
    if gemm is not None:
        print("dgemm GFlop/s (one thread):", {k: round(v, 1) for k, v in gemm.items()})
    out = {"case": args.case or f"cube-{args.n}", "n": args.n, "ranks": comm.size,
           "dgemm_gflops_one_thread": gemm,
           "load_average_start": load_start, "matrix": args.matrix,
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
