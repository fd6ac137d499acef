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

import numpy as np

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
        #: inside "factor": forming the condensed S (ReducedSolve.last_reduction_s summed
        #: over its factorisations), s; and how many factorisations there were
        self.factor_detail = {"forming_S": 0.0, "factorisations": 0}
        self.newton_iterations_all = 0
        self.solves = 0
        self.failed_solves = 0
        self.residual_assemblies = 0
        self.tangent_assemblies = 0
        self.build_s = 0.0
        self.wall_s = 0.0
        #: this process's CPU time (user + system) in the stepping loop, s
        self.cpu_s = 0.0
        #: resident memory (MiB) before and after the problem's build (forms compiled and
        #: loaded, spaces, the solver's matrices created)
        self.rss_before_build_mib = 0.0
        self.rss_after_build_mib = 0.0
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
        lin = solver.linear
        if hasattr(lin, "last_reduction_s"):
            orig_factorise = lin.factorise

            def factorise():
                lin.last_reduction_s = 0.0
                try:
                    return orig_factorise()
                finally:
                    self.factor_detail["forming_S"] += lin.last_reduction_s
                    self.factor_detail["factorisations"] += 1

            lin.factorise = factorise
        solver.assemble_residual = self._counted(solver.assemble_residual,
                                                 "residual_assemblies")
        solver.assemble_tangent = self._counted(solver.assemble_tangent, "tangent_assemblies")

    # ------------------------------------------------------------------ running
    def run(self, pr, control, on_step: Callable | None = None, **kwargs) -> StepSummary:
        """``run_steps`` with the timers: builds the problem first (timed apart), times
        ``on_step`` as output. Same signature as run_steps, so it can stand in for it."""
        self.rss_before_build_mib = current_rss_mib()
        t0 = time.perf_counter()
        pr.build()
        self.build_s += time.perf_counter() - t0
        self.rss_after_build_mib = current_rss_mib()
        self.instrument(pr)
        timed_step = self._timed(on_step, "output") if on_step is not None else None
        comm = pr.mesh.comm
        comm.Barrier()
        t0 = time.perf_counter()
        c0 = time.process_time()
        summary = run_steps(pr, control, on_step=timed_step, **kwargs)
        self.cpu_s += time.process_time() - c0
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


def current_rss_mib() -> float:
    """This process's resident set now (MiB; /proc/self/statm, else the peak)."""
    try:
        import os
        from pathlib import Path

        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _matrix_mib(M: PETSc.Mat | None) -> float:
    """Bytes of an assembled AIJ matrix on this rank (values + column indices + row
    offsets, from its allocated nonzeros), in MiB; 0 for None."""
    if M is None:
        return 0.0
    info = M.getInfo(PETSc.Mat.InfoType.LOCAL)
    idx = np.dtype(PETSc.IntType).itemsize
    rows = M.getLocalSize()[0]
    # a matrix on user arrays (K on the CSR's) reports nothing allocated: count what it uses
    nz = max(info["nz_allocated"], info["nz_used"])
    return (nz * (8 + idx) + (rows + 1) * idx) / 2**20


