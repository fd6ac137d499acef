"""Common interface of the uncoupled hyperelastic laws, and the volumetric energies.

An uncoupled law has the strain energy per reference volume

    W(F) = W_dev(Cbar, a0) + U(J)

with the volumetric part, selected by ``volumetric``:

    "log":        U = kappa/2 (ln J)^2,   U'(J) = kappa ln(J) / J
    "quadratic":  U = kappa/2 (J - 1)^2,  U'(J) = kappa (J - 1)

The deviatoric part may hold a fibre term given through its stress
``s(lam_bar) = dW/dlam_bar``; its first Piola stress is ``s * d(lam_bar)/dF`` and its Cauchy
stress ``(lam_bar s / J) dev(a x a)`` (Weiss et al. 1996; FEBio's uncoupled fibre materials).
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
from typing import ClassVar

from lambdamuscle._dolfinx import ufl

VOLUMETRIC_LAWS = ("log", "quadratic")


class MaterialError(ValueError):
    """A material parameter is missing, of the wrong type, or out of its allowed range."""


def volumetric_energy(J, kappa, law: str = "log"):
    """U(J): kappa/2 (ln J)^2 ("log") or kappa/2 (J-1)^2 ("quadratic")."""
    if law == "log":
        return 0.5 * kappa * ufl.ln(J) ** 2
    if law == "quadratic":
        return 0.5 * kappa * (J - 1.0) ** 2
    raise MaterialError(f"volumetric = {law!r}: allowed values are {', '.join(VOLUMETRIC_LAWS)}")


def volumetric_pressure(J, kappa, law: str = "log"):
    """p = U'(J): kappa ln(J)/J ("log") or kappa (J-1) ("quadratic")."""
    if law == "log":
        return kappa * ufl.ln(J) / J
    if law == "quadratic":
        return kappa * (J - 1.0)
    raise MaterialError(f"volumetric = {law!r}: allowed values are {', '.join(VOLUMETRIC_LAWS)}")


@dataclass
class UncoupledMaterial(ABC):
    """Base of the laws. Subclasses are dataclasses whose fields are the parameters.

    Class attributes: ``name`` (the law's name in model files and on the command line),
    ``positive`` (parameters that must be > 0), ``nonnegative`` (must be >= 0),
    ``has_fibres`` (needs a fibre field).
    """

    name: ClassVar[str] = ""
    positive: ClassVar[tuple[str, ...]] = ("kappa",)
    nonnegative: ClassVar[tuple[str, ...]] = ()
    has_fibres: ClassVar[bool] = False

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "volumetric":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise MaterialError(
                    f"{self.name}: parameter {f.name} = {value!r} must be a number"
                )
            value = float(value)
            setattr(self, f.name, value)
            if not math.isfinite(value):
                raise MaterialError(f"{self.name}: parameter {f.name} = {value} must be finite")
            if f.name in self.positive and value <= 0.0:
                raise MaterialError(
                    f"{self.name}: parameter {f.name} = {value:g} must be > 0"
                )
            if f.name in self.nonnegative and value < 0.0:
                raise MaterialError(
                    f"{self.name}: parameter {f.name} = {value:g} must be >= 0"
                )
        if self.volumetric not in VOLUMETRIC_LAWS:
            raise MaterialError(
                f"{self.name}: volumetric = {self.volumetric!r}; allowed: "
                f"{', '.join(VOLUMETRIC_LAWS)}"
            )
        self._validate()
        mu0 = self.shear_modulus()
        if mu0 > 0.0 and self.kappa < 100.0 * mu0:
            warnings.warn(
                f"{self.name}: kappa = {self.kappa:g} Pa is only {self.kappa / mu0:.3g} times the "
                f"shear modulus {mu0:g} Pa; near-incompressible tissue needs kappa >~ 100-1000 "
                "times it (Poisson's ratio > 0.495)",
                stacklevel=3,
            )

    def _validate(self) -> None:  # noqa: B027 (optional hook)
        """Law-specific checks beyond signs (override)."""

    @classmethod
    def parameter_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def parameters(self) -> dict[str, float | str]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @abstractmethod
    def shear_modulus(self) -> float:
        """Small-strain shear modulus of the isotropic matrix (Pa)."""

    @abstractmethod
    def deviatoric_energy(self, kin, c):
        """W_dev as a UFL expression of the invariants in ``kin``; ``c`` maps names to UFL
        values of the parameters (constants, possibly changed between steps)."""

    def derived_constants(self) -> dict[str, float]:
        """Extra named constants computed from the parameters (override)."""
        return {}

    def fibre_stress(self, lam_bar, c):
        """s(lam_bar) = dW_fibre/dlam_bar (Pa), or None for an isotropic law."""
        return None
