"""The muscle cube benchmark of the benchmarks issue (same problem as
../shared/reference/febio-cube.md): unit cube (1 mm) of N^3 hexahedra, Blemker muscle
material (g1 = g2 = 500 Pa, p1 = 0.05, p2 = 6.6, lofl = 1, lam_max = 1.4, smax = 3e5 Pa,
activation 0, kappa = 1e7 Pa), fibres along x, x = 0 held in x, node (0,0,0) held in y and z,
node (0,1,0) held in z, x = 1 pulled to stretch 1.5 in 10 equal quasi-static steps.

Run: .venv/bin/python benchmarks/cube.py [N ...]   (default 10 20)
Prints, per N: equations, steps, Newton iterations, wall time, the split per Newton iteration
(residual assembly, tangent assembly, factorisation + solve), the P11 at stretch 1.5 against
the closed form, and the ratio to FEBio's figures measured on this kind of machine.
The forms are compiled in a warm-up run (N = 2) first; that time is reported apart.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from lambdamuscle import analytic
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.stepping import StepControl, run_steps

L = 1e-3
PARAMS = dict(g1=500.0, g2=500.0, p1=0.05, p2=6.6, lofl=1.0, lam_max=1.4, smax=3e5,
              activation=0.0, kappa=1e7)
FEBIO = {10: (5.7, 67), 20: (183.0, 65)}  # Pardiso wall s, Newton iterations


def run(n: int) -> dict:
    md = box_mesh(L, L, L, n, n, n)
    fm = create_fe_mesh(md)
    tol = 1e-9 * L

    def at(y):
        return lambda x: (np.abs(x[0]) < tol) & (np.abs(x[1] - y) < tol) & (np.abs(x[2]) < tol)

    bcs = [Dirichlet("xmin", 0), Dirichlet(at(0.0), 1), Dirichlet(at(0.0), 2),
           Dirichlet(at(L), 2), Dirichlet("xmax", 0, lambda t: 0.5 * L * t)]
    pr = SolidProblem(fm, [MaterialRegion("all", Blemker(**PARAMS))], fibres=(1.0, 0.0, 0.0),
                      dirichlet=bcs)
    t0 = time.perf_counter()
    pr.build()
    build = time.perf_counter() - t0
    timings = {"residual": 0.0, "tangent": 0.0, "factor": 0.0, "solve": 0.0}

    def on_step(rec):
        for k in timings:
            timings[k] += pr._solver.timings[k]

    t0 = time.perf_counter()
    summary = run_steps(pr, StepControl(t_end=1.0, dt=0.1, dt_max=0.1), on_step=on_step)
    wall = time.perf_counter() - t0
    P11 = pr.average_first_piola()[0, 0]
    ref = analytic.uniaxial("blemker", PARAMS, 1.5).P11
    its = summary.newton_iterations
    return {"n": n, "equations": pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs,
            "steps": len(summary.steps), "cuts": summary.failed_attempts,
            "newton_iterations": its, "wall_s": wall, "setup_s": build,
            "per_iteration_s": {k: v / max(its, 1) for k, v in timings.items()},
            "P11": float(P11), "P11_closed_form": float(ref)}


def main() -> None:
    sizes = [int(a) for a in sys.argv[1:]] or [10, 20]
    t0 = time.perf_counter()
    run(2)
    print(f"warm-up (form compilation, N = 2): {time.perf_counter() - t0:.2f} s")
    for n in sizes:
        r = run(n)
        per = r["per_iteration_s"]
        line = (f"N = {n:3d}: {r['equations']:7d} unknowns, {r['steps']} steps "
                f"({r['cuts']} cut), {r['newton_iterations']} Newton it., wall {r['wall_s']:.2f} s"
                f" (+ set-up {r['setup_s']:.2f} s); per iteration: residual {per['residual']:.4f}"
                f" s, tangent {per['tangent']:.4f} s, factorisation {per['factor']:.4f} s,"
                f" solve {per['solve']:.4f} s; "
                f"P11 = {r['P11']:.6g} Pa (closed form {r['P11_closed_form']:.6g})")
        if n in FEBIO:
            fw, fi = FEBIO[n]
            line += (f"; FEBio 4.11 (Pardiso): {fw} s, {fi} it. -> wall ratio "
                     f"{r['wall_s'] / fw:.3f}")
        print(line, flush=True)


if __name__ == "__main__":
    main()
