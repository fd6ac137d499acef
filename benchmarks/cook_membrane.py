"""Cook's membrane locking benchmark: tip displacement under refinement for each element.

Run: .venv/bin/python benchmarks/cook_membrane.py [--max-n 32]
Prints one row per (element, formulation, n) with the tip displacement, its ratio to the
finest mixed-hexahedron result, dofs, Newton iterations and wall time.
"""

from __future__ import annotations

import argparse
import time

from lambdamuscle.experiments.cook_membrane import run_cook


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=32)
    args = ap.parse_args()
    ns = [n for n in (2, 4, 8, 16, 32, 64) if n <= args.max_n]
    cases = [("hexahedron", "mixed", ns), ("hexahedron", "displacement", ns),
             ("tetra10", "mixed", [n for n in ns if n <= max(ns) // 2]),
             ("tetra", "mixed", ns)]
    rows = []
    for cell_type, form, sizes in cases:
        for n in sizes:
            t0 = time.perf_counter()
            r = run_cook(n, cell_type=cell_type, formulation=form)
            rows.append((cell_type, form, n, r.tip_uy, r.dofs, r.newton_iterations,
                         time.perf_counter() - t0))
            print(f"  {cell_type:10s} {form:12s} n={n:3d}  tip uy = {r.tip_uy * 1e3:8.4f} mm"
                  f"  dofs {r.dofs:7d}  Newton {r.newton_iterations:3d}", flush=True)
    ref = max(r[3] for r in rows if r[0] == "hexahedron" and r[1] == "mixed")
    print("\nelement     formulation    n   tip_uy_mm  ratio_to_finest_Q1P0  dofs  newton  wall_s")
    for ct, form, n, u, dofs, it, wall in rows:
        print(f"{ct:11s} {form:13s} {n:3d}  {u * 1e3:9.4f}  {u / ref:20.4f}  {dofs:6d}  {it:6d}"
              f"  {wall:6.2f}")


if __name__ == "__main__":
    main()