def memory_report(pr) -> dict:
    """Where the memory of a built problem's Newton solver goes (MiB): the kept matrices
    (the tangent K, DOLFINx's CSR copy it is assembled in unless K lives in the CSR's arrays
    (one rank: ``K_in_csr_arrays``), the condensed S and the blocks
    K_rc, K_cr, K_cc, D^-1 and the triple product T kept to form it), summed over ranks; the
    MUMPS factorisation (INFOG(16/17): estimated after the analysis, INFOG(18/19): allocated
    by the factorisation, the most consuming rank / all ranks, MB = 10^6 bytes; INFOG(29):
    factor entries; LU or LDL^T). Collective."""
    solver = pr._solver
    comm = pr.mesh.comm
    lin = solver.linear
    mats = {"K": solver.A}
    for name in ("S", "Krc", "Kcr", "Kcc", "Dinv", "T"):
        mats[name] = getattr(lin, name, None)
    local = {k: _matrix_mib(m) for k, m in mats.items() if m is not None}
    csr = solver._tangent.csr
    shared = bool(getattr(solver._tangent, "shared", False))
    if not shared:  # else K lives in the CSR's arrays (fem/matrix_assembly.py)
        local["K_csr"] = (np.asarray(csr.data).nbytes + np.asarray(csr.indices).nbytes
                          + np.asarray(csr.indptr).nbytes) / 2**20
    matrices = {k: float(comm.allreduce(v, op=MPI.SUM)) for k, v in local.items()}
    out: dict = {"matrices_mib": matrices, "matrices_total_mib": sum(matrices.values()),
                 "K_in_csr_arrays": shared,
                 #: S formed in the tangent's cell loop (fem.matrix_assembly.CondensedS)
                 "S_formed_in_assembly": bool(getattr(lin, "_direct", False))}
    choice = getattr(lin, "factor_choice", None)
    if getattr(choice, "report", None) is not None:  # PARDISO (solvers/pardiso.py)
        out["pardiso"] = choice.report()
    pc = None if "pardiso" in out else lin.ksp.getPC()
    if pc is not None and pc.getType() in ("lu", "cholesky") \
            and pc.getFactorSolverType() == "mumps":
        try:
            F = pc.getFactorMatrix()
            used = getattr(getattr(lin, "factor_choice", None), "used", "")
            out["mumps"] = {"factorisation": FACTOR_LABELS.get(used) or (
                                "LDL^T" if pc.getType() == "cholesky" else "LU"),
                            "estimated_mb_max_rank": int(F.getMumpsInfog(16)),
                            "estimated_mb_all_ranks": int(F.getMumpsInfog(17)),
                            "factor_mb_max_rank": int(F.getMumpsInfog(18)),
                            "factor_mb_all_ranks": int(F.getMumpsInfog(19)),
                            "factor_entries": int(F.getMumpsInfog(29)),
                            "ordering": int(F.getMumpsInfog(7))}
        except PETSc.Error:
            pass
    if choice is not None:  # (a run asking for PARDISO on several ranks has MUMPS's)
        out["direct_solver_used"] = "pardiso" if "pardiso" in out else "mumps"
    if choice is not None and choice.asymmetry is not None:
        out["asymmetry"] = float(choice.asymmetry)
    if choice is not None:  # over the whole run (FactorChoice's counters)
        out["factorisations_indefinite"] = int(choice.indefinite)
        out["factorisations_fallback_to_ldlt"] = int(choice.fallbacks)
    return out


#: FactorChoice.used -> the name the bench reports: "Cholesky" is MUMPS's SYM = 1 (LDL^T
#: without pivoting), "LDL^T" its SYM = 2 (with pivoting)
FACTOR_LABELS = {"lu": "LU", "ldlt": "LDL^T", "cholesky": "Cholesky"}


def _max(comm, x: float) -> float:
    return float(comm.allreduce(float(x), op=MPI.MAX))


def _fresh_ksp_times(M: PETSc.Mat, rhs: PETSc.Vec, petsc_options: dict, repeats: int,
                     comm, tag: str, kind: str = "lu") -> dict:
    """On copies of M: a fresh KSP's setUp (symbolic + numeric factorisation for a direct
    solver) + one solve, best of ``repeats``; and the numeric-only refactorisation.
    ``kind``: the factorisation Newton used (FactorChoice.used: "lu", "ldlt", "cholesky")."""
    opts = PETSc.Options()
    factor, solve, numeric, cpu = [], [], [], []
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
        if kind in ("ldlt", "cholesky"):  # as Newton's (solvers/linear.py FactorChoice)
            A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
            A.setOption(PETSc.Mat.Option.SPD, kind == "cholesky")
            ksp.getPC().setType("cholesky")
            ksp.getPC().setFactorSolverType("mumps")
        comm.Barrier()
        t0 = time.perf_counter()
        c0 = time.process_time()
        ksp.setUp()
        ksp.getPC().setUp()
        t1 = time.perf_counter()
        ksp.solve(b, x)
        t2 = time.perf_counter()
        cpu.append(float(comm.allreduce(time.process_time() - c0, op=MPI.SUM)))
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
            "factor_and_solve_cpu_s_all_ranks": min(cpu),
            "all_factor_s": factor, "all_solve_s": solve}


