"""Transversely isotropic Mooney-Rivlin (Weiss, Maker, Govindjee 1996), as FEBio's
"trans iso Mooney-Rivlin".

    W_dev = c1 (I1bar - 3) + c2 (I2bar - 3) + F2(lam_bar)

with the fibre stress s = dF2/dlam_bar (fibres bear no compression):

    lam_bar s = 0                                   lam_bar <= 1
    lam_bar s = c3 (exp(c4 (lam_bar - 1)) - 1)      1 < lam_bar < lam_max
    lam_bar s = c5 lam_bar + c6                     lam_bar >= lam_max
    c6 = c3 (exp(c4 (lam_max - 1)) - 1) - c5 lam_max

If c3 = 0 it is computed so that lam_bar s is C1-continuous at lam_max:
c3 = c5 exp(-c4 (lam_max - 1)) / c4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from lambdamuscle._dolfinx import ufl
from lambdamuscle.materials.base import MaterialError, UncoupledMaterial


@dataclass
class TransIsoMooneyRivlin(UncoupledMaterial):
    name: ClassVar[str] = "trans-iso-mooney-rivlin"
    positive: ClassVar[tuple[str, ...]] = ("kappa", "lam_max")
    nonnegative: ClassVar[tuple[str, ...]] = ("c3", "c4", "c5")
    has_fibres: ClassVar[bool] = True

    c1: float
    kappa: float
    c2: float = 0.0
    c3: float = 0.0
    c4: float = 0.0
    c5: float = 0.0
    lam_max: float = 1.0
    volumetric: str = "log"

    def _validate(self) -> None:
        if self.c1 + self.c2 <= 0.0:
            raise MaterialError(
                f"trans-iso-mooney-rivlin: c1 + c2 = {self.c1 + self.c2:g} must be > 0"
            )
        if self.lam_max < 1.0:
            raise MaterialError(
                f"trans-iso-mooney-rivlin: lam_max = {self.lam_max:g} must be >= 1"
            )
        if self.c3 == 0.0 and self.c5 > 0.0 and self.c4 <= 0.0:
            raise MaterialError(
                "trans-iso-mooney-rivlin: c3 = 0 asks for C1 continuity at lam_max, which "
                f"needs c4 > 0 (got c4 = {self.c4:g})"
            )

    def effective_c3(self) -> float:
        """c3, or the C1-continuity value when c3 = 0."""
        if self.c3 == 0.0 and self.c4 > 0.0:
            return self.c5 * math.exp(-self.c4 * (self.lam_max - 1.0)) / self.c4
        return self.c3

    def shear_modulus(self) -> float:
        return 2.0 * (self.c1 + self.c2)

    def deviatoric_energy(self, kin, c):
        return c["c1"] * (kin.I1bar - 3.0) + c["c2"] * (kin.I2bar - 3.0)

    def fibre_stress(self, lam_bar, c):
        c3 = c["c3_eff"]
        c4, c5, lm = c["c4"], c["c5"], c["lam_max"]
        c6 = c3 * (ufl.exp(c4 * (lm - 1.0)) - 1.0) - c5 * lm
        expo = c3 * (ufl.exp(c4 * (lam_bar - 1.0)) - 1.0)
        linear = c5 * lam_bar + c6
        lam_s = ufl.conditional(
            ufl.le(lam_bar, 1.0), 0.0, ufl.conditional(ufl.lt(lam_bar, lm), expo, linear)
        )
        return lam_s / lam_bar

    def derived_constants(self) -> dict[str, float]:
        return {"c3_eff": self.effective_c3()}
