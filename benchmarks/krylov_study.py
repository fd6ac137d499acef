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

``newton`` mode: Newton on the cube (N, to ``--t-end``, 1 rank or more) with the iterative
path under several forcing terms (``ew:ETA_MAX,ETA_MIN``: Eisenstat-Walker choice 2 in those
bounds; ``fixed:ETA``; ``direct``: the MUMPS path), each step's Newton residual history, the
Krylov iterations and eta of every solve, CPU time; with ``--errors``, each Krylov update is
compared with the MUMPS solve of the same K dw = R (|K e| / |R|, |e_u| / |dw_u|, and |R| after
the exact update):

    .venv/bin/python benchmarks/krylov_study.py newton --n 10 --t-end 0.1 --errors \
        --forcing ew:1e-3,1e-6 ew:1e-6,1e-10 direct
    .venv/bin/python benchmarks/krylov_study.py newton --n 10 20 --t-end 0.2 \
        --forcing ew:1e-3,1e-6 ew:1e-4,1e-8 ew:1e-6,1e-10 fixed:1e-8 direct \
        --json benchmarks/results/krylov_newton.json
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


def _forcing(spec: str):
    """``ew:ETA_MAX,ETA_MIN`` or ``fixed:ETA`` as a ForcingTerm; None for ``direct``."""
    from lambdamuscle.solvers.krylov import ForcingTerm

    if spec == "direct":
        return None
    kind, _, value = spec.partition(":")
    if kind == "fixed":
        return ForcingTerm(fixed=float(value))
    if kind == "ew":
        eta_max, eta_min = (float(v) for v in value.split(","))
        return ForcingTerm(eta_max=eta_max, eta_min=eta_min)
    raise SystemExit(f"--forcing {spec!r}: allowed ew:ETA_MAX,ETA_MIN, fixed:ETA, direct")


def _exact_errors(s, log: list) -> None:
    """Wrap s._linear_solve: after each Krylov update, the MUMPS solve of the same system
    and the update's error against it, appended to ``log``."""
    import math

    from lambdamuscle._dolfinx import PETSc

    lu = PETSc.KSP().create(s.comm)
    lu.setType("preonly")
    lu.getPC().setType("lu")
    lu.getPC().setFactorSolverType("mumps")
    inner = s._linear_solve

    def solve() -> int:
        reason = inner()
        lu.setOperators(s.A)
        exact = s.dw.duplicate()
        lu.solve(s.b, exact)
        e = s.dw.copy()
        e.axpy(-1.0, exact)
        ke = e.duplicate()
        s.A.mult(e, ke)
        u = s._fields[0]
        eu = s.comm.allreduce(float(np.square(e.array_r[u]).sum()))
        du = s.comm.allreduce(float(np.square(exact.array_r[u]).sum()))
        x = s.w.x.petsc_vec
        x.axpy(-1.0, exact)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        after = s.assemble_residual()[0]
        x.axpy(1.0, exact)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        s.assemble_residual()
        log.append({"linear_relative_residual": ke.norm() / s.b.norm(),
                    "displacement_error": math.sqrt(eu / du) if du > 0 else 0.0,
                    "residual_after_exact_update": after})
        for v in (exact, e, ke):
            v.destroy()
        return reason

    s._linear_solve = solve


def newton_study(n: int, t_end: float, spec: str, errors: bool) -> dict:
    """Newton on cube-n to t_end with the forcing term ``spec`` (or the direct path)."""
    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.bench.cube import cube_answers, cube_control, cube_problem
    from lambdamuscle.solvers.stepping import run_steps

    comm = MPI.COMM_WORLD
    pr = cube_problem(n, linear_solver="direct" if spec == "direct" else "iterative")
    steps: list[list[float]] = []
    pr.newton_options.report = None
    pr.build()
    s = pr._solver
    forcing = _forcing(spec)
    if forcing is not None:
        s.linear.forcing = forcing
    err: list[dict] = []
    if errors and forcing is not None:
        _exact_errors(s, err)
    inner = s.solve

    def solve():  # every attempt, a cut one too
        res = inner()
        steps.append([float(v) for v in res.residual_norms] + ([] if res.converged else
                                                               ["failed"]))
        return res

    s.solve = solve
    cpu0 = time.process_time()
    summary = run_steps(pr, cube_control(t_end))
    cpu = comm.allreduce(time.process_time() - cpu0, op=MPI.SUM)
    lin = s.linear
    row = {"n": n, "t_end": t_end, "forcing": spec, "ranks": comm.size,
           "unknowns": s.A.getSize()[0], "newton_iterations": int(summary.newton_iterations),
           "newton_iterations_all": sum(len([v for v in h if v != "failed"]) - 1
                                        for h in steps),
           "steps": len(summary.steps), "failed_attempts": summary.failed_attempts,
           "residual_histories": steps, "cpu_s_all_ranks": cpu,
           "answers": cube_answers(pr)}
    if getattr(lin, "iterative", False):
        row |= {"krylov": lin.krylov_summary(), "krylov_per_solve": list(lin.iterations),
                "etas": list(lin.etas)}
    if err:
        row["errors"] = err
    if comm.rank == 0:
        kry = row.get("krylov", {}).get("krylov_iterations", 0)
        print(f"N={n} t_end={t_end:g} {spec:16s} newton={row['newton_iterations_all']:3d} "
              f"steps={row['steps']} cut={row['failed_attempts']} krylov={kry:5d} "
              f"cpu={cpu:.1f}s", flush=True)
        for h in steps:
            print("   |R|: " + " ".join(v if isinstance(v, str) else f"{v:.1e}" for v in h),
                  flush=True)
        for e in err:
            print(f"   |Ke|/|R| = {e['linear_relative_residual']:.1e}  |e_u|/|dw_u| = "
                  f"{e['displacement_error']:.1e}  |R| after the exact update "
                  f"{e['residual_after_exact_update']:.2e}", flush=True)
    return row


def main_newton(argv: list[str]) -> int:
    from lambdamuscle._dolfinx import MPI

    p = argparse.ArgumentParser(description="Newton on the cube under forcing terms")
    p.add_argument("--n", type=int, nargs="+", default=[10])
    p.add_argument("--t-end", type=float, default=0.2)
    p.add_argument("--forcing", nargs="+", default=["ew:1e-3,1e-6", "direct"])
    p.add_argument("--errors", action="store_true")
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    rows = [newton_study(n, a.t_end, f, a.errors) for n in a.n for f in a.forcing]
    if a.json and MPI.COMM_WORLD.rank == 0:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    import sys

    from lambdamuscle._dolfinx import MPI

    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "newton":
        return main_newton(argv[1:])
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
