"""The pieces of one Newton iteration, timed one by one on a built problem: the residual
(its kernel alone, the Dirichlet check, the whole assembly), the tangent assembly, the
factorisation (forming the condensed S: the sub-matrix copies, D^-1, the triple product;
the symmetry check; the whole of it with MUMPS), the linear solve (and the KSP
back-substitution alone), per rank, in wall and CPU time. Where S is formed in the tangent's
cell loop (one rank, ``fem.matrix_assembly.CondensedS``), the copies are K_rc, K_cr, K_cc
alone and there is no triple product.

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/newton_pieces.py --case face-dfm
    .venv/bin/python benchmarks/newton_pieces.py --case cube-10 --json out/pieces.json

``--ab`` (a cube case): instead, the whole cube run in four variants, alternately in this
process (``--rounds`` of each, the best kept): ``split`` (opt-in,
``LAMBDAMUSCLE_SPLIT_TANGENT=1``: the compiled cell loop of ``fem.matrix_assembly`` with the
tangent's material part contracted in the loop, ``SplitKernels``, and the powers of J
through one cube root, ``fem.powers``; on one rank with S formed in the loop),
``cell_loop_powers`` (the defaults: the loop on the whole tangent's FFCx kernel, with the
powers), ``cell_loop`` (the powers as UFL writes them: ``LAMBDAMUSCLE_POWERS=0``) and
``dolfinx`` (also ``LAMBDAMUSCLE_CELL_LOOP=0``: DOLFINx's assembly, S from K's blocks): the
stepping loop's CPU time per Newton iteration (summed over ranks), the split of its wall
time, and the CPU overhead ratio against a fresh factorisation + solve of the final S
(``bench.instrument``), so that all see the same load:

    .venv/bin/python benchmarks/newton_pieces.py --case cube-10 --ab --json out/ab.json

``--pieces-ab`` (one rank; a cube, or a face case protruded to ``--t-end``): the problem
built three times in this process, ``split`` (the opt-in ``LAMBDAMUSCLE_SPLIT_TANGENT=1``),
``cell_loop_powers`` (the defaults: the whole tangent's kernel, with the powers rewritten)
and ``cell_loop`` (``LAMBDAMUSCLE_POWERS=0``: the powers as UFL writes them),
taken 3 steps (a cube), then the tangent and the residual assembly of each timed alternately
(``--rounds`` x 5 calls, the least CPU time kept: the figure least moved by other processes
on a loaded machine), with the matrices' difference:

    .venv/bin/python benchmarks/newton_pieces.py --case cube-10 --pieces-ab --rounds 8

``--build-ab`` (a cube case, one rank): ``SolidProblem.build``'s CPU time with the opt-in
split and without it, alternately (``--rounds`` of each after a warming round; the JIT cache
warm):

    .venv/bin/python benchmarks/newton_pieces.py --case cube-10 --build-ab --rounds 6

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


def ab_compare(case: str, rounds: int, comm) -> dict:
    """The cube run with and without the cell loop, alternately (module docstring)."""
    import os

    from lambdamuscle.bench.cube import cube_answers, cube_control, cube_problem
    from lambdamuscle.bench.instrument import factor_solve_reference

    n = int(case.split("-")[1])
    best: dict = {}
    keys = ("LAMBDAMUSCLE_CELL_LOOP", "LAMBDAMUSCLE_SPLIT_TANGENT", "LAMBDAMUSCLE_POWERS")
    variants = (("split", ("1", "1", "1")), ("cell_loop_powers", ("1", "0", "1")),
                ("cell_loop", ("1", "0", "0")), ("dolfinx", ("0", "0", "0")))
    for r in range(max(rounds, 1)):
        for name, env in variants:
            os.environ.update(dict(zip(keys, env, strict=True)))
            pr = cube_problem(n, comm)
            timer = RunTimer()
            timer.run(pr, cube_control())
            its = comm.allreduce(timer.newton_iterations_all, op=MPI.MAX)
            cpu = comm.allreduce(timer.cpu_s, op=MPI.SUM) / its
            ref = factor_solve_reference(pr, 3)
            split = {k: comm.allreduce(v, op=MPI.MAX) / its for k, v in timer.split().items()}
            lin = pr._solver.linear
            row = {"iteration_cpu_s_all_ranks": cpu, "newton_iterations": its,
                   "iteration_wall_s": comm.allreduce(timer.wall_s, op=MPI.MAX) / its,
                   "per_iteration_wall_s": split,
                   "forming_S_wall_s": comm.allreduce(timer.factor_detail["forming_S"],
                                                      op=MPI.MAX) / its,
                   "reference_factor_and_solve_cpu_s_all_ranks":
                       ref["factor_and_solve_cpu_s_all_ranks"],
                   "overhead_ratio_cpu": cpu / ref["factor_and_solve_cpu_s_all_ranks"],
                   "cell_loop": pr._solver._tangent.cell_loop is not None,
                   "split_tangent": getattr(pr._solver._tangent.cell_loop, "split",
                                            None) is not None,
                   "s_formed_in_assembly": bool(getattr(lin, "_direct", False)),
                   "answers": cube_answers(pr), "round": r}
            if comm.rank == 0:
                print(f"{name:10s} round {r}: {1e3 * cpu:7.2f} ms CPU per iteration, "
                      f"reference {1e3 * row['reference_factor_and_solve_cpu_s_all_ranks']:.2f}"
                      f" ms, ratio {row['overhead_ratio_cpu']:.3f}, "
                      f"{its} iterations", flush=True)
            if name not in best or cpu < best[name]["iteration_cpu_s_all_ranks"]:
                best[name] = row
    for k in keys:
        os.environ.pop(k, None)
    for other in ("cell_loop_powers", "cell_loop", "dolfinx"):
        a, b = best["split"]["answers"], best[other]["answers"]
        best[f"answers_max_relative_difference_split_{other}"] = max(
            abs(a[k] - b[k]) / max(abs(a[k]), abs(b[k]), 1e-300) for k in a)
    return best


#: pieces_ab's variants: (name, (LAMBDAMUSCLE_SPLIT_TANGENT, LAMBDAMUSCLE_POWERS))
PIECES_VARIANTS = (("split", ("1", "1")), ("cell_loop_powers", ("0", "1")),
                   ("cell_loop", ("0", "0")))


def pieces_ab(case: str, rounds: int, t_end: float = 0.1) -> dict:
    """Tangent and residual assembly, split against cell_loop (module docstring)."""
    import os

    import numpy as np

    from lambdamuscle.bench.cube import cube_control, cube_problem

    keys = ("LAMBDAMUSCLE_SPLIT_TANGENT", "LAMBDAMUSCLE_POWERS")
    problems = {}
    for name, env in PIECES_VARIANTS:
        os.environ.update(dict(zip(keys, env, strict=True)))
        if case.startswith("cube-"):
            pr = cube_problem(int(case.split("-")[1]), MPI.COMM_SELF)
            RunTimer().run(pr, cube_control(0.3))
        else:  # a face case, protruded to t_end
            pr = build(case, t_end, MPI.COMM_SELF)
        problems[name] = pr
    for k in keys:
        os.environ.pop(k, None)

    def least(f, n=5):
        best = float("inf")
        for _ in range(n):
            c0 = time.process_time()
            f()
            best = min(best, time.process_time() - c0)
        return best * 1e3

    out = {name: {"tangent_cpu_ms": [], "residual_cpu_ms": []} for name in problems}
    for _ in range(max(rounds, 1)):
        for name, pr in problems.items():
            ns = pr._solver
            out[name]["tangent_cpu_ms"].append(least(ns.assemble_tangent))
            out[name]["residual_cpu_ms"].append(least(ns.assemble_residual))
    for name, pr in problems.items():
        row = out[name]
        row["tangent_cpu_ms_least"] = min(row["tangent_cpu_ms"])
        row["residual_cpu_ms_least"] = min(row["residual_cpu_ms"])
        loop = pr._solver._tangent.cell_loop
        row["cell_loop"] = loop is not None
        row["split_tangent"] = getattr(loop, "split", None) is not None
        print(f"{name:10s} tangent {row['tangent_cpu_ms_least']:.2f} ms CPU, residual "
              f"{row['residual_cpu_ms_least']:.2f} ms CPU (least of {5 * rounds})", flush=True)
    a = problems["split"]._solver._tangent.csr.data
    b = problems["cell_loop"]._solver._tangent.csr.data
    out["tangent_max_relative_difference"] = float(np.abs(a - b).max() / np.abs(b).max())
    return out


def build_ab(case: str, rounds: int) -> dict:
    """CPU time of ``SolidProblem.build`` of a cube, with the split (opt-in) and without
    (the default), alternately in this process after a first round that warms it (forms in
    the JIT cache); least and median of ``rounds``."""
    import os

    from lambdamuscle.bench.cube import cube_problem

    times: dict[str, list[float]] = {"split": [], "default": []}
    for r in range(max(rounds, 1) + 1):
        for name, env in (("split", "1"), ("default", "0")):
            os.environ["LAMBDAMUSCLE_SPLIT_TANGENT"] = env
            pr = cube_problem(int(case.split("-")[1]), MPI.COMM_SELF)
            c0 = time.process_time()
            pr.build()
            if r:
                times[name].append(time.process_time() - c0)
    os.environ.pop("LAMBDAMUSCLE_SPLIT_TANGENT", None)
    out = {}
    for name, t in times.items():
        t = sorted(t)
        out[name] = {"build_cpu_s_least": t[0], "build_cpu_s_median": t[len(t) // 2],
                     "build_cpu_s": t}
    out["split_extra_cpu_s_least"] = out["split"]["build_cpu_s_least"] - \
        out["default"]["build_cpu_s_least"]
    print(f"build CPU s, least / median of {len(t)}: split "
          f"{out['split']['build_cpu_s_least']:.3f} / {out['split']['build_cpu_s_median']:.3f},"
          f" default {out['default']['build_cpu_s_least']:.3f} / "
          f"{out['default']['build_cpu_s_median']:.3f}", flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--case", default="face-dfm",
                   help="face-dfm, face-hill or cube-N (N cells a side)")
    p.add_argument("--t-end", type=float, default=0.1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--json", default=None)
    p.add_argument("--ab", action="store_true",
                   help="cube: the run with and without the cell loop, alternately")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--pieces-ab", action="store_true",
                   help="one rank: tangent and residual of the variants, alternately")
    p.add_argument("--build-ab", action="store_true",
                   help="cube, one rank: the build's CPU time with and without the split")
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    if args.build_ab:
        out = {"case": args.case, "load_average_start": machine.load_average(),
               **build_ab(args.case, args.rounds), "load_average_end": machine.load_average()}
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))
        return
    if args.pieces_ab:
        out = {"case": args.case, "load_average_start": machine.load_average(),
               **pieces_ab(args.case, args.rounds, args.t_end),
               "load_average_end": machine.load_average()}
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))
        return
    if args.ab:
        load0 = machine.load_average()
        out = {"case": args.case, "ranks": comm.size, "load_average_start": load0,
               "rounds": args.rounds, **ab_compare(args.case, args.rounds, comm),
               "load_average_end": machine.load_average()}
        if comm.rank == 0 and args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))
        return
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
    formed = bool(getattr(lin, "_s_formed", False))  # S formed in the tangent's cell loop
    out["s_formed_in_assembly"] = formed
    out["cell_loop"] = ns._tangent.cell_loop is not None
    if isinstance(lin, ReducedSolve):
        timeit("S: sub-matrix copies" + (" (K_rc, K_cr, K_cc)" if formed else ""),
               lin._take_blocks, m)
        if lin.condensed:
            timeit("S: D^-1 of the cell blocks", lin._invert_cell_blocks, m)
            if not formed:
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
