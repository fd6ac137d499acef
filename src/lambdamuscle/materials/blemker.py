"""Blemker et al. (2005) skeletal muscle, as FEBio's "muscle material".

Deviatoric energy with along-fibre shear (B1) and cross-fibre shear (B2) invariants:

    B1^2 = I5bar / I4bar^2 - 1
    B2   = acosh(w),  w = (I1bar I4bar - I5bar) / (2 sqrt(I4bar))
    W_dev = g1 B1^2 + g2 B2^2 + (9/16) g3 (ln I4bar)^2 + F_fibre(lam_bar)

Fibre stress s = dF_fibre/dlam_bar (Pa), x = lam_bar / lofl:

    s = smax (f_p(lam_bar) + a f_a(x)) / lofl
    f_p = 0                                   lam_bar <= lofl
        = p1 (exp(p2 (x - 1)) - 1)            lofl < lam_bar < lam_max
        = P3 x + P4                           lam_bar >= lam_max  (C1 continuation)
          P3 = p1 p2 exp(p2 (lam_max/lofl - 1))
          P4 = p1 (exp(p2 (lam_max/lofl - 1)) - 1) - P3 lam_max/lofl
    f_a = 9 (x - 0.4)^2    0.4 < x <= 0.6
        = 1 - 4 (1 - x)^2  0.6 < x < 1.4
        = 9 (x - 1.6)^2    1.4 <= x < 1.6,   0 outside (0.4, 1.6)

so the Cauchy fibre stress is (lam_bar s / J) dev(a x a), smax a f_a x at J = 1 (FEBio).
B2^2 is evaluated from its series 2y - y^2/3 + 4y^3/45 - y^4/35 + 32y^5/1575 (y = w - 1) for
y < 1e-3: acosh is not differentiable at w = 1 but its square is.

The active part ``a f_a`` is the fibre-stress slot that the time-dependent muscle laws replace.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lambdamuscle._dolfinx import ufl
from lambdamuscle.materials.base import MaterialError, UncoupledMaterial

_SERIES_SWITCH = 1.0e-3


def acosh_squared(w):
    """acosh(w)^2 for w >= 1, smooth through w = 1 (UFL)."""
    y = w - 1.0
    series = 2.0 * y - y**2 / 3.0 + 4.0 * y**3 / 45.0 - y**4 / 35.0 + 32.0 * y**5 / 1575.0
    ws = ufl.max_value(w, 1.0 + _SERIES_SWITCH)
    exact = ufl.ln(ws + ufl.sqrt(ws**2 - 1.0)) ** 2
    return ufl.conditional(ufl.lt(y, _SERIES_SWITCH), series, exact)


def blemker_active_force_length(x):
    """Blemker's piecewise quadratic active force-length f_a(x), x = lam/lofl (UFL); the
    same law as the Hill muscle's (``muscle.laws.force_length_blemker``)."""
    from lambdamuscle.muscle.laws import force_length_blemker
    from lambdamuscle.muscle.ops import UFL

    return force_length_blemker(x, ops=UFL)


def blemker_passive_fibre(lam_bar, p1, p2, lofl, lam_max):
    """FEBio's passive fibre force f_p (dimensionless, UFL)."""
    x = lam_bar / lofl
    xm = lam_max / lofl
    P3 = p1 * p2 * ufl.exp(p2 * (xm - 1.0))
    P4 = p1 * (ufl.exp(p2 * (xm - 1.0)) - 1.0) - P3 * xm
    return ufl.conditional(
        ufl.le(lam_bar, lofl),
        0.0,
        ufl.conditional(ufl.lt(lam_bar, lam_max),
                        p1 * (ufl.exp(p2 * (x - 1.0)) - 1.0), P3 * x + P4),
    )


@dataclass
class Blemker(UncoupledMaterial):
    name: ClassVar[str] = "blemker"
    positive: ClassVar[tuple[str, ...]] = ("kappa", "lofl", "lam_max")
    nonnegative: ClassVar[tuple[str, ...]] = ("g1", "g2", "g3", "p1", "p2", "smax", "activation")
    has_fibres: ClassVar[bool] = True

    g1: float
    g2: float
    kappa: float
    p1: float = 0.05
    p2: float = 6.6
    lofl: float = 1.0
    lam_max: float = 1.4
    smax: float = 3.0e5
    activation: float = 0.0
    g3: float = 0.0
    volumetric: str = "log"

    def _validate(self) -> None:
        if self.g1 + self.g2 <= 0.0:
            raise MaterialError(f"blemker: g1 + g2 = {self.g1 + self.g2:g} must be > 0")
        if self.activation > 1.0:
            raise MaterialError(
                f"blemker: activation = {self.activation:g} must lie in [0, 1]"
            )
        if self.lam_max < self.lofl:
            raise MaterialError(
                f"blemker: lam_max = {self.lam_max:g} must be >= lofl = {self.lofl:g}"
            )

    def shear_modulus(self) -> float:
        # small-strain shear moduli: 2 g1 along the fibres, 2 g2 across them
        return 2.0 * max(self.g1, self.g2)

    def deviatoric_energy(self, kin, c):
        I4 = kin.I4bar
        B1sq = kin.I5bar / I4**2 - 1.0
        w = 0.5 * (kin.I1bar * I4 - kin.I5bar) / ufl.sqrt(I4)
        W = c["g1"] * B1sq + c["g2"] * acosh_squared(w)
        if self.g3 != 0.0:
            W = W + 9.0 / 16.0 * c["g3"] * ufl.ln(I4) ** 2
        return W

    def passive_fibre_stress(self, lam_bar, c):
        fp = blemker_passive_fibre(lam_bar, c["p1"], c["p2"], c["lofl"], c["lam_max"])
        return c["smax"] * fp / c["lofl"]

    def active_fibre_stress(self, lam_bar, c):
        """The Hill slot at constant activation: smax a f_a(lam_bar/lofl) / lofl."""
        fa = blemker_active_force_length(lam_bar / c["lofl"])
        return c["smax"] * c["activation"] * fa / c["lofl"]

    def fibre_stress(self, lam_bar, c):
        return self.passive_fibre_stress(lam_bar, c) + self.active_fibre_stress(lam_bar, c)
