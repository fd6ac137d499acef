"""The DFM in the FE solver: the delayed stretch reflex at every quadrature point.

With t_n the last converged time, dt = t - t_n and theta = (t - d - t_n)/dt:

    lam(t - d)    = theta lam + (1 - theta) lam_hist       theta in [0, 1]
    lamdot(t - d) = (lam - lam_n)/dt    if t - d > t_n (implicit, exact tangent)
                  = slope of the stored history at t - d   otherwise (explicit)

lam_hist is the history interpolated at t - d (a quadrature-space ring buffer) when t - d
falls before t_n, and lam_n when it falls inside the step. d = 0 gives
the implicit law in lam with its exact tangent; quasi-static runs use lam(t) and drop mu and
tau. Then (:mod:`lambdamuscle.muscle.laws`)

    A = [lam(t-d) - lambda*(t - d_c) + mu lamdot(t-d)]^+,   s = sigma_max (exp(k A) - 1)

capped by the maximum voluntary stress (cap 'hill' smooth, 'hard' min, 'none'), and with
force development (tau > 0), backward Euler: s = (s_n + dt/tau s_target) / (1 + dt/tau).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import ufl
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.active import MusclePoints, symbolic_copy
from lambdamuscle.muscle.history import HistoryBuffer
from lambdamuscle.muscle.ops import UFL
from lambdamuscle.muscle.protocol import ActiveStress


class DFMStress(ActiveStress):
    def __init__(self, law, points: MusclePoints):
        self.law = law
        self.points = points
        self.params = points.parameters(law)
        self.p = symbolic_copy(law, self.params)
        self.lam_hist = points.function("lam_hist", 1.0)   # history at t - d
        self.lamdot_hist = points.function("lamdot_hist", 0.0)
        self.s_n = points.function("s_n", 0.0)             # force development state
        self.theta = points.constant(1.0)      # weight of the current stretch in lam(t - d)
        self.implicit_rate = points.constant(1.0)
        self.lambda_star = points.constant(1.0)
        self.command_constant = self.lambda_star
        self.history = HistoryBuffer(points.lam_n.x.array.size)
        self.history.push(0.0, points.lam_n.x.array.copy())
        if self._force_development:  # compiled now, not at the first commit
            points.current_stress(self)

    @property
    def _force_development(self) -> bool:
        return self.points.dynamic and self.law.tau > 0.0

    def stress(self, lam):
        p, pts = self.p, self.points
        if pts.dynamic:
            lam_d = self.theta * lam + (1.0 - self.theta) * self.lam_hist
            rate = (self.implicit_rate * (lam - pts.lam_n) / pts.dt
                    + (1.0 - self.implicit_rate) * self.lamdot_hist)
            A = laws.dfm_activation(lam_d, self.lambda_star, rate, p.reflex_damping, ops=UFL)
        else:
            A = laws.dfm_activation(lam, self.lambda_star, ops=UFL)
        s = laws.dfm_raw_stress(A, 1.0, p.k, ops=UFL)  # in units of sigma_max
        if self.law.cap != "none":
            s_mvc = laws.mvc_stress(lam, 1.0, p.lofl, self.law.force_length, p.gamma, ops=UFL)
            if self.law.cap == "hard":
                s = ufl.min_value(s, s_mvc)
            else:
                s = laws.smooth_cap(s, s_mvc, p.cap_sharpness, eps=1e-6, ops=UFL)
        s = p.sigma_max * s
        if self._force_development:
            r = pts.dt / p.tau
            s = (self.s_n + r * s) / (1.0 + r)
        return s

    def on_time(self, t: float) -> None:
        law, pts = self.law, self.points
        dt = t - pts.t_n
        self.lambda_star.value = law.lambda_star_at(t)
        if pts.dynamic and dt > 0.0:
            td = t - law.delay
            if td > pts.t_n:  # t - d inside this step: between lam_n (at t_n) and lam (at t)
                self.theta.value = (td - pts.t_n) / dt
                self.implicit_rate.value = 1.0
                self.lam_hist.x.array[:] = pts.lam_n.x.array
            else:
                self.theta.value = 0.0
                self.implicit_rate.value = 0.0
                v, slope = self.history.value_and_slope(td)
                self.lam_hist.x.array[:] = v
                self.lamdot_hist.x.array[:] = slope
        else:
            self.theta.value = 1.0
            self.implicit_rate.value = 0.0

    def on_commit(self, t: float) -> None:
        pts = self.points
        if self._force_development:
            self.s_n.x.array[pts.qdofs] = pts.current_stress(self).reshape(-1)
        if t > self.history.latest_time():
            lam = pts.lam_n.x.array.copy()
            lam[pts.qdofs] = pts.current_stretch().reshape(-1)
            self.history.push(t, lam, horizon=self.law.delay + 2.0 * max(t - pts.t_n, 1e-12))

    def save(self) -> dict:
        return {"history": self.history.save(), "s_n": self.s_n.x.array.copy()}

    def restore(self, state: dict) -> None:
        self.history.restore(state["history"])
        self.s_n.x.array[:] = np.asarray(state["s_n"])
