"""Forward solves of the inverse: the quasi-static equilibrium for given commands, started
from the last equilibrium (a few Newton iterations when the commands move a little). Where
Newton fails for the whole change, the commands go there in steps (halved on failure,
doubled after a success: continuation), so a large move of the optimiser still ends at an
equilibrium or with a clear failure."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle.inverse.controls import CommandMap

__all__ = ["EquilibriumSolver", "ForwardStats"]


@dataclass
class ForwardStats:
    """Cost counters: forward solves (equilibria asked for), Newton solves and iterations,
    tangent factorisations (Newton's and the sensitivities'), wall time in forward solves."""

    forward_solves: int = 0
    newton_solves: int = 0
    newton_iterations: int = 0
    newton_factorisations: int = 0
    failed_solves: int = 0
    wall_s: float = 0.0
    history: list = field(default_factory=list)


class EquilibriumSolver:
    """Equilibria of ``problem`` at the commands ``commands.set_commands(m)``."""

    def __init__(self, problem, commands: CommandMap, max_halvings: int = 8):
        self.problem = problem
        self.commands = commands
        self.max_halvings = int(max_halvings)
        self.stats = ForwardStats()
        self.m = commands.commands()  # commands of the current (converged) state
        self.state = problem.save_state()

    def _newton(self) -> bool:
        try:
            res = self.problem.solve()
        except Exception:  # a PETSc/MUMPS error counts as a failed Newton solve
            self.stats.newton_solves += 1
            return False
        self.stats.newton_solves += 1
        self.stats.newton_iterations += res.iterations
        self.stats.newton_factorisations += res.factorisations
        ok = bool(res.converged) and np.all(np.isfinite(self.problem.w.x.array))
        return bool(ok)

    def solve(self, m_new) -> bool:
        """Move to the equilibrium at commands m_new; False (state unchanged) if it cannot
        be reached within ``max_halvings`` halvings of the command step."""
        t0 = time.perf_counter()
        self.stats.forward_solves += 1
        m_new = np.asarray(m_new, dtype=float)
        m_from = self.m.copy()
        s, ds = 0.0, 1.0
        ok = True
        while s < 1.0:
            s_try = min(1.0, s + ds)
            self.commands.set_commands(m_from + s_try * (m_new - m_from))
            self.problem.set_time(self.problem.time)
            if self._newton():
                s = s_try
                self.state = self.problem.save_state()
                ds *= 2.0
            else:
                self.problem.restore_state(self.state)
                ds *= 0.5
                if ds < 0.5 ** self.max_halvings:
                    ok = False
                    break
        if not ok:
            self.stats.failed_solves += 1
            m_at = m_from + s * (m_new - m_from)
            self.commands.set_commands(m_at)
            self.problem.set_time(self.problem.time)
            self.m = m_at
        else:
            self.m = m_new
        self.stats.wall_s += time.perf_counter() - t0
        return ok
