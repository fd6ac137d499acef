"""Homogeneous deformations with the fibres along x (e1): uniaxial, equibiaxial, simple shear.

Conventions (what the FE side must match):

* ``stretch`` is the prescribed stretch along x (the fibre direction), F11 = stretch.
* ``sigma11`` is the Cauchy (true) stress, ``P11`` the first Piola-Kirchhoff (nominal) stress
  P = J sigma F^{-T}, i.e. the x-force divided by the *reference* area: for F = diag(l, t2, t3),
  P11 = t2 t3 sigma11.
* Lateral stretches come from traction-free lateral faces (sigma22 = sigma33 = 0 in uniaxial,
  sigma33 = 0 in equibiaxial), solved on the log-stretch with ``scipy.optimize.brentq``.
* Scalars in give floats out; a sequence of stretches gives arrays (tensors shaped (n, 3, 3)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from . import fibres
from .constitutive import cauchy_stress, first_piola
from .params import as_params, canonical_law

__all__ = [
    "BiaxialResult",
    "ShearResult",
    "UniaxialResult",
    "equibiaxial",
    "simple_shear",
    "uniaxial",
    "uniaxial_incompressible",
]

E1 = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class UniaxialResult:
    stretch: float | np.ndarray
    lateral: float | np.ndarray  # t2 = t3
    J: float | np.ndarray
    P11: float | np.ndarray
    sigma11: float | np.ndarray
    sigma: np.ndarray  # full Cauchy stress (3, 3) or (n, 3, 3)
    P: np.ndarray  # full first Piola stress


@dataclass(frozen=True)
class BiaxialResult:
    stretch: float | np.ndarray  # F11 = F22
    lateral: float | np.ndarray  # F33
    J: float | np.ndarray
    P11: float | np.ndarray
    sigma11: float | np.ndarray
    P22: float | np.ndarray  # differs from P11 for fibre laws (fibres along x)
    sigma22: float | np.ndarray
    sigma: np.ndarray
    P: np.ndarray


@dataclass(frozen=True)
class ShearResult:
    gamma: float | np.ndarray
    F: np.ndarray
    J: float | np.ndarray
    sigma: np.ndarray
    P: np.ndarray


def _solve_log_stretch(resid, u0, *, what):
    """Root of resid(u) nearest to u0: bracket by outward doubling, then brentq."""
    r0 = resid(u0)
    if r0 == 0.0:
        return u0
    d = 1e-3
    for _ in range(40):
        for u in (u0 - d, u0 + d):
            r = resid(u)
            if r == 0.0:
                return u
            if np.sign(r) != np.sign(r0):
                lo, hi = sorted((u0, u))
                return optimize.brentq(
                    resid, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=500
                )
        d *= 2.0
    raise RuntimeError(f"could not bracket the {what} traction-free condition")


def _loop(values, fn):
    arr = np.asarray(values, dtype=float)
    outs = [fn(float(v)) for v in arr.reshape(-1)]
    return arr, outs


def _pack(cls, arr, outs, names):
    if arr.ndim == 0:
        return cls(**dict(zip(names, outs[0], strict=True)))
    cols = list(zip(*outs, strict=True))
    data = {}
    for name, col in zip(names, cols, strict=True):
        a = np.asarray(col)
        data[name] = a.reshape(arr.shape + a.shape[1:])
    return cls(**data)


def uniaxial(law, params, stretch, volumetric="log", extra_fibre_stress=None):
    """F = diag(l, t, t), fibres along x, t from sigma22 = sigma33 = 0; optionally with an
    added fibre traction ``extra_fibre_stress(lam_bar)`` (an active law)."""
    key = canonical_law(law)
    p = as_params(key, params)

    def one(lam):
        if lam <= 0.0:
            raise ValueError("stretch must be positive")

        def resid(u):
            t = math.exp(u)
            return cauchy_stress(key, p, np.diag([lam, t, t]), E1, volumetric,
                                 extra_fibre_stress)[1, 1]

        t = math.exp(_solve_log_stretch(resid, -0.5 * math.log(lam), what="uniaxial lateral"))
        F = np.diag([lam, t, t])
        s = cauchy_stress(key, p, F, E1, volumetric, extra_fibre_stress)
        P = first_piola(key, p, F, E1, volumetric, extra_fibre_stress)
        return lam, t, lam * t * t, P[0, 0], s[0, 0], s, P

    arr, outs = _loop(stretch, one)
    return _pack(
        UniaxialResult, arr, outs, ("stretch", "lateral", "J", "P11", "sigma11", "sigma", "P")
    )


def equibiaxial(law, params, stretch, volumetric="log"):
    """F = diag(l, l, t), fibres along x, t from sigma33 = 0."""
    key = canonical_law(law)
    p = as_params(key, params)

    def one(lam):
        if lam <= 0.0:
            raise ValueError("stretch must be positive")

        def resid(u):
            return cauchy_stress(key, p, np.diag([lam, lam, math.exp(u)]), E1, volumetric)[2, 2]

        t = math.exp(_solve_log_stretch(resid, -2.0 * math.log(lam), what="equibiaxial"))
        F = np.diag([lam, lam, t])
        s = cauchy_stress(key, p, F, E1, volumetric)
        P = first_piola(key, p, F, E1, volumetric)
        return lam, t, lam * lam * t, P[0, 0], s[0, 0], P[1, 1], s[1, 1], s, P

    arr, outs = _loop(stretch, one)
    return _pack(
        BiaxialResult,
        arr,
        outs,
        ("stretch", "lateral", "J", "P11", "sigma11", "P22", "sigma22", "sigma", "P"),
    )


def simple_shear(law, params, gamma, a0=E1, volumetric="log"):
    """F = [[1, gamma, 0], [0, 1, 0], [0, 0, 1]] (J = 1, no solve); full sigma and P."""
    key = canonical_law(law)
    p = as_params(key, params)
    g = np.asarray(gamma, dtype=float)
    F = np.broadcast_to(np.eye(3), (*g.shape, 3, 3)).copy()
    F[..., 0, 1] = g
    sigma = cauchy_stress(key, p, F, a0, volumetric)
    P = first_piola(key, p, F, a0, volumetric)
    J = np.ones_like(g) if g.ndim else 1.0
    return ShearResult(gamma if g.ndim == 0 else g, F, J, sigma, P)


def uniaxial_incompressible(law, params, stretch):
    """Exact incompressible uniaxial response along the fibres (x), lateral stretch l^{-1/2}.

    Incompressible: sigma = 2 F dW/dC F^T - q I with q from sigma22 = 0, so
    sigma11 = 2 (T11 - T22), T = F dW/dC F^T at C = diag(l^2, 1/l, 1/l):

    * neo-Hookean:      sigma11 = mu (l^2 - 1/l)                   (P11 = mu (l - l^-2))
    * Mooney-Rivlin:    sigma11 = 2 (l^2 - 1/l) (W1 + c01/l),  W1 = c10 + 2 c20 (I1 - 3)
    * trans-iso MR:     sigma11 = 2 (l^2 - 1/l) (c1 + c2/l) + sn(l)
    * Blemker (FEBio):  sigma11 = (9/2) g3 ln(l) + l s~(l)   (B1 = 0 and omega = 1 on this path,
                        so g1 and g2 give no stress here)

    ``params`` need not contain ``kappa``.  P11 = sigma11 / l, J = 1.
    """
    key = canonical_law(law)
    p = as_params(key, params, need_kappa=False)
    lam = np.asarray(stretch, dtype=float)
    if np.any(lam <= 0.0):
        raise ValueError("stretch must be positive")
    d = lam**2 - 1.0 / lam
    if key == "neo-hookean":
        s11 = p.mu * d
    elif key == "mooney-rivlin":
        I1 = lam**2 + 2.0 / lam
        s11 = 2.0 * d * (p.c10 + 2.0 * p.c20 * (I1 - 3.0) + p.c01 / lam)
    elif key == "trans-iso-mooney-rivlin":
        sn = np.asarray(fibres.transiso_fibre_stress(lam, p.c3, p.c4, p.c5, p.lam_max))
        s11 = 2.0 * d * (p.c1 + p.c2 / lam) + sn
    else:
        s_f = np.asarray(fibres.blemker_fibre_stress(lam, p))
        s11 = 4.5 * p.g3 * np.log(lam) + lam * s_f
    lateral = lam**-0.5
    s11 = np.asarray(s11, dtype=float)
    sigma = np.zeros((*lam.shape, 3, 3))
    sigma[..., 0, 0] = s11
    P = sigma.copy()
    P[..., 0, 0] = s11 / lam

    def out(x):
        x = np.asarray(x, dtype=float)
        return float(x) if x.ndim == 0 else x

    return UniaxialResult(
        out(lam), out(lateral), out(np.ones_like(lam)), out(s11 / lam), out(s11), sigma, P
    )
