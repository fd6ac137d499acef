"""The inverse of the 1D twin of the agonist-antagonist pair in closed form.

Uncapped DFM (``cap = "none"``), equal strengths, passive tissue neglected: each muscle's
force is F = A s_max (exp(k (lam - lam*)) - 1), lam its stretch (1 + x for the agonist,
1 - x for the antagonist, x = junction displacement / L0), so F' = dF/dlam = k (F + A s_max).
At equilibrium both forces equal F and the joint stiffness (N/m) is

    K = (F_ag' + F_ant') / L0 = 2 k (F + A s_max) / L0   =>   F = K L0 / (2 k) - A s_max

and the thresholds follow: lam*_ag = 1 + x - ln(1 + F/(A s_max)) / k,
lam*_ant = 1 - x - ln(1 + F/(A s_max)) / k, hence (Feldman's commands)

    r = (lam*_ag - lam*_ant) / 2 = x,
    c = 1 - (lam*_ag + lam*_ant) / 2 = ln(K L0 / (2 k A s_max)) / k
"""

from __future__ import annotations

import math

__all__ = ["pair_commands_closed_form"]


def pair_commands_closed_form(x: float, stiffness: float, *, k: float, sigma_max: float,
                              area: float, L0: float) -> tuple[float, float]:
    """(r, c) of the uncapped 1D pair for junction position x (displacement / L0) and joint
    stiffness ``stiffness`` (N/m); needs stiffness > 2 k A s_max / L0 (both muscles
    active)."""
    floor = 2.0 * k * area * sigma_max / L0
    if not stiffness > floor:
        raise ValueError(f"stiffness = {stiffness:g} N/m: the pair reaches only stiffnesses "
                         f"above 2 k A s_max / L0 = {floor:g} N/m with both muscles active")
    return float(x), math.log(stiffness / floor) / k
