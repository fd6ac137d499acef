"""Kinematic quantities of the uncoupled (isochoric/volumetric) split, as UFL expressions.

    F = I + Grad u,   J = det F,   C = F^T F,   Cbar = J^(-2/3) C
    I1bar = tr Cbar,  I2bar = (I1bar^2 - tr Cbar^2)/2
    lam = |F a0|,     lam_bar = J^(-1/3) lam,   I4bar = lam_bar^2,   I5bar = a0 . Cbar^2 a0
"""

from __future__ import annotations

from dataclasses import dataclass

from lambdamuscle._dolfinx import ufl


@dataclass
class Kinematics:
    """Invariants of a deformation gradient ``F`` (a ``ufl.variable``) and fibre ``a0``."""

    F: ufl.core.expr.Expr
    a0: ufl.core.expr.Expr | None = None

    def __post_init__(self) -> None:
        F = self.F
        self.J = ufl.det(F)
        self.C = F.T * F
        self.Cbar = self.J ** (-2.0 / 3.0) * self.C
        self.I1bar = ufl.tr(self.Cbar)
        self.I2bar = 0.5 * (self.I1bar**2 - ufl.tr(self.Cbar * self.Cbar))
        if self.a0 is not None:
            a0 = self.a0
            self.lam = ufl.sqrt(ufl.dot(a0, self.C * a0))
            self.lam_bar = self.J ** (-1.0 / 3.0) * self.lam
            self.I4bar = self.lam_bar**2
            self.I5bar = ufl.dot(a0, self.Cbar * (self.Cbar * a0))
            #: current unit fibre direction a = F a0 / lam
            self.a = F * a0 / self.lam
