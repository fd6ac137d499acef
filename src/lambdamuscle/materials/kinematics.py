"""Kinematic quantities of the uncoupled (isochoric/volumetric) split, as UFL expressions.

    F = I + Grad u,   J = det F,   C = F^T F,   Cbar = J^(-2/3) C
    I1bar = tr Cbar,  I2bar = (I1bar^2 - tr Cbar^2)/2
    lam = |F a0|,     lam_bar = J^(-1/3) lam,   I4bar = lam_bar^2,   I5bar = a0 . Cbar^2 a0

The invariants are built on five primitive invariants of F, each a ``ufl.variable``
(``Kinematics.invariants``):

    I1 = tr C = F : F,   K2 = tr C^2 = C : C,   I4 = a0 . C a0,   I5 = a0 . C^2 a0,   J

    I1bar = J^(-2/3) I1,   I2bar = (I1bar^2 - J^(-4/3) K2) / 2,
    lam_bar = J^(-1/3) sqrt(I4),   I4bar = J^(-2/3) I4,   I5bar = J^(-4/3) I5

so an energy or a fibre stress written in these quantities is a function of the five scalars,
which ``fem.variations`` differentiates in closed form. Differentiating with respect to ``F``
(``ufl.diff(W, kin.F)``) goes through the variables and gives the same stress.
"""

from __future__ import annotations

from dataclasses import dataclass

from lambdamuscle._dolfinx import ufl

#: names of the primitive invariants, in the order of ``Kinematics.invariants``
PRIMITIVE_INVARIANTS = ("I1", "K2", "I4", "I5", "J")


@dataclass
class Kinematics:
    """Invariants of a deformation gradient ``F`` (a ``ufl.variable``) and fibre ``a0``."""

    F: ufl.core.expr.Expr
    a0: ufl.core.expr.Expr | None = None

    def __post_init__(self) -> None:
        F = self.F
        self.C = F.T * F
        inv = {
            "I1": ufl.variable(ufl.inner(F, F)),
            "K2": ufl.variable(ufl.inner(self.C, self.C)),
            "J": ufl.variable(ufl.det(F)),
        }
        J = inv["J"]
        self.J = J
        self.Cbar = J ** (-2.0 / 3.0) * self.C
        self.I1bar = J ** (-2.0 / 3.0) * inv["I1"]
        self.I2bar = 0.5 * (self.I1bar**2 - J ** (-4.0 / 3.0) * inv["K2"])
        if self.a0 is not None:
            a0 = self.a0
            Ca0 = self.C * a0
            inv["I4"] = ufl.variable(ufl.dot(a0, Ca0))
            inv["I5"] = ufl.variable(ufl.dot(Ca0, Ca0))
            self.lam = ufl.sqrt(inv["I4"])
            self.lam_bar = J ** (-1.0 / 3.0) * self.lam
            self.I4bar = J ** (-2.0 / 3.0) * inv["I4"]
            self.I5bar = J ** (-4.0 / 3.0) * inv["I5"]
            #: current unit fibre direction a = F a0 / lam
            self.a = F * a0 / self.lam
        #: the primitive invariants (``ufl.variable``), by name
        self.invariants = {k: inv[k] for k in PRIMITIVE_INVARIANTS if k in inv}
