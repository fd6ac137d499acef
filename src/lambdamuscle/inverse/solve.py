"""The equilibrium inverse: the muscle commands theta (within bounds) whose quasi-static
equilibrium gives the wanted target values.

    min_theta  1/2 sum_i w_i ((J_i(w(theta)) - J_i*) / s_i)^2 + 1/2 gamma |g(theta) - g*|^2
    subject to lower <= theta <= upper,  R(w(theta), theta) = 0

solved by SciPy's trust-region reflective ``least_squares`` (Branch, Coleman & Li 1999) with
the exact Jacobian dJ_i/dtheta = (dJ_i/dm) A from the tangent at each equilibrium (one
factorisation, one solve per commanded muscle; see ``fem.sensitivity``). Regularisation
g (optional, weight gamma):

- ``"activation"``: least total activation, g = (1 - lambda*_i) per DFM muscle (a lower
  threshold recruits more), a_i per Hill muscle, g* = 0;
- ``"coactivation"``: a preferred co-activation c* of a pair, g = c = 1 - (lambda*_ag +
  lambda*_ant)/2, g* = c*.

Each forward solve starts from the last equilibrium. A target out of reach ends at the
closest reachable values with the active bounds named (``InverseResult.active_bounds``).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.fem.sensitivity import EquilibriumSensitivity
from lambdamuscle.inverse.controls import CommandMap, Control, command_kind
from lambdamuscle.inverse.equilibrium import EquilibriumSolver
from lambdamuscle.inverse.targets import Target

__all__ = ["REGULARISATIONS", "InverseOptions", "InverseProblem", "InverseResult"]

REGULARISATIONS = ("none", "activation", "coactivation")


class InverseError(ValueError):
    """Inconsistent inverse settings (no target, no control, bad option)."""


@dataclass
class InverseOptions:
    regularisation: str = "none"
    #: gamma of the regularisation rows
    regularisation_weight: float = 1e-3
    #: c* of "coactivation"
    preferred_coactivation: float = 0.0
    #: a target counts as reached when |achieved - wanted| <= tolerance * scale
    tolerance: float = 1e-6
    max_evaluations: int = 60
    ftol: float = 1e-12
    xtol: float = 1e-12
    gtol: float = 1e-12
    #: sensitivities: "forward" (one tangent solve per commanded muscle), "adjoint" (one
    #: transposed solve per target; displacement targets only) or "auto" (adjoint where
    #: there are fewer targets than commanded muscles and all are displacements)
    sensitivities: str = "auto"

    def __post_init__(self) -> None:
        if self.sensitivities not in ("auto", "forward", "adjoint"):
            raise InverseError(f"sensitivities = {self.sensitivities!r}; allowed auto, "
                               "forward, adjoint")
        if self.regularisation not in REGULARISATIONS:
            raise InverseError(f"regularisation = {self.regularisation!r}; allowed "
                               f"{', '.join(REGULARISATIONS)}")
        if not self.regularisation_weight > 0:
            raise InverseError(f"regularisation_weight = {self.regularisation_weight!r} must "
                               "be > 0")
        if not self.tolerance > 0:
            raise InverseError(f"tolerance = {self.tolerance!r} must be > 0")
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations >= 1):
            raise InverseError(f"max_evaluations = {self.max_evaluations!r} must be an "
                               "integer >= 1")


@dataclass
class InverseResult:
    controls: dict[str, float]
    commands: dict[str, float]
    targets: dict[str, dict[str, float]]
    converged: bool
    reached: bool
    active_bounds: dict[str, str]
    message: str
    evaluations: int
    jacobians: int
    cost: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"controls": self.controls, "commands": self.commands, "targets": self.targets,
                "iterations": self.evaluations, "jacobian_evaluations": self.jacobians,
                "converged": self.converged, "reached": self.reached,
                "active_bounds": self.active_bounds, "message": self.message,
                "cost": self.cost}


class InverseProblem:
    """Targets at the equilibrium of ``problem`` as functions of ``controls`` over the
    muscles ``fe_muscles`` (name -> FEMuscle). The problem must be at an equilibrium."""

    def __init__(self, problem, fe_muscles: dict, controls: list[Control],
                 targets: list[Target], options: InverseOptions | None = None):
        if not controls:
            raise InverseError("an inverse needs at least one control")
        if not targets:
            raise InverseError("an inverse needs at least one target")
        names = [t.name for t in targets]
        if len(set(names)) != len(names):
            raise InverseError(f"targets {names}: each target may appear once")
        self.problem = problem
        self.options = options or InverseOptions()
        self.map = CommandMap(fe_muscles, controls)
        self.controls = self.map.controls
        self.targets = list(targets)
        if self.options.regularisation == "coactivation" and not any(
                len(c.effect) == 2 for c in self.controls):
            raise InverseError("regularisation 'coactivation' needs the pair controls "
                               "r and/or c")
        self.forward = EquilibriumSolver(problem, self.map)
        self.sens = EquilibriumSensitivity(problem, self.map.constants())
        for t in self.targets:
            t.bind(self.sens)
        displacements = all(t.kind == "displacement" for t in self.targets)
        mode = self.options.sensitivities
        if mode == "adjoint" and not displacements:
            raise InverseError("adjoint sensitivities take displacement targets only")
        self.adjoint = mode == "adjoint" or (mode == "auto" and displacements and len(
            self.targets) < len(self.map.muscles))
        self._at: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self._values: np.ndarray | None = None
        self._ok = True
        self.jacobians = 0

    # ---------------------------------------------------------------- evaluation
    def _evaluate(self, theta) -> bool:
        theta = np.asarray(theta, dtype=float)
        if self._at is not None and np.array_equal(theta, self._at):
            return self._ok
        ok = self.forward.solve(self.map.commands_at(theta))
        self.sens.invalidate()
        self._at = None
        self._last = theta.copy()
        values = np.array([t.value() for t in self.targets]) if ok else None
        self._at, self._ok, self._values = theta.copy(), ok, values
        return ok

    def values(self, theta) -> np.ndarray:
        """Target values at the equilibrium of theta (NaN where it cannot be reached)."""
        if not self._evaluate(theta):
            return np.full(len(self.targets), np.nan)
        return self._values.copy()

    def value_jacobian(self, theta) -> np.ndarray:
        """dJ_i/dtheta_j (n_targets x n_controls) at the equilibrium of theta."""
        if not self._evaluate(theta):
            return np.full((len(self.targets), len(self.controls)), np.nan)
        if self.adjoint:
            dJdm = np.array([t.factor * self.sens.adjoint(t._e) for t in self.targets])
            self.jacobians += 1
            return dJdm @ self.map.A
        dRs = [self.sens.residual_derivative(k) for k in range(len(self.map.muscles))]
        dws = []
        for dR in dRs:
            x = self.sens.solve(dR)
            x.scale(-1.0)
            dws.append(x)
        dJdm = np.array([t.gradient(dws, dRs) for t in self.targets])
        for v in dws + dRs:
            v.destroy()
        self.jacobians += 1
        return dJdm @ self.map.A

    def _reg(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """Regularisation rows g - g* and their Jacobian (linear in theta)."""
        o = self.options
        m = self.map.commands_at(theta)
        if o.regularisation == "none":
            return np.zeros(0), np.zeros((0, len(self.controls)))
        if o.regularisation == "activation":
            sign = np.array([-1.0 if command_kind(self.map.fe[n]) == "lambda_star" else 1.0
                             for n in self.map.muscles])
            base = np.array([1.0 if s < 0 else 0.0 for s in sign])
            g = base + sign * m
            G = sign[:, None] * self.map.A
        else:
            pair = next(c for c in self.controls if len(c.effect) == 2)
            ag, an = list(pair.effect)
            i, j = self.map.muscles.index(ag), self.map.muscles.index(an)
            g = np.array([1.0 - 0.5 * (m[i] + m[j]) - o.preferred_coactivation])
            G = -0.5 * (self.map.A[i] + self.map.A[j])[None, :]
        s = np.sqrt(o.regularisation_weight)
        return s * g, s * G

    def _safe_values(self, x) -> np.ndarray:
        try:
            return self.values(x)
        except (FloatingPointError, PETSc.Error):
            return np.full(len(self.targets), np.nan)

    def _weights(self) -> np.ndarray:
        return np.array([np.sqrt(t.weight) / t.residual_scale for t in self.targets])

    def residuals(self, theta) -> np.ndarray:
        vals = self.values(theta)
        wanted = np.array([t.wanted for t in self.targets])
        r = self._weights() * (vals - wanted)
        return np.concatenate([r, self._reg(theta)[0]])

    def jacobian(self, theta) -> np.ndarray:
        J = self._weights()[:, None] * self.value_jacobian(theta)
        return np.vstack([J, self._reg(theta)[1]])

    # ---------------------------------------------------------------- solve
    def solve(self, theta0=None) -> InverseResult:
        o = self.options
        t0 = time.perf_counter()
        lo, hi = self.map.lower, self.map.upper
        x0 = self.map.theta0 if theta0 is None else np.asarray(theta0, float)
        x0 = np.clip(x0, lo, hi)
        try:
            return self._solve(x0, lo, hi, o, t0, theta0)
        except (FloatingPointError, PETSc.Error) as exc:
            # a tangent that cannot be factorised (singular: a body without stiffness in a
            # target's direction) ends the search at the last equilibrium, as a result
            x = self._last if self._last is not None else x0
            return self._result(x, False, f"the sensitivities failed at controls "
                                f"{np.round(x, 12).tolist()}: {exc}", 0, t0,
                                np.zeros(len(x), int))

    def _solve(self, x0, lo, hi, o, t0, theta0) -> InverseResult:
        from scipy.optimize import least_squares

        # the optimiser works in z = (theta - lower) / (upper - lower) in [0, 1]: trf's
        # first trust radius is |z0| (|theta0| would be ~0 for a control starting at
        # 0 + round-off) and its xtol test is relative to |z|. x0 goes through z and back
        # so that the optimiser's first evaluation is the cached one
        span = hi - lo

        def through_z(x):
            z = (x - lo) / span
            z[z < 1e-9] = 0.0
            return z, lo + span * z

        z0, x0 = through_z(x0)
        if not np.all(np.isfinite(self.residuals(x0))):
            return self._result(x0, False, "no equilibrium at the starting commands", 1, t0,
                                np.zeros(len(x0), int))
        # a muscle at its threshold (lam = lam*: no force, [lam - lam*]^+ has zero slope)
        # or at zero activation gives a zero Jacobian column: the optimiser would stop
        # there. Such controls start 2 % of their range further into the interior, in the
        # direction that recruits the muscle (lower lambda*, higher a), where the bounds
        # allow
        J0 = self.jacobian(x0)[: len(self.targets)]
        dead = ~np.any(np.abs(J0) > 0, axis=0)
        if np.any(dead):
            for j in np.flatnonzero(dead):
                eff = self.controls[j].effect
                recruit = -sum(v if command_kind(self.map.fe[m]) == "lambda_star" else -v
                               for m, v in eff.items())
                step = 0.02 * (hi[j] - lo[j]) * (1.0 if recruit >= 0 else -1.0)
                x0[j] = np.clip(x0[j] + step, lo[j], hi[j])
            z0, x0 = through_z(x0)
            if not np.all(np.isfinite(self.residuals(x0))):
                z0, x0 = through_z(np.clip(self.map.theta0 if theta0 is None
                                           else np.asarray(theta0, float), lo, hi))

        def fun(z):
            return self.residuals(lo + span * z)

        def jac(z):
            return self.jacobian(lo + span * z) * span[None, :]

        sol = least_squares(fun, z0, jac=jac, bounds=(0.0, 1.0), method="trf", x_scale=1.0,
                            ftol=o.ftol, xtol=o.xtol, gtol=o.gtol, max_nfev=o.max_evaluations)
        x = lo + span * sol.x
        self._evaluate(x)  # the state of the answer (least_squares may end elsewhere)
        return self._result(x, bool(sol.status > 0), sol.message, int(sol.nfev), t0,
                            sol.active_mask)

    def _result(self, x, converged, message, nfev, t0, active_mask) -> InverseResult:
        vals = self._safe_values(x)
        targets = {}
        reached = True
        for t, v in zip(self.targets, vals, strict=True):
            ok = bool(np.isfinite(v) and abs(v - t.wanted) <= self.options.tolerance
                      * t.residual_scale)
            reached &= ok
            targets[t.name] = {"wanted": t.wanted, "achieved": float(v), "reached": ok}
        # a bound is active where the optimiser says so, or where the control lies within
        # 1 % of its range from the bound and the misfit's gradient J^T r points out
        grad = np.zeros(len(x))
        if not reached and np.all(np.isfinite(vals)):
            with contextlib.suppress(FloatingPointError, PETSc.Error):
                grad = self.jacobian(x).T @ self.residuals(x)
        active = {}
        for c, a, v, g in zip(self.controls, active_mask, x, grad, strict=True):
            near = 1e-2 * (c.upper - c.lower)
            if a < 0 or (v - c.lower <= near and g > 0):
                active[c.name] = f"lower ({c.lower:g})"
            elif a > 0 or (c.upper - v <= near and g < 0):
                active[c.name] = f"upper ({c.upper:g})"
        if not reached and not active:
            message = (f"target(s) not reached and no bound active: the closest the controls "
                       f"get (a stationary point of the misfit; e.g. a muscle at its maximum "
                       f"force) ({message})")
        if not reached and active:
            message = (f"target(s) out of reach within the bounds: closest reachable values, "
                       f"active bound(s) {', '.join(f'{k} at {v}' for k, v in active.items())}"
                       f" ({message})")
        st = self.forward.stats
        cost = {"wall_s": time.perf_counter() - t0, "forward_solves": st.forward_solves,
                "newton_solves": st.newton_solves, "newton_iterations": st.newton_iterations,
                "failed_forward_solves": st.failed_solves,
                "newton_factorisations": st.newton_factorisations,
                "sensitivity_factorisations": self.sens.factorisations,
                "factorisations": st.newton_factorisations + self.sens.factorisations,
                "tangent_solves": self.sens.solves, "forward_wall_s": st.wall_s}
        return InverseResult(
            controls={c.name: float(v) for c, v in zip(self.controls, x, strict=True)},
            commands=self.map.command_dict(x), targets=targets, converged=converged,
            reached=reached, active_bounds=active, message=str(message), evaluations=nfev,
            jacobians=self.jacobians, cost=cost)
