"""Load / time stepping with automatic step cutting and growth.

From t to t + dt: set the boundary values and loads at t + dt and solve. A failed Newton
solve (no convergence, a non-finite residual, a failed factorisation or linear solve, any
PETSc error) restores the last converged state and retries with dt * ``cut``, down to ``dt_min``;
after ``easy_iterations`` or fewer iterations the next step grows by ``grow`` up to
``dt_max``. Steps never jump over a must-point (output times), which are hit exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.solvers.collective import all_ranks
from lambdamuscle.solvers.newton import NewtonResult


@dataclass
class StepControl:
    t_end: float = 1.0
    dt: float = 0.1
    dt_min: float | None = None
    dt_max: float | None = None
    grow: float = 1.5
    cut: float = 0.5
    easy_iterations: int = 4
    must_points: Sequence[float] = ()
    t_start: float = 0.0

    def __post_init__(self) -> None:
        if not self.t_end > self.t_start:
            raise ValueError(f"t_end = {self.t_end} must be > t_start = {self.t_start}")
        if not self.dt > 0.0:
            raise ValueError(f"dt = {self.dt} must be > 0")
        if self.dt_min is None:
            self.dt_min = 1e-6 * (self.t_end - self.t_start)
        if self.dt_max is None:
            self.dt_max = self.dt
        if not 0.0 < self.cut < 1.0:
            raise ValueError(f"cut = {self.cut} must lie in (0, 1)")
        if self.grow < 1.0:
            raise ValueError(f"grow = {self.grow} must be >= 1")


@dataclass
class StepRecord:
    step: int
    time: float
    dt: float
    iterations: int
    cuts: int
    wall: float
    residual_norms: list[float]
    #: the converged solve (its update and energy norms)
    newton: NewtonResult | None = None


@dataclass
class StepSummary:
    steps: list[StepRecord] = field(default_factory=list)
    failed_attempts: int = 0
    wall: float = 0.0

    @property
    def newton_iterations(self) -> int:
        return sum(s.iterations for s in self.steps)

    def slowest(self) -> StepRecord | None:
        return max(self.steps, key=lambda s: s.wall) if self.steps else None


class StepFailedError(RuntimeError):
    """A step could not be solved even at the minimum step size."""

    def __init__(self, t: float, dt: float, result: NewtonResult, details: str = ""):
        self.time = t
        self.dt = dt
        self.result = result
        history = ", ".join(f"{r:.2e}" for r in result.residual_norms)
        msg = (
            f"step from t = {t:.6g} failed at the minimum step size dt = {dt:.3g}: "
            f"{result.reason}. Residual history: [{history}]."
        )
        if details:
            msg += " " + details
        msg += (" What to try: smaller load increments or time steps (dt), a smaller dt_min, "
                "checking boundary conditions restrain rigid motion, or material parameters.")
        super().__init__(msg)


class Steppable:
    """What the stepper needs of a problem (SolidProblem satisfies it)."""

    def set_time(self, t: float) -> None: ...
    def solve(self) -> NewtonResult: ...
    def save_state(self): ...
    def restore_state(self, state) -> None: ...


def _comm(problem):
    """The communicator of ``problem``'s Newton solver (None before it is built: one rank)."""
    return getattr(getattr(problem, "solver", None), "comm", None)


def _rank_text(problem, t: float) -> str:
    """The tangent's rank deficiency at the restored (last converged) state, when the
    problem's solver can tell and it is not zero."""
    solver = getattr(problem, "solver", None)
    if solver is None or not hasattr(solver, "rank_deficiency"):
        return ""
    try:
        n = solver.rank_deficiency()
    except PETSc.Error:
        return ""
    if not n:
        return ""
    return (f"the tangent at the last converged state (t = {t:.6g}) has rank deficiency {n} "
            "(MUMPS null pivots): rigid-body modes or a mechanism are free")


def run_steps(problem, control: StepControl,
              on_step: Callable[[StepRecord], None] | None = None,
              on_failure_details: Callable[[], str] | None = None,
              progress: Callable[[float], None] | None = None) -> StepSummary:
    """Advance ``problem`` from control.t_start to control.t_end."""
    summary = StepSummary()
    wall0 = time.perf_counter()
    must = sorted(float(m) for m in control.must_points
                  if control.t_start < m < control.t_end) + [control.t_end]
    t = control.t_start
    dt = control.dt
    step = 0
    eps = 1e-12 * (control.t_end - control.t_start)
    while t < control.t_end - eps:
        nxt = next(m for m in must if m > t + eps)
        dt_try = min(dt, nxt - t)
        if nxt - (t + dt_try) < 0.01 * dt_try:  # avoid slivers before a must-point
            dt_try = nxt - t
        cuts = 0
        state = problem.save_state()
        while True:
            t0 = time.perf_counter()
            problem.set_time(t + dt_try)
            try:
                result = problem.solve()
            except PETSc.Error as exc:  # anything PETSc raises is a failed attempt too
                result = NewtonResult(False, 0, [], [], f"PETSc error {exc.ierr} in the "
                                      "solve", {})
            if not all_ranks(_comm(problem), result.converged) and result.converged:
                # another rank failed (an error raised there only): fail here too
                result = NewtonResult(False, result.iterations, result.residual_norms,
                                      result.alphas, "the solve failed on another rank",
                                      result.timings)
            if result.converged:
                break
            summary.failed_attempts += 1
            details = on_failure_details() if on_failure_details else ""
            problem.restore_state(state)
            problem.set_time(t)
            if dt_try * control.cut < control.dt_min * (1.0 - 1e-9):
                seen = _rank_text(problem, t)
                if seen:
                    result.reason += f"; {seen}"
                raise StepFailedError(t, dt_try, result, details)
            dt_try *= control.cut
            cuts += 1
        t = t + dt_try if abs(nxt - (t + dt_try)) > eps else nxt
        if hasattr(problem, "commit_step"):
            problem.commit_step()
        step += 1
        rec = StepRecord(step, t, dt_try, result.iterations, cuts, time.perf_counter() - t0,
                         list(result.residual_norms), result)
        summary.steps.append(rec)
        if on_step is not None:
            on_step(rec)
        if progress is not None:
            progress(t)
        if cuts:
            dt = dt_try  # carry on at the size that worked
        elif result.iterations <= control.easy_iterations:
            dt = dt * control.grow
        dt = float(np.clip(dt, control.dt_min, control.dt_max))
    summary.wall = time.perf_counter() - wall0
    return summary
