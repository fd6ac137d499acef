"""Pseudo-transient continuation: equilibrium past a limit point of the load path.

Where the load-controlled path of a quasi-static problem folds (the smallest eigenvalue of the
condensed tangent goes to zero, :mod:`lambdamuscle.solvers.stability`), there is no
equilibrium near the last one beyond the fold: Newton's residual stalls at a positive minimum
and step cuts do not help. The body snaps to another equilibrium; a slow dynamic run follows
the snap with its inertia and damping. Pseudo-transient continuation (Kelley & Keyes 1998,
SIAM J Numer Anal 35:508; Coffey, Kelley & Keyes 2003, SIAM J Sci Comput 25:636) follows the
same kind of damped path in a pseudo-time: each iteration is one linearised implicit Euler
step of  D dw/dtau = -R(w),

    (K(w_k) + mu_k D) dw = R(w_k),    w_{k+1} = w_k - dw,

with D = |diag K(w_0)| on the free displacement dofs (zero on p, J and Dirichlet dofs; a
Levenberg-Marquardt scaling, so mu has no units) and mu_k = 1 / dtau_k adapted as below, clipped to
[mu_min, mu_max]. Far from equilibrium mu is large and K + mu D positive definite (a damped descent,
through the snap); near the new equilibrium mu -> 0 and the iteration becomes Newton's, with
its quadratic convergence. Below ``mu_off`` the shift is dropped altogether.

An iterate is accepted when the potential energy falls or |R| falls. The energy change of the
step is estimated on the free displacement rows by the trapezoidal rule,
dPi ~ -(R_u(w_k) + R_u(w_{k+1})) . dw_u / 2 (R = dPi/dw; the p, J rows of the mixed form are
constraints, not gradients, and are left out). Where |R| falls, mu is divided by at least 4
(SER: mu_{k+1} = mu_k |R(w_{k+1})| / |R(w_k)|); where only the energy falls (the snap: |R|
rises on the way from the old equilibrium to the new one) mu is halved, so the pseudo-time
steps lengthen through the snap.

The shift only changes the path, not the answer: the test is the unshifted residual,
|R_free(w)| <= max(rtol |R_free(w_0)|, atol) with the Dirichlet rows held, the same test as
:class:`~lambdamuscle.solvers.newton.NewtonSolver`. An iterate with a non-finite residual
(an inverted element) or a residual more than ``reject_factor`` times the last one is taken
back and retried with mu ten times larger (a trust region that shrinks).

:class:`ContinuedProblem` wraps a problem for :func:`~lambdamuscle.solvers.stepping.run_steps`:
each step tries plain Newton first; when Newton fails on a step no larger than
``fallback_below`` times the first step size, the step is redone from the last converged
state with pseudo-transient continuation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.solvers.collective import any_rank
from lambdamuscle.solvers.newton import NewtonResult

__all__ = ["ContinuedProblem", "PseudoTransientOptions", "pseudo_transient_solve"]


@dataclass
class PseudoTransientOptions:
    #: the first shift, relative to |diag K|
    mu0: float = 1e-2
    mu_min: float = 1e-12
    mu_max: float = 1e8
    #: below this the shift is dropped (plain Newton steps)
    mu_off: float = 1e-6
    max_iterations: int = 300
    #: a residual growing by more than this factor in one iteration is rejected
    reject_factor: float = 10.0
    rtol: float | None = None  # None: the Newton solver's
    atol: float | None = None

    def __post_init__(self) -> None:
        for name in ("mu0", "mu_min", "mu_max", "reject_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"PseudoTransientOptions.{name} = {v} must be finite and > 0")
        if not self.mu_min <= self.mu0 <= self.mu_max:
            raise ValueError(f"PseudoTransientOptions.mu0 = {self.mu0} must lie in [mu_min, "
                             f"mu_max] = [{self.mu_min}, {self.mu_max}]")
        if int(self.max_iterations) < 1:
            raise ValueError(f"PseudoTransientOptions.max_iterations = {self.max_iterations}"
                             " must be >= 1")


def _shift_vector(solver) -> PETSc.Vec:
    """D = |diag K| on the free displacement dofs, 0 elsewhere (K assembled in solver.A)."""
    D = solver.A.createVecRight()
    solver.A.getDiagonal(D)
    d = np.abs(D.array)
    keep = np.zeros(len(d), dtype=bool)
    keep[solver._fields[0]] = True  # displacement dofs (the first field, or all)
    keep[solver._bc_dofs] = False
    d[~keep] = 0.0
    D.array[:] = d
    return D


def pseudo_transient_solve(solver, options: PseudoTransientOptions | None = None,
                           log=None) -> NewtonResult:
    """Drive the solver's R(w) to zero from its current w by pseudo-transient continuation
    (module docstring). Returns a :class:`NewtonResult` (``alphas`` holds mu per iteration);
    w is left at the last accepted iterate."""
    o = options or PseudoTransientOptions()
    no = solver.options
    rtol = no.rtol if o.rtol is None else o.rtol
    atol = no.atol if o.atol is None else o.atol
    x = solver.w.x.petsc_vec
    u_free = np.setdiff1d(solver._fields[0], solver._bc_dofs)
    timings = dict.fromkeys(solver.timings, 0.0)
    t_start = dict(solver.timings)
    norms, mus, updates, energies = [], [], [], []
    factorisations = 0
    fwd = PETSc.ScatterMode.FORWARD
    ins = PETSc.InsertMode.INSERT

    def done(converged, it, reason):
        solver.invalidate_tangent()  # the factorisation held K + mu D
        solver._have_factor = False
        for k in timings:
            timings[k] = solver.timings[k] - t_start[k]
        for v in (D, shift, last):
            if v is not None:
                v.destroy()
        return NewtonResult(converged, it, norms, mus, reason, timings, factorisations,
                            updates, energies)

    mu = o.mu0
    D = shift = last = None
    free, fixed = solver.assemble_residual()
    norms.append(free)
    if not (math.isfinite(free) and math.isfinite(fixed)):
        return done(False, 0, "pseudo-transient: residual is NaN at the start")
    target = max(rtol * free, atol)
    last = x.duplicate()
    it = 0
    while it < o.max_iterations:
        if solver._dirichlet_ok(fixed) and free <= target:
            return done(True, it, f"converged (pseudo-transient, mu = {mu:.2e})")
        it += 1
        solver.assemble_tangent()
        if D is None:
            D = _shift_vector(solver)
            shift = D.duplicate()
        if mu >= o.mu_off:
            D.copy(shift)
            shift.scale(mu)
            solver.A.setDiagonal(shift, addv=PETSc.InsertMode.ADD_VALUES)
        t0 = time.perf_counter()
        raised = False
        try:
            solver.linear.factorise()
        except PETSc.Error:
            raised = True
        solver.timings["factor"] += time.perf_counter() - t0
        if any_rank(solver.comm, raised):  # decided on all ranks alike
            mu = min(10.0 * max(mu, o.mu_off), o.mu_max)
            continue
        factorisations += 1
        if solver._linear_solve() < 0:
            mu = min(10.0 * max(mu, o.mu_off), o.mu_max)
            continue
        work = solver.dw.dot(solver.b)
        du = solver.dw.array_r[u_free].copy()
        work_u0 = float(np.dot(du, solver.b.array_r[u_free]))
        x.copy(last)
        x.axpy(-1.0, solver.dw)
        x.ghostUpdate(addv=ins, mode=fwd)
        new_free, new_fixed = solver.assemble_residual()
        merit0, merit = math.hypot(free, fixed), math.hypot(new_free, new_fixed)
        work_u1 = float(np.dot(du, solver.b.array_r[u_free]))
        if solver.comm.size > 1:
            work_u0, work_u1 = solver.comm.allreduce(np.array([work_u0, work_u1]))
        energy_change = -0.5 * (work_u0 + work_u1)
        if not math.isfinite(merit) or merit > o.reject_factor * merit0 or (
                merit >= merit0 and not energy_change < 0.0):
            last.copy(x)  # take it back, shrink the pseudo-time step
            x.ghostUpdate(addv=ins, mode=fwd)
            free, fixed = solver.assemble_residual()
            if mu >= o.mu_max:
                break
            mu = min(10.0 * max(mu, o.mu_off), o.mu_max)
            if log:
                log(f"  psi-tc {it}: rejected (|R| = {new_free:.3e}), mu -> {mu:.2e}")
            continue
        ratio = merit / merit0 if merit0 > 0.0 else 0.0
        mus.append(mu if mu >= o.mu_off else 0.0)
        updates.append(solver.displacement_update_norm())
        energies.append(abs(work))
        free, fixed = new_free, new_fixed
        norms.append(free)
        if log:
            log(f"  psi-tc {it}: |R| = {free:.3e}  mu = {mu:.2e}")
        mu = float(np.clip(mu * (min(ratio, 0.25) if ratio < 1.0 else 0.5), o.mu_min,
                           o.mu_max))
    if solver._dirichlet_ok(fixed) and free <= target:
        return done(True, it, "converged (pseudo-transient)")
    return done(False, it, f"pseudo-transient: no convergence in {it} iterations "
                f"(|R| = {free:.3e}, target {target:.3e})")


class ContinuedProblem:
    """A problem whose failed Newton steps fall back to pseudo-transient continuation (module
    docstring); otherwise it passes everything through to the wrapped problem."""

    def __init__(self, problem, first_dt: float, options: PseudoTransientOptions | None = None,
                 fallback_below: float = 0.125, log=None):
        self.problem = problem
        self.options = options or PseudoTransientOptions()
        self.fallback_dt = fallback_below * first_dt
        self.log = log
        self._t_committed = problem.time
        #: (time, NewtonResult) of every step solved by the fallback
        self.fallbacks: list[tuple[float, NewtonResult]] = []

    def __getattr__(self, name):
        return getattr(self.problem, name)

    def set_time(self, t: float) -> None:
        self.problem.set_time(t)

    def save_state(self):
        return self.problem.save_state()

    def restore_state(self, state) -> None:
        self.problem.restore_state(state)

    def commit_step(self) -> None:
        if hasattr(self.problem, "commit_step"):
            self.problem.commit_step()
        self._t_committed = self.problem.time

    def solve(self) -> NewtonResult:
        state = self.problem.save_state()
        first = self.problem.solve()
        dt = self.problem.time - self._t_committed
        if first.converged or dt > self.fallback_dt * (1.0 + 1e-9):
            return first
        self.problem.restore_state(state)
        res = pseudo_transient_solve(self.problem.solver, self.options, self.log)
        res.iterations += first.iterations
        res.residual_norms = list(first.residual_norms) + res.residual_norms
        if not res.converged:
            res.reason = f"{first.reason}; then {res.reason}"
        else:
            self.fallbacks.append((self.problem.time, res))
        return res
