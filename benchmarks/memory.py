"""Peak memory of the muscle cube against FEBio's (cube-20 314 MB, cube-30 1.17 GB peak RSS,
Pardiso, ../shared/reference/febio-cube.md), and where it goes, one fresh process per case:

    .venv/bin/python benchmarks/memory.py --n 20 30 --steps 1 --json out/memory.json

Each process builds the cube (lambdamuscle.bench.cube), runs ``--steps`` of its 10 equal
steps (the matrices and the factor are the same size at every step, so the peak is reached
in the first) and reports lambdamuscle.bench.instrument.memory_report: the kept matrices,
MUMPS's factor (INFOG(16..19, 29)), the resident memory before and after the build, and the
peak RSS (getrusage) against FEBio's. ``--symmetric off`` gives the LU figures;
``--direct-solver pardiso`` factorises with MKL PARDISO instead of MUMPS (its memory: MKL's
iparm[14..16], in the report's ``pardiso.memory_kb``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

FEBIO_PEAK_MB = {20: 314.0, 30: 1170.0}


def one(n: int, steps: int, symmetric: str, direct_solver: str = "mumps") -> dict:
    import time

    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.bench.cube import cube_problem
    from lambdamuscle.bench.instrument import current_rss_mib, memory_report
    from lambdamuscle.solvers.newton import NewtonOptions
    from lambdamuscle.solvers.stepping import StepControl, run_steps

    rss0 = current_rss_mib()
    pr = cube_problem(n, MPI.COMM_WORLD)
    pr.newton_options = NewtonOptions(symmetric=symmetric, direct_solver=direct_solver)
    pr.build()
    rss_build = current_rss_mib()
    t0 = time.perf_counter()
    run_steps(pr, StepControl(t_end=steps / 10, dt=0.1, dt_max=0.1))
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    rep = memory_report(pr)
    dofs = int(pr.W.dofmap.index_map.size_global)
    febio = FEBIO_PEAK_MB.get(n)
    peak_mb = peak * 2**20 / 1e6
    return {"n": n, "dofs": dofs, "steps": steps, "symmetric": symmetric,
            "direct_solver": direct_solver, "wall_s": wall,
            "rss_mib_at_start": rss0, "rss_mib_after_build": rss_build,
            "peak_rss_mib": peak, "peak_rss_mb": peak_mb,
            "febio_peak_mb": febio, "ratio_to_febio": peak_mb / febio if febio else None,
            "report": rep}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, nargs="+", default=[20, 30])
    p.add_argument("--steps", type=int, default=1)
    p.add_argument("--symmetric", choices=("auto", "off"), default="auto")
    p.add_argument("--direct-solver", choices=("mumps", "pardiso"), default="mumps")
    p.add_argument("--json", default=None)
    p.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one is not None:
        print(json.dumps(one(args.one, args.steps, args.symmetric, args.direct_solver)))
        return
    out = []
    for n in args.n:
        cmd = [sys.executable, __file__, "--one", str(n), "--steps", str(args.steps),
               "--symmetric", args.symmetric, "--direct-solver", args.direct_solver]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        r = json.loads(res.stdout.strip().splitlines()[-1])
        out.append(r)
        m = r["report"].get("mumps", {})
        if "pardiso" in r["report"]:
            pa = r["report"]["pardiso"]
            m = {"factorisation": f"PARDISO {pa['factorisation']}",
                 "factor_mb_all_ranks": round(pa["memory_kb"]["peak_kb"] * 1024 / 1e6),
                 "factor_entries": pa["factor_entries"]}
        print(f"cube-{n} ({r['dofs']} dofs, {args.symmetric}): peak RSS {r['peak_rss_mb']:.0f} MB"
              f" (FEBio {r['febio_peak_mb']}, ratio {r['ratio_to_febio'] or float('nan'):.2f}),"
              f" after build {r['rss_mib_after_build']:.0f} MiB, start "
              f"{r['rss_mib_at_start']:.0f} MiB; matrices {r['report']['matrices_total_mib']:.0f}"
              f" MiB; factor {m.get('factorisation')} {m.get('factor_mb_all_ranks')} MB "
              f"({m.get('factor_entries')} entries)", flush=True)
    if args.json:
        from lambdamuscle.bench import machine

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"machine": machine.describe(), "runs": out},
                                              indent=1))


if __name__ == "__main__":
    main()
