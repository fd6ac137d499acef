"""Active muscles in the 3D solver: a law on the cell set of a material region, its command
signal, and its per-quadrature-point state in quadrature-space functions.

The law's fibre traction s (Pa per reference area) enters the region's fibre-stress slot,
P += s d(lam_bar)/dF (see fem.solid). lam below is the deviatoric fibre stretch lam_bar.

Time discretisation (t_n: last converged time, dt = t - t_n, theta = (t - d - t_n)/dt):

    lam(t - d)    = theta lam + (1 - theta) lam_hist       theta in [0, 1]
    lamdot(t - d) = (lam - lam_n)/dt    if t - d > t_n (implicit, exact tangent)
                  = slope of the stored history at t - d   otherwise (explicit)

where lam_hist is the history interpolated at t - d (quadrature-space ring buffer). d = 0
gives the implicit law in lam with its exact tangent; quasi-static runs (``dynamic=False``)
use lam(t) and drop mu, tau and f_V. Force development (DFM, tau > 0), backward Euler:
s = (s_n + dt/tau s_target) / (1 + dt/tau). Hill's fibre velocity is (lam - lam_n)/dt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import PETSc, basix, dolfinx, ufl
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.activation import activation_step
from lambdamuscle.muscle.history import HistoryBuffer
from lambdamuscle.muscle.ops import UFL
from lambdamuscle.muscle.params import DFMParams, HillParams


class MuscleError(ValueError):
    """A muscle refers to a cell set that carries no material region, or is inconsistent."""


@dataclass
class Muscle:
    """A muscle: a law with its parameters and command on a region's cell set."""

    name: str
    cell_set: str
    law: DFMParams | HillParams