def _fresh_pardiso_times(M: PETSc.Mat, rhs: PETSc.Vec, repeats: int, kind: str) -> dict:
    """As _fresh_ksp_times for a run whose factorisations were PARDISO's: on M's values, a
    fresh PardisoFactor (``factorisation`` = ``kind``, the one Newton used last: its
    analysis + numeric factorisation) + one solve, best of ``repeats``, and a numeric-only
    refactorisation (one rank)."""
    from lambdamuscle.solvers.pardiso import PardisoFactor

    factor, solve, numeric, cpu = [], [], [], []
    report = {}
    for _ in range(max(int(repeats), 1)):
        A = M.duplicate(copy=True)
        x = rhs.duplicate()
        f = PardisoFactor(A.getComm(), factorisation=kind)
        t0 = time.perf_counter()
        c0 = time.process_time()
        f.factorise(A)
        t1 = time.perf_counter()
        reason = f.solve(rhs, x)
        t2 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        factor.append(t1 - t0)
        solve.append(t2 - t1)
        A.scale(2.0)
        A.scale(0.5)
        t0 = time.perf_counter()
        f.factorise(A)
        numeric.append(time.perf_counter() - t0)
        report = f.report()
        f.destroy()
        for obj in (A, x):
            obj.destroy()
        if reason < 0:
            raise RuntimeError(f"reference PARDISO solve failed (reason {reason})")
    best = min(range(len(factor)), key=lambda j: factor[j] + solve[j])
    return {"repeats": len(factor), "unknowns": M.getSize()[0], "factor_s": factor[best],
            "solve_s": solve[best], "factor_numeric_only_s": min(numeric),
            "factor_and_solve_cpu_s_all_ranks": min(cpu),
            "all_factor_s": factor, "all_solve_s": solve, "direct_solver": "pardiso",
            "pardiso": report}


def factor_solve_reference(pr, repeats: int = 3) -> dict:
    """Assemble the tangent at the final state once more and time a fresh KSP with the
    Newton solver's PETSc options on a copy of the matrix that Newton factorises (the
    reduced S of ``linear_system = "free" | "condensed"``, else K): setUp + one solve, best of
    ``repeats``, and the numeric-only refactorisation (what the Newton loop pays after its
    first iteration); where Newton's factorisations were PARDISO's
    (``direct_solver = "pardiso"``), a fresh PARDISO factor instead. With a reduced system,
    ``full_tangent`` holds the same figures for the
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
    choice = getattr(lin, "factor_choice", None)
    if getattr(lin, "iterative", False):  # a Krylov solve: its own set-up and one solve
        return lin.reference_times(solver.b, solver.dw) | {"tangent_assembly_s": tangent_s}
    pardiso = getattr(choice, "report", None) is not None
    if not isinstance(lin, ReducedSolve):
        lin.factorise()
        kind = choice.used if choice is not None else "lu"
        out = _fresh_pardiso_times(solver.A, solver.b, repeats, kind) if pardiso else \
            _fresh_ksp_times(solver.A, solver.b, options, repeats, comm, "ref", kind)
        return out | {"matrix": "full", "tangent_assembly_s": tangent_s,
                      "factorisation": FACTOR_LABELS.get(kind, kind)}
    lin.factorise()  # forms S at the final state (and factorises it, as Newton would)
    kind = choice.used if choice is not None else "lu"
    reduction_s = _max(comm, lin.last_reduction_s)
    rhs = lin.S.createVecLeft()
    scatter = PETSc.Scatter().create(solver.b, lin.is_r, rhs, None)
    scatter.scatter(solver.b, rhs, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
    out = _fresh_pardiso_times(lin.S, rhs, repeats, kind) if pardiso else \
        _fresh_ksp_times(lin.S, rhs, options, repeats, comm, "ref", kind)
    # (K itself is not SPD: its p, J blocks make it a saddle point; LDL^T there)
    full_kind = "ldlt" if kind == "cholesky" else kind
    full = _fresh_pardiso_times(solver.A, solver.b, 1, full_kind) if pardiso else \
        _fresh_ksp_times(solver.A, solver.b, options, 1, comm, "ref_full", full_kind)
    for obj in (scatter, rhs):
        obj.destroy()
    return out | {"matrix": solver.options.linear_system, "tangent_assembly_s": tangent_s,
                  "reduction_s": reduction_s, "factorisation": FACTOR_LABELS.get(kind, kind),
                  "full_tangent": full}
