"""Newton's linear system: the whole tangent K against the reduced S (solvers/linear.py).

On the same tangent, in one process, three ways of solving K dw = R with MUMPS:
- ``full``: K itself (``NewtonOptions.linear_system = "full"``);
- ``free``: the Dirichlet dofs dropped;
- ``condensed``: the Dirichlet dofs dropped and the cell-wise p, J condensed out (the default).
Per way: the factor's entries (MUMPS INFOG(29)), a numeric refactorisation after the values
changed (forming S included, and that part on its own) and a back-substitution (mean of 10);
the ways take turns, REPEATS rounds, and the best of each is printed.

Run: .venv/bin/python benchmarks/linear_system.py [CASE ...]   (default: 10 20 face)
CASE is a cube size N (the cube of benchmarks/cube.py after two steps) or ``face`` (the Badin
face, Hill, after two 5 ms steps; needs ../shared/data/badin-face).
"""

from __future__ import annotations

import math
import sys
import time

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.solvers.linear import FullSolve, ReducedSolve
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS
from lambdamuscle.solvers.stepping import StepControl, run_steps

REPEATS = 5


def _problem(case: str):
    if case == "face":
        from lambdamuscle.bench.cases import badin_dir
        from lambdamuscle.experiments.protrusion import ProtrusionSettings, protrusion_simulation
        from lambdamuscle.models.face_setup import badin_setup

        s = ProtrusionSettings(model="hill", t_end=0.01, dt=0.005, show_progress=False)
        sim, control = protrusion_simulation(badin_setup(badin_dir()), s, MPI.COMM_WORLD)
        pr = sim.problem
    else:
        from lambdamuscle.bench.cube import cube_problem

        pr = cube_problem(int(case), MPI.COMM_WORLD)
        control = StepControl(t_end=0.2, dt=0.1, dt_max=0.1)
    pr.build()
    run_steps(pr, control)
    return pr


def measure(case: str) -> dict:
    pr = _problem(case)
    sol = pr._solver
    sol.assemble_residual()
    sol.assemble_tangent()
    opts = PETSc.Options()
    ways = {}
    for name in ("full", "free", "condensed"):
        prefix = f"lm_linear_bench_{case}_{name}_"
        for k, v in DEFAULT_PETSC_OPTIONS.items():
            opts[prefix + k] = v
        if name == "full":
            ways[name] = FullSolve(sol.A, prefix)
        else:
            pairs = sol._condensable_pairs() if name == "condensed" else None
            ways[name] = ReducedSolve(sol.A, sol._n_owned, pairs, sol._bc_dofs, prefix)
    x = sol.dw.duplicate()
    best = {name: {"refactorisation_s": math.inf, "forming_S_s": math.inf, "solve_s": math.inf}
            for name in ways}
    for lin in ways.values():  # the first factorisation includes the symbolic one
        lin.factorise()
    for _ in range(REPEATS):  # the ways in turn, so that a slow spell of the machine hits all
        for name, lin in ways.items():
            sol.A.scale(2.0)
            sol.A.scale(0.5)  # new values, same pattern
            t0 = time.perf_counter()
            lin.factorise()
            t1 = time.perf_counter()
            for _ in range(10):
                lin.solve(sol.b, x)
            t2 = time.perf_counter()
            b = best[name]
            b["refactorisation_s"] = min(b["refactorisation_s"], t1 - t0)
            b["forming_S_s"] = min(b["forming_S_s"], getattr(lin, "last_reduction_s", 0.0))
            b["solve_s"] = min(b["solve_s"], (t2 - t1) / 10)
    out = {}
    for name, lin in ways.items():
        out[name] = best[name] | {
            "unknowns": (lin.S if name != "full" else sol.A).getSize()[0],
            "factor_entries": lin.ksp.getPC().getFactorMatrix().getMumpsInfog(29)}
        lin.destroy()
    return out


def main(cases: list[str]) -> None:
    for case in cases:
        res = measure(case)
        full = res["full"]
        for name, r in res.items():
            print(f"{case:>4s} {name:8s} unknowns {r['unknowns']:7d}  factor entries "
                  f"{r['factor_entries'] / 1e6:6.2f} M  refactorisation "
                  f"{r['refactorisation_s']:7.3f} s (S formed in {r['forming_S_s']:.3f} s)  "
                  f"solve {1e3 * r['solve_s']:7.2f} ms  | vs full: refactorisation "
                  f"{r['refactorisation_s'] / full['refactorisation_s']:.2f}, solve "
                  f"{r['solve_s'] / full['solve_s']:.2f}", flush=True)


if __name__ == "__main__":
    if MPI.COMM_WORLD.size > 1:
        sys.exit("benchmarks/linear_system.py runs on one rank (MUMPS' INFOG is per rank)")
    main(sys.argv[1:] or ["10", "20", "face"])