class FEMuscle:
    """The FE realisation of a :class:`Muscle` inside a SolidProblem."""

    def __init__(self, problem, muscle: Muscle, dynamic: bool = False):
        self.problem = problem
        self.muscle = muscle
        self.law = muscle.law
        self.dynamic = bool(dynamic)
        regions = [r.cell_set for r in problem.regions]
        if muscle.cell_set not in regions:
            raise MuscleError(
                f"muscle {muscle.name!r}: cell set {muscle.cell_set!r} carries no material "
                f"region; muscles act on a region's cell set (regions: {', '.join(regions)})")
        if problem.a0 is None:
            raise MuscleError(f"muscle {muscle.name!r}: missing fibre directions (give the "
                              "problem fibres)")
        self.region = regions.index(muscle.cell_set)
        self.cells = problem.region_cells[self.region]
        mesh = problem.mesh
        qe = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(),
                                          degree=problem.quadrature_degree)
        self.Q = dolfinx.fem.functionspace(mesh, qe)
        self._qdofs = self.Q.dofmap.list[self.cells]
        self._qpoints, _ = basix.make_quadrature(mesh.basix_cell(), problem.quadrature_degree)

        def qfun(name, value=0.0):
            f = dolfinx.fem.Function(self.Q, name=f"{muscle.name}_{name}")
            f.x.array[:] = value
            return f

        def const(value=0.0):
            return dolfinx.fem.Constant(mesh, PETSc.ScalarType(value))

        self.lam_n = qfun("lam_n", 1.0)       # stretch at t_n
        self.lam_hist = qfun("lam_hist", 1.0)  # history at t - d
        self.lamdot_hist = qfun("lamdot_hist", 0.0)
        self.s_n = qfun("s_n", 0.0)            # force development state
        self.dt = const(1.0)
        self.theta = const(1.0)                # weight of the current stretch in lam(t - d)
        self.implicit_rate = const(1.0)
        self.lambda_star = const(1.0)
        self.activation = const(0.0)
        self.t_n = 0.0
        self.a_n = 0.0
        n_local = self.lam_n.x.array.size
        self.history = HistoryBuffer(n_local)
        self.history.push(0.0, self.lam_n.x.array.copy())
        self._s_expr = None
        # compiled now, not at the first commit: no form compilation inside the time loop
        self._lam_expr = compile_expression(problem.kinematics().lam_bar, self._qpoints)
        if self._needs_stress_history:
            self._s_expr = compile_expression(self.fibre_stress(problem.kinematics()),
                                              self._qpoints)
        problem.add_fibre_stress(self.region, self.fibre_stress)
        problem.add_time_hook(self.on_time)
        problem.add_commit_hook(self.on_commit)
        problem.add_state_holder(self)
        self.on_time(problem.time)

    # ---------------------------------------------------------------- law in UFL
    def fibre_stress(self, kin):
        lam = kin.lam_bar
        law = self.law
        return self._dfm(lam, law) if isinstance(law, DFMParams) else self._hill(lam, law)

    def _delayed(self, lam):
        lam_d = self.theta * lam + (1.0 - self.theta) * self.lam_hist
        rate = (self.implicit_rate * (lam - self.lam_n) / self.dt
                + (1.0 - self.implicit_rate) * self.lamdot_hist)
        return lam_d, rate

    def _dfm(self, lam, law: DFMParams):
        if self.dynamic:
            lam_d, rate = self._delayed(lam)
            A = laws.dfm_activation(lam_d, self.lambda_star, rate, law.mu, ops=UFL)
        else:
            A = laws.dfm_activation(lam, self.lambda_star, ops=UFL)
        s_raw = laws.dfm_raw_stress(A, 1.0, law.k, ops=UFL)  # in units of sigma_max
        if law.cap == "none":
            s = s_raw
        else:
            s_mvc = laws.mvc_stress(lam, 1.0, law.lofl, law.force_length, law.gamma, ops=UFL)
            if law.cap == "hard":
                s = ufl.min_value(s_raw, s_mvc)
            else:
                s = laws.smooth_cap(s_raw, s_mvc, law.cap_sharpness, eps=1e-6, ops=UFL)
        s = law.sigma_max * s
        if self.dynamic and law.tau > 0.0:
            r = self.dt / law.tau
            s = (self.s_n + r * s) / (1.0 + r)
        return s

    def _hill(self, lam, law: HillParams):
        fv = 1.0
        if self.dynamic and law.force_velocity:
            v = (lam - self.lam_n) / self.dt / law.lofl  # optimal lengths per second
            vn = v / ((0.25 + 0.75 * self.activation) * law.vmax)
            fv = laws.force_velocity_thelen(vn, law.af, law.flen, ops=UFL)
        return laws.hill_stress(lam, self.activation, law.smax, law.lofl, fv,
                                law.force_length, law.gamma, ops=UFL)

    # ---------------------------------------------------------------- evaluation

    def _update_qfun(self, f, expr_compiled) -> None:
        vals = expr_compiled.eval(self.problem.mesh, self.cells)
        f.x.array[self._qdofs.ravel()] = np.asarray(vals).reshape(-1)

    def current_stretch(self) -> np.ndarray:
        """lam_bar at the quadrature points of the muscle's cells, (n_cells, n_points)."""
        return np.asarray(self._lam_expr.eval(self.problem.mesh, self.cells)).reshape(
            len(self.cells), -1)

    def current_stress(self) -> np.ndarray:
        """s at the muscle's quadrature points, (n_cells, n_points) (after a solve)."""
        if self._s_expr is None:
            kin = self.problem.kinematics()
            self._s_expr = compile_expression(self.fibre_stress(kin), self._qpoints)
        return np.asarray(self._s_expr.eval(self.problem.mesh, self.cells)).reshape(
            len(self.cells), -1)

    # ---------------------------------------------------------------- time hooks
    def on_time(self, t: float) -> None:
        law = self.law
        dt = t - self.t_n
        self.dt.value = dt if dt > 0.0 else 1.0
        if isinstance(law, DFMParams):
            self.lambda_star.value = law.lambda_star_at(t)
            if self.dynamic and dt > 0.0:
                td = t - law.delay
                if td > self.t_n:
                    self.theta.value = (td - self.t_n) / dt
                    self.implicit_rate.value = 1.0
                else:
                    self.theta.value = 0.0
                    self.implicit_rate.value = 0.0
                    v, slope = self.history.value_and_slope(td)
                    self.lam_hist.x.array[:] = v
                    self.lamdot_hist.x.array[:] = slope
            else:
                self.theta.value = 1.0
                self.implicit_rate.value = 0.0
        else:
            if law.activation_signal is not None:
                self.activation.value = float(np.clip(law.activation_signal(t), 0.0, 1.0))
            else:
                u = law.excitation_signal(t)
                self.activation.value = (activation_step(self.a_n, u, dt, law.tau_act,
                                                         law.tau_deact)
                                         if dt > 0.0 else self.a_n)

    @property
    def _needs_stress_history(self) -> bool:
        """The force-development state s_n is kept (dynamic DFM with tau > 0)."""
        return self.dynamic and isinstance(self.law, DFMParams) and self.law.tau > 0.0

    def on_commit(self, t: float) -> None:
        law = self.law
        if self._needs_stress_history:
            self.s_n.x.array[self._qdofs.ravel()] = self.current_stress().reshape(-1)
        lam = self.current_stretch().reshape(-1)
        self.lam_n.x.array[self._qdofs.ravel()] = lam
        if t > self.history.latest_time():
            horizon = (law.delay if isinstance(law, DFMParams) else 0.0) + 2.0 * max(
                t - self.t_n, 1e-12)
            self.history.push(t, self.lam_n.x.array.copy(), horizon=horizon)
        self.a_n = float(self.activation.value)
        self.t_n = t

    # ---------------------------------------------------------------- state
    def save(self):
        return {"history": self.history.save(), "lam_n": self.lam_n.x.array.copy(),
                "s_n": self.s_n.x.array.copy(), "t_n": self.t_n, "a_n": self.a_n}

    def restore(self, state) -> None:
        self.history.restore(state["history"])
        self.lam_n.x.array[:] = state["lam_n"]
        self.s_n.x.array[:] = state["s_n"]
        self.t_n = state["t_n"]
        self.a_n = state["a_n"]


def attach_muscles(problem, muscles, dynamic: bool = False) -> list[FEMuscle]:
    return [FEMuscle(problem, m, dynamic=dynamic) for m in muscles]
