"""Krylov iterations of the iterative path on ONE tangent of the muscle cube (load-independent):
how they grow with the resolution N, for variants of the fieldsplit preconditioner.

The cube (``lambdamuscle.bench.cube``) is set to its exact homogeneous equilibrium at
pseudo-time t (``cube_uniaxial_state``: stretch 1 + 0.5 t; R = 0 to round-off), its tangent
K assembled there, and K x = b solved by GMRES(100) (right-preconditioned, unpreconditioned
residual) to |K x - b| <= 1e-6 |b| from x = 0, with b random (seed 1, N(0, 1)) on the free
displacement rows and 0 on the p, J and Dirichlet rows. Each variant is a set of PETSc
options on top of ``solvers.krylov.FIELDSPLIT_DEFAULTS``; ``uonly`` is GMRES + the same GAMG
on the displacement block A_uu alone (the piece the fieldsplit inverts approximately).

    .venv/bin/python benchmarks/krylov_study.py --n 6 12 --t 0.1 0.5 --variants default sm2
    .venv/bin/python benchmarks/krylov_study.py --n 10 --kappa 1e5 1e7 1e9
    .venv/bin/python benchmarks/krylov_study.py --n 10 20 --t 0.1 0.9 \
        --json benchmarks/results/krylov_study.json

Prints one line per (N, t, variant): iterations, PETSc's reason, the true relative residual.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

VARIANTS = {
    "default": {},
    # GAMG's smoother on the displacement block: Chebyshev / Jacobi steps per level
    "sm2": {"fieldsplit_u_mg_levels_ksp_max_it": 2},
    "sm3": {"fieldsplit_u_mg_levels_ksp_max_it": 3},
    "sm6": {"fieldsplit_u_mg_levels_ksp_max_it": 6},
    "sm3-sor": {"fieldsplit_u_mg_levels_ksp_max_it": 3, "fieldsplit_u_mg_levels_pc_type": "sor"},
    "threshold-0.05": {"fieldsplit_u_pc_gamg_threshold": 0.05},
    # the Schur factorisation and the Schur complement's preconditioner
    "full": {"pc_fieldsplit_schur_fact_type": "full"},
    "lower": {"pc_fieldsplit_schur_fact_type": "lower"},
    "schur-gamg": {"fieldsplit_c_pc_type": "gamg"},
    "uonly": None,
}


def tangent(n: int, t: float, kappa: float | None = None, dt: float = 0.1):
    """(problem, Newton solver) with K at the exact state of t and b = R at t + dt;
    ``kappa``: the bulk modulus (Pa; the cube's 1e7 by default)."""
    from lambdamuscle.bench.cube import PARAMS, cube_problem, cube_uniaxial_state

    params = None if kappa is None else dict(PARAMS, kappa=float(kappa))
    pr = cube_problem(n, linear_solver="iterative", params=params)
    pr.build()
    pr.set_time(t)
    cube_uniaxial_state(pr, t)
    s = pr._solver
    s.assemble_residual()
    s.assemble_tangent()
    return pr, s


def random_rhs(pr, s, seed: int = 1):
    """N(0, 1) on the free displacement rows of this rank (seed + rank), 0 elsewhere."""
    from lambdamuscle.solvers.linear import cellwise_pairs

    b = s.b.duplicate()
    rank = pr.mesh.comm.rank
    b.array[:] = np.random.default_rng(seed + rank).standard_normal(len(b.array))
    b.array[s._bc_dofs] = 0.0
    b.array[cellwise_pairs(pr.W).ravel()] = 0.0
    return b


def solve_fieldsplit(pr, s, b, options: dict, prefix: str) -> dict:
    from lambdamuscle.solvers import krylov
    from lambdamuscle.solvers.linear import cellwise_pairs

    lin = krylov.FieldSplitSolve(s.A, pr.W, cellwise_pairs(pr.W), s._bc_dofs, prefix,
                                 options, forcing=krylov.ForcingTerm(fixed=1e-6))
    lin.ksp.setTolerances(max_it=400)
    x = b.duplicate()
    t0 = time.process_time()
    lin.factorise()
    reason = lin.solve(b, x)
    cpu = time.process_time() - t0
    y = b.duplicate()
    s.A.mult(x, y)
    y.axpy(-1.0, b)
    out = {"iterations": lin.iterations[-1], "reason": int(reason),
           "relative_residual": y.norm() / b.norm(), "cpu_s": cpu}
    lin.destroy()
    return out


def solve_uonly(pr, s, b, prefix: str) -> dict:
    """GMRES + GAMG (the fieldsplit's u-block options) on A_uu alone."""
    from lambdamuscle._dolfinx import PETSc
    from lambdamuscle.solvers import krylov

    u_dofs, X = krylov.displacement_dofs(pr.W)
    comm = s.A.getComm()
    is_u = PETSc.IS().createGeneral((u_dofs + s.A.getOwnershipRange()[0]).astype(
        PETSc.IntType), comm=comm)
    is_u.setBlockSize(X.shape[1])
    Auu = s.A.createSubMatrix(is_u, is_u)
    modes = krylov.rigid_body_modes(X, Auu.createVecRight())
    Auu.setNearNullSpace(PETSc.NullSpace().create(vectors=modes, comm=comm))
    opts = PETSc.Options()
    for key, value in krylov.FIELDSPLIT_DEFAULTS.items():
        if key.startswith("fieldsplit_u_") and key != "fieldsplit_u_ksp_type":
            opts[prefix + key[len("fieldsplit_u_"):]] = value
    for key in ("ksp_type", "ksp_pc_side", "ksp_norm_type", "ksp_gmres_restart"):
        opts[prefix + key] = krylov.FIELDSPLIT_DEFAULTS[key]
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(Auu)
    ksp.setFromOptions()
    ksp.setTolerances(rtol=1e-6, atol=0.0, max_it=400)
    bu = b.getSubVector(is_u)
    rhs = bu.copy()
    b.restoreSubVector(is_u, bu)
    x = rhs.duplicate()
    t0 = time.process_time()
    ksp.solve(rhs, x)
    return {"iterations": ksp.getIterationNumber(), "reason": int(ksp.getConvergedReason()),
            "relative_residual": ksp.getResidualNorm() / rhs.norm(),
            "cpu_s": time.process_time() - t0}


def study(n: int, t: float, kappa: float, variants: list[str], first: int) -> list[dict]:
    """One tangent (N = n, state of t, bulk modulus kappa), each variant solved once."""
    from lambdamuscle._dolfinx import MPI

    comm = MPI.COMM_WORLD
    pr, s = tangent(n, t, kappa)
    b = random_rhs(pr, s)
    rows = []
    for v in variants:
        prefix = f"kstudy_{v.replace('-', '_').replace('.', '')}_{n}_{first + len(rows)}_"
        got = solve_uonly(pr, s, b, prefix) if VARIANTS[v] is None else \
            solve_fieldsplit(pr, s, b, VARIANTS[v], prefix)
        rows.append({"n": n, "t": t, "kappa": kappa, "variant": v,
                     "unknowns": s.A.getSize()[0], "ranks": comm.size, **got})
        if comm.rank == 0:
            print(f"N={n:3d} t={t:.2f} kappa={kappa:.0e} {v:15s} "
                  f"its={got['iterations']:4d} reason={got['reason']:3d} "
                  f"rel={got['relative_residual']:.1e} cpu={got['cpu_s']:.2f}s", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    from lambdamuscle._dolfinx import MPI

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[6, 12])
    p.add_argument("--t", type=float, nargs="+", default=[0.1])
    p.add_argument("--variants", nargs="+", default=["default"], choices=sorted(VARIANTS))
    p.add_argument("--kappa", type=float, nargs="+", default=[1e7],
                   help="bulk moduli (Pa; g1 = g2 = 500 Pa)")
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    rows = []
    for kappa in a.kappa:
        for n in a.n:
            for t in a.t:
                rows += study(n, t, kappa, a.variants, len(rows))
    if a.json and comm.rank == 0:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
