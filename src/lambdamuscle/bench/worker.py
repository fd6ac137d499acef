"""One benchmark case in this process (serial or under mpiexec):

    python -m lambdamuscle.bench.worker CASE --out RESULT.json [--warmup] [--t-end T]
                                        [--repeats K] [--profile OUT.prof]

Builds and runs the case with the timers of :mod:`lambdamuscle.bench.instrument`, then
assembles the final tangent once more and times a fresh factorisation + solve of it (the
denominator of ``overhead_ratio``). Timings are the maximum over ranks, memory the maximum
and the sum over ranks, CPU time the sum. Rank 0 writes the JSON (``status`` "ok", or
"skipped"/"failed" with a ``message``). ``--warmup`` runs the small variant that compiles
the same forms (the result only says how long it took). ``--profile`` writes a cProfile of
the run on rank 0.
"""

from __future__ import annotations

import time

_T_START = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

from lambdamuscle._dolfinx import MPI, PETSc  # noqa: E402
from lambdamuscle.bench import machine  # noqa: E402
from lambdamuscle.bench.cases import execute, get_case  # noqa: E402
from lambdamuscle.bench.instrument import (  # noqa: E402
    SPLIT_KEYS,
    RunTimer,
    factor_solve_reference,
    memory_report,
)

_IMPORT_S = time.perf_counter() - _T_START


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def run_case(name: str, warmup: bool = False, t_end: float | None = None, repeats: int = 3,
             profile: str | None = None, comm=MPI.COMM_WORLD) -> dict:
    case = get_case(name)
    load0 = machine.load_average()
    cpu0 = _cpu_s()
    t0 = time.perf_counter()
    timer = RunTimer()
    prof = None
    if profile and comm.rank == 0:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    outcome = execute(case, timer, comm, warmup=warmup, t_end=t_end)
    if prof is not None:
        prof.disable()
        prof.dump_stats(profile)
    run_end = time.perf_counter()
    pr = outcome.problem
    mx = lambda x: float(comm.allreduce(float(x), op=MPI.MAX))  # noqa: E731
    total = lambda x: float(comm.allreduce(float(x), op=MPI.SUM))  # noqa: E731
    res = {
        "case": name, "warmup": bool(warmup), "ranks": comm.size, "status": "ok",
        "elements": int(pr.mesh.topology.index_map(pr.mesh.topology.dim).size_global),
        "dofs": int(pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs),
        "answers": outcome.answers, "info": outcome.info,
    }
    summary = timer.summary
    its_all = int(comm.allreduce(timer.newton_iterations_all, op=MPI.MAX))
    split = {k: mx(v) for k, v in timer.split().items()}
    wall = mx(timer.wall_s)
    res.update({
        "steps": len(summary.steps), "failed_attempts": summary.failed_attempts,
        "newton_iterations": summary.newton_iterations,
        "newton_iterations_all": its_all,
        "residual_assemblies": timer.residual_assemblies,
        "tangent_assemblies": timer.tangent_assemblies,
        "wall_s": wall,
        "setup_s": {"import_s": mx(_IMPORT_S), "construct_s": mx(outcome.construct_s),
                    "build_s": mx(timer.build_s)},
        "split_total_s": split,
        "per_iteration_s": {k: split[k] / max(its_all, 1) for k in SPLIT_KEYS},
        #: "factor" split in two: forming S (the condensed matrix) and the rest (the
        #: factorisation itself with its symmetry check), per Newton iteration
        "per_iteration_factor_detail_s": {
            "forming_S": mx(timer.factor_detail["forming_S"]) / max(its_all, 1),
            "factorisation": (split["factor"] - mx(timer.factor_detail["forming_S"]))
            / max(its_all, 1)},
        "factorisations": int(mx(timer.factor_detail["factorisations"])),
        "state_detail_s": {k: mx(v) for k, v in timer.state_detail.items()},
        "iteration_s": wall / max(its_all, 1),
        #: CPU time per Newton iteration, summed over ranks (the stepping loop only)
        "iteration_cpu_s_all_ranks": total(timer.cpu_s) / max(its_all, 1),
        "iterations_per_step": [s.iterations for s in summary.steps],
        "newton_options": {"rtol": pr.newton_options.rtol, "atol": pr.newton_options.atol,
                           "max_iterations": pr.newton_options.max_iterations,
                           "tangent": pr.newton_options.tangent,
                           "lag_ratio": pr.newton_options.lag_ratio,
                           "max_secant_updates": pr.newton_options.max_secant_updates,
                           "linear_system": pr.newton_options.linear_system,
                           "symmetric": pr.newton_options.symmetric,
                           "factorisation": pr.newton_options.factorisation,
                           "direct_solver": pr.newton_options.direct_solver,
                           "convergence": pr.newton_options.convergence,
                           "linearised_step": pr.newton_options.linearised_step,
                           "petsc_options": dict(pr.newton_options.petsc_options)},
    })
    # memory of the run itself, before the reference factorisations below add theirs
    rss_run = comm.gather(_peak_rss_mib(), root=0)
    memory = memory_report(pr)
    rss_build = comm.gather((timer.rss_before_build_mib, timer.rss_after_build_mib), root=0)
    if comm.rank == 0:
        memory |= {"peak_rss_mib_run": max(rss_run), "peak_rss_mib_run_all_ranks": sum(rss_run),
                   "rss_mib_before_build": max(r[0] for r in rss_build),
                   "rss_mib_after_build": max(r[1] for r in rss_build),
                   "rss_mib_before_build_all_ranks": sum(r[0] for r in rss_build),
                   "rss_mib_after_build_all_ranks": sum(r[1] for r in rss_build)}
        memory["peak_rss_mib_run_per_dof_kib"] = memory["peak_rss_mib_run_all_ranks"] \
            * 1024.0 / max(res["dofs"], 1)
    res["memory"] = memory
    if not warmup:
        ref = factor_solve_reference(pr, repeats)
        res["reference"] = ref
        res["overhead_ratio"] = res["iteration_s"] / (ref["factor_s"] + ref["solve_s"])
        # the same ratio in CPU time (summed over ranks): far less sensitive to other
        # processes on the machine than the wall-time ratio (MPI waits count as CPU time)
        if "factor_and_solve_cpu_s_all_ranks" in ref:  # the iterative reference has none
            res["overhead_ratio_cpu"] = res["iteration_cpu_s_all_ranks"] / \
                ref["factor_and_solve_cpu_s_all_ranks"]
        res["overhead_ratio_numeric_factor"] = res["iteration_s"] / (
            ref["factor_numeric_only_s"] + ref["solve_s"])
        if "full_tangent" in ref:  # against the whole K, as a plain direct solve would take it
            full = ref["full_tangent"]
            res["overhead_ratio_full_tangent"] = res["iteration_s"] / (
                full["factor_s"] + full["solve_s"])
    end = time.perf_counter()
    rss = comm.gather(_peak_rss_mib(), root=0)
    cpu = total(_cpu_s() - cpu0)
    res.update({
        "cpu_s": cpu, "cpu_s_per_wall_s_per_rank": cpu / max(end - t0, 1e-9) / comm.size,
        "case_process_s": mx(end - _T_START), "run_and_answers_s": mx(run_end - t0),
        "peak_rss_mib": max(rss) if comm.rank == 0 else None,
        "peak_rss_mib_all_ranks": sum(rss) if comm.rank == 0 else None,
        "load_average_start": load0, "load_average_end": machine.load_average(),
        "petsc_version": ".".join(str(v) for v in PETSc.Sys.getVersion()),
        "mpi_library": MPI.Get_library_version().strip().splitlines()[0],
        "thread_environment": {k: os.environ.get(k) for k in machine.THREAD_VARIABLES},
    })
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lambdamuscle.bench.worker")
    p.add_argument("case")
    p.add_argument("--out", required=True)
    p.add_argument("--warmup", action="store_true")
    p.add_argument("--t-end", type=float, default=None)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--profile", default=None)
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    try:
        res = run_case(args.case, args.warmup, args.t_end, args.repeats, args.profile, comm)
        rc = 0
    except FileNotFoundError as exc:
        res = {"case": args.case, "ranks": comm.size, "status": "skipped", "message": str(exc)}
        rc = 0
    except Exception as exc:  # report the failure in the JSON, for the parent
        res = {"case": args.case, "ranks": comm.size, "status": "failed",
               "message": f"{type(exc).__name__}: {exc}",
               "traceback": traceback.format_exc()[-4000:]}
        rc = 1
    if comm.rank == 0:
        out = Path(args.out)
        tmp = out.with_suffix(out.suffix + ".tmp")
        tmp.write_text(json.dumps(res, indent=1))
        tmp.replace(out)
    sys.stdout.flush()
    return rc


if __name__ == "__main__":
    sys.exit(main())
