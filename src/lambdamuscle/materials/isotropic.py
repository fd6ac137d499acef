"""Isotropic uncoupled laws: neo-Hookean and (generalised) Mooney-Rivlin.

neo-Hookean (FEBio "uncoupled neo-Hookean" uses the same deviatoric form):
    W_dev = mu/2 (I1bar - 3)
Mooney-Rivlin with the C20 term of the Badin face tissue (Nazari et al. 2010; ArtiSynth):
    W_dev = c10 (I1bar - 3) + c01 (I2bar - 3) + c20 (I1bar - 3)^2
Small-strain shear moduli: mu and 2 (c10 + c01).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lambdamuscle.materials.base import MaterialError, UncoupledMaterial


@dataclass
class NeoHookean(UncoupledMaterial):
    """W_dev = mu/2 (I1bar - 3), U(J) per ``volumetric``."""

    name: ClassVar[str] = "neo-hookean"
    positive: ClassVar[tuple[str, ...]] = ("mu", "kappa")

    mu: float
    kappa: float
    volumetric: str = "log"

    def shear_modulus(self) -> float:
        return self.mu

    def deviatoric_energy(self, kin, c):
        return 0.5 * c["mu"] * (kin.I1bar - 3.0)


@dataclass
class MooneyRivlin(UncoupledMaterial):
    """W_dev = c10 (I1bar-3) + c01 (I2bar-3) + c20 (I1bar-3)^2, U(J) per ``volumetric``."""

    name: ClassVar[str] = "mooney-rivlin"
    positive: ClassVar[tuple[str, ...]] = ("kappa",)
    nonnegative: ClassVar[tuple[str, ...]] = ("c20",)

    c10: float
    kappa: float
    c01: float = 0.0
    c20: float = 0.0
    volumetric: str = "log"

    def _validate(self) -> None:
        if self.c10 + self.c01 <= 0.0:
            raise MaterialError(
                f"mooney-rivlin: c10 + c01 = {self.c10 + self.c01:g} must be > 0 "
                "(the small-strain shear modulus is 2 (c10 + c01))"
            )

    def shear_modulus(self) -> float:
        return 2.0 * (self.c10 + self.c01)

    def deviatoric_energy(self, kin, c):
        i1 = kin.I1bar - 3.0
        return c["c10"] * i1 + c["c01"] * (kin.I2bar - 3.0) + c["c20"] * i1**2
