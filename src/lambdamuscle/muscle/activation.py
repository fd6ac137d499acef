"""First-order activation dynamics (Thelen 2003), one scalar per muscle.

    da/dt = (u - a) / tau(u, a),  tau = tau_act (0.5 + 1.5 a)   if u > a
                                  tau = tau_deact / (0.5 + 1.5 a) otherwise

Advanced implicitly (backward Euler, scalar Newton) over each step, so it is stable at any dt;
a, u in [0, 1].
"""

from __future__ import annotations

import math


def _tau(u: float, a: float, tau_act: float, tau_deact: float) -> float:
    if u > a:
        return tau_act * (0.5 + 1.5 * a_clip(a))
    return tau_deact / (0.5 + 1.5 * a_clip(a))


def a_clip(a: float) -> float:
    return min(max(a, 0.0), 1.0)


def activation_step(a_n: float, u: float, dt: float, tau_act: float, tau_deact: float) -> float:
    """a_{n+1} from a_n under excitation u over dt (backward Euler)."""
    if dt <= 0.0:
        return a_n
    u = a_clip(u)
    a = a_n
    for _ in range(50):
        tau = _tau(u, a, tau_act, tau_deact)
        g = a - a_n - dt * (u - a) / tau
        # derivative by a finite difference of tau (piecewise smooth)
        h = 1e-8
        tau_h = _tau(u, a + h, tau_act, tau_deact)
        dg = 1.0 - dt * ((-(1.0)) / tau - (u - a) * (tau_h - tau) / (h * tau * tau))
        step = g / dg
        a -= step
        if abs(step) < 1e-14:
            break
    if not math.isfinite(a):
        raise FloatingPointError("activation dynamics did not converge")
    return a_clip(a)
