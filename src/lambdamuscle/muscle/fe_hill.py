"""The Hill-type active stress in the FE solver (Blemker 2005 as in FEBio; Thelen 2003):

    s = sigma_max a(t) f_L(lam / lofl) f_V(v) / lofl,   v = (lam - lam_n) / dt / lofl

(optimal lengths per second; f_V only in dynamic runs with ``force_velocity``), a(t)
prescribed or from the excitation u(t) by first-order activation dynamics (backward Euler,
:func:`lambdamuscle.muscle.activation.activation_step`).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.muscle import laws
from lambdamuscle.muscle.activation import activation_step
from lambdamuscle.muscle.active import MusclePoints, symbolic_copy
from lambdamuscle.muscle.ops import UFL
from lambdamuscle.muscle.protocol import ActiveStress


class HillStress(ActiveStress):
    def __init__(self, law, points: MusclePoints):
        self.law = law
        self.points = points
        self.params = points.parameters(law)
        self.p = symbolic_copy(law, self.params)
        self.activation = points.constant(0.0)
        self.command_constant = self.activation
        self.a_n = 0.0

    def stress(self, lam):
        p, pts = self.p, self.points
        fv = 1.0
        if pts.dynamic and self.law.force_velocity:
            v = (lam - pts.lam_n) / pts.dt / p.lofl  # optimal lengths per second
            vn = v / ((0.25 + 0.75 * self.activation) * p.vmax)
            fv = laws.force_velocity_thelen(vn, p.af, p.flen, ops=UFL)
        return laws.hill_stress(lam, self.activation, p.sigma_max, p.lofl, fv,
                                self.law.force_length, p.gamma, ops=UFL)

    def on_time(self, t: float) -> None:
        law = self.law
        dt = t - self.points.t_n
        if law.activation_signal is not None:
            self.activation.value = float(np.clip(law.activation_signal(t), 0.0, 1.0))
        else:
            u = law.excitation_signal(t)
            self.activation.value = (activation_step(self.a_n, u, dt, law.tau_act,
                                                     law.tau_deact) if dt > 0.0 else self.a_n)

    def on_commit(self, t: float) -> None:
        self.a_n = float(self.activation.value)

    def save(self) -> dict:
        return {"a_n": self.a_n}

    def restore(self, state: dict) -> None:
        self.a_n = float(state["a_n"])
