"""Timers around a built :class:`~lambdamuscle.fem.solid.SolidProblem` during a stepped run,
and the reference factorisation + solve of the final tangent.

Nothing of the problem is changed: the problem's and its Newton solver's methods are wrapped
per instance (``solve``, ``set_time``, ``commit_step``, ``save_state``, ``restore_state``,
the solver's ``assemble_residual``/``assemble_tangent`` for counts) and every hook of the
problem's time and commit hook lists is wrapped by a timer. The Newton solver's own
``timings`` (residual, tangent, factor, solve; reset per solve) are summed over every solve,
failed attempts (cut-backs) included, since that time was spent.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.solvers.stepping import StepSummary, run_steps

#: the split of a run's wall time; "other" is the rest (stepper, norms, vector updates)
SPLIT_KEYS = ("residual", "tangent", "factor", "solve", "state", "output", "other")
NEWTON_KEYS = ("residual", "tangent", "factor", "solve")


class RunTimer:
    """Instruments one problem for one run (see the module docstring)."""

    def __init__(self) -> None:
        self.totals = dict.fromkeys(SPLIT_KEYS, 0.0)
        self.state_detail = dict.fromkeys(
            ("set_time", "commit_step", "save_restore", "time_hooks", "commit_hooks"), 0.0)
        self.newton_iterations_all = 0
        self.solves = 0
        self.failed_solves = 0
        self.residual_assemblies = 0
        self.tangent_assemblies = 0
        self.build_s = 0.0
        self.wall_s = 0.0
        self.problem = None
        self.summary: StepSummary | None = None

    # ------------------------------------------------------------------ wrapping
    def _timed(self, f: Callable, key: str, detail: str | None = None) -> Callable:
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                if key:
                    self.totals[key] += dt
                if detail:
                    self.state_detail[detail] += dt
        return wrapper

    def _counted(self, f: Callable, attr: str) -> Callable:
        def wrapper(*args, **kwargs):
            setattr(self, attr, getattr(self, attr) + 1)
            return f(*args, **kwargs)
        return wrapper

    def instrument(self, pr) -> None:
        """Wrap a built problem (idempotent per problem)."""
        if self.problem is pr:
            return
        self.problem = pr
        solver = pr._solver
        orig_solve = pr.solve

        def solve():
            res = orig_solve()
            for k in NEWTON_KEYS:
                self.totals[k] += float(res.timings.get(k, 0.0))
            self.newton_iterations_all += int(res.iterations)
            self.solves += 1
            self.failed_solves += 0 if res.converged else 1
            return res

        pr.solve = solve
        # the state: boundary values + time hooks, commit hooks, checkpoints for cut-back
        pr.set_time = self._timed(pr.set_time, "state", "set_time")
        pr.commit_step = self._timed(pr.commit_step, "state", "commit_step")
        pr.save_state = self._timed(pr.save_state, "state", "save_restore")
        pr.restore_state = self._timed(pr.restore_state, "state", "save_restore")
        # sub-split of the hooks (already inside set_time / commit_step above)
        pr._time_hooks[:] = [self._timed(h, "", "time_hooks") for h in pr._time_hooks]
        pr._commit_hooks[:] = [self._timed(h, "", "commit_hooks") for h in pr._commit_hooks]
        solver.assemble_residual = self._counted(solver.assemble_residual,
                                                 "residual_assemblies")
        solver.assemble_tangent = self._counted(solver.assemble_tangent, "tangent_assemblies")

    # ------------------------------------------------------------------ running
    def run(self, pr, control, on_step: Callable | None = None, **kwargs) -> StepSummary:
        """``run_steps`` with the timers: builds the problem first (timed apart), times
        ``on_step`` as output. Same signature as run_steps, so it can stand in for it."""
        t0 = time.perf_counter()
        pr.build()
        self.build_s += time.perf_counter() - t0
        self.instrument(pr)
        timed_step = self._timed(on_step, "output") if on_step is not None else None
        comm = pr.mesh.comm
        comm.Barrier()
        t0 = time.perf_counter()
        summary = run_steps(pr, control, on_step=timed_step, **kwargs)
        comm.Barrier()
        self.wall_s += time.perf_counter() - t0
        self.summary = summary
        return summary

    def split(self) -> dict[str, float]:
        """Totals of the split (s); ``other`` = wall - the rest (>= 0 up to timer noise)."""
        out = dict(self.totals)
        known = sum(v for k, v in out.items() if k != "other")
        out["other"] = max(self.wall_s - known, 0.0)
        return out


def _max(comm, x: float) -> float:
    return float(comm.allreduce(float(x), op=MPI.MAX))


def _fresh_ksp_times(M: PETSc.Mat, rhs: PETSc.Vec, petsc_options: dict, repeats: int,
                     comm, tag: str) -> dict:
    """On copies of M: a fresh KSP's setUp (symbolic + numeric factorisation for a direct
    solver) + one solve, best of ``repeats``; and the numeric-only refactorisation."""
    opts = PETSc.Options()
    factor, solve, numeric = [], [], []
    for i in range(max(int(repeats), 1)):
        A = M.duplicate(copy=True)
        b = rhs.copy()
        x = b.duplicate()
        ksp = PETSc.KSP().create(comm)
        prefix = f"lm_bench_{tag}_{i}_"
        ksp.setOptionsPrefix(prefix)
        for key, value in petsc_options.items():
            opts[prefix + key] = value
        ksp.setFromOptions()
        ksp.setOperators(A)
        comm.Barrier()
        t0 = time.perf_counter()
        ksp.setUp()
        ksp.getPC().setUp()
        t1 = time.perf_counter()
        ksp.solve(b, x)
        t2 = time.perf_counter()
        factor.append(_max(comm, t1 - t0))
        solve.append(_max(comm, t2 - t1))
        # same nonzero pattern, new values: numeric factorisation only
        A.scale(2.0)
        A.scale(0.5)
        comm.Barrier()
        t0 = time.perf_counter()
        ksp.setUp()
        ksp.getPC().setUp()
        numeric.append(_max(comm, time.perf_counter() - t0))
        if ksp.getConvergedReason() < 0:
            raise RuntimeError(f"reference solve failed (PETSc reason "
                               f"{ksp.getConvergedReason()})")
        for key in petsc_options:
            opts.delValue(prefix + key)
        for obj in (ksp, A, b, x):
            obj.destroy()
    best = min(range(len(factor)), key=lambda j: factor[j] + solve[j])
    return {"repeats": len(factor), "unknowns": M.getSize()[0], "factor_s": factor[best],
            "solve_s": solve[best], "factor_numeric_only_s": min(numeric),
            "all_factor_s": factor, "all_solve_s": solve}


def factor_solve_reference(pr, repeats: int = 3) -> dict:
    """Assemble the tangent at the final state once more and time a fresh KSP with the
    Newton solver's PETSc options on a copy of the matrix that Newton factorises (the
    reduced S of ``linear_system = "free" | "condensed"``, else K): setUp + one solve, best of
    ``repeats``, and the numeric-only refactorisation (what the Newton loop pays after its
    first iteration). With a reduced system, ``full_tangent`` holds the same figures for the
    whole K (1 repeat), and ``reduction_s`` the time to form S from K. Times are the maximum
    over ranks."""
    from lambdamuscle.solvers.linear import ReducedSolve

    solver = pr._solver
    comm = pr.mesh.comm
    solver.assemble_residual()
    comm.Barrier()
    t0 = time.perf_counter()
    solver.assemble_tangent()
    tangent_s = _max(comm, time.perf_counter() - t0)
    options = solver.options.petsc_options
    lin = solver.linear
    if getattr(lin, "iterative", False):  # a Krylov solve: its own set-up and one solve
        return lin.reference_times(solver.b, solver.dw) | {"tangent_assembly_s": tangent_s}
    if not isinstance(lin, ReducedSolve):
        out = _fresh_ksp_times(solver.A, solver.b, options, repeats, comm, "ref")
        return out | {"matrix": "full", "tangent_assembly_s": tangent_s}
    lin.factorise()  # forms S at the final state (and factorises it, as Newton would)
    reduction_s = _max(comm, lin.last_reduction_s)
    rhs = lin.S.createVecLeft()
    scatter = PETSc.Scatter().create(solver.b, lin.is_r, rhs, None)
    scatter.scatter(solver.b, rhs, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
    out = _fresh_ksp_times(lin.S, rhs, options, repeats, comm, "ref")
    full = _fresh_ksp_times(solver.A, solver.b, options, 1, comm, "ref_full")
    for obj in (scatter, rhs):
        obj.destroy()
    return out | {"matrix": solver.options.linear_system, "tangent_assembly_s": tangent_s,
                  "reduction_s": reduction_s,
                  "full_tangent": full}
