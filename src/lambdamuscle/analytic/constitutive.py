"""Closed-form stresses of the uncoupled hyperelastic laws for a given deformation gradient.

W = W_dev(Ibar1, Ibar2, Ibar4, Ibar5) + U(J), Cbar = J^{-2/3} C, Fbar = J^{-1/3} F.
With W_k = dW_dev/dIbar_k,

    dW_dev/dCbar = W1 I + W2 (Ibar1 I - Cbar) + W4 a0 x a0 + W5 (a0 x Cbar a0 + Cbar a0 x a0),

and its push-forward with Fbar (Fbar a0 = lambda~ a, Fbar Cbar a0 = lambda~ Bbar a,
Ibar4 = lambda~^2)

    T = W1 Bbar + W2 (Ibar1 Bbar - Bbar^2) + Ibar4 W4 a x a + Ibar4 W5 (a x Bbar a + Bbar a x a),
    sigma = (2/J) dev(T) + U'(J) I,        P = J sigma F^{-T}.

A fibre energy W_f(lambda~) enters as W4 = (dW_f/dlambda~) / (2 lambda~), i.e. the Cauchy fibre
stress is (lambda~ dW_f/dlambda~ / J) dev(a x a).

Everything broadcasts over leading axes of F (shape (..., 3, 3)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fibres
from .params import as_params, canonical_law

__all__ = [
    "Kinematics",
    "cauchy_stress",
    "deviatoric_energy",
    "first_piola",
    "invariant_derivatives",
    "kinematics",
    "strain_energy",
    "volumetric_energy",
    "volumetric_pressure",
]

VOLUMETRIC = ("log", "quadratic")


@dataclass(frozen=True)
class Kinematics:
    F: np.ndarray
    J: np.ndarray
    Bbar: np.ndarray  # J^{-2/3} F F^T
    Bbar2: np.ndarray
    I1: np.ndarray  # tr Cbar
    I2: np.ndarray  # (I1^2 - tr Cbar^2)/2
    I4: np.ndarray  # a0 . Cbar a0 = lambda~^2
    I5: np.ndarray  # a0 . Cbar^2 a0
    lam: np.ndarray  # lambda~ = sqrt(I4)
    a: np.ndarray  # current unit fibre F a0 / |F a0|
    Ba: np.ndarray  # Bbar a


def _unit(a0, batch_shape):
    a0 = np.asarray(a0, dtype=float)
    n = np.linalg.norm(a0, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("fibre direction a0 must be non-zero")
    return np.broadcast_to(a0 / n, (*batch_shape, 3))


def kinematics(F, a0=(1.0, 0.0, 0.0)) -> Kinematics:
    """Invariants of Cbar and the current fibre for F of shape (..., 3, 3)."""
    F = np.asarray(F, dtype=float)
    if F.shape[-2:] != (3, 3):
        raise ValueError(f"F must have shape (..., 3, 3), got {F.shape}")
    J = np.linalg.det(F)
    if np.any(J <= 0.0):
        raise ValueError("det F must be positive")
    a0 = _unit(a0, F.shape[:-2])
    Fbar = F * (J ** (-1.0 / 3.0))[..., None, None]
    Bbar = Fbar @ np.swapaxes(Fbar, -1, -2)
    Bbar2 = Bbar @ Bbar
    I1 = np.trace(Bbar, axis1=-2, axis2=-1)
    I2 = 0.5 * (I1**2 - np.trace(Bbar2, axis1=-2, axis2=-1))
    v = np.einsum("...ij,...j->...i", Fbar, a0)  # lambda~ a
    I4 = np.einsum("...i,...i->...", v, v)
    lam = np.sqrt(I4)
    a = v / lam[..., None]
    Ba = np.einsum("...ij,...j->...i", Bbar, a)
    I5 = I4 * np.einsum("...i,...i->...", a, Ba)  # |Cbar a0|^2 = v . Bbar v
    return Kinematics(F, J, Bbar, Bbar2, I1, I2, I4, I5, lam, a, Ba)


# --------------------------------------------------------------------------------------------
# deviatoric parts: invariant derivatives W1, W2, W4, W5 and energies
# --------------------------------------------------------------------------------------------
def _blemker_omega(k: Kinematics):
    return (k.I1 * k.I4 - k.I5) / (2.0 * k.lam)


def invariant_derivatives(law, params, kin: Kinematics):
    """(W1, W2, W4, W5) = dW_dev/d(Ibar1, Ibar2, Ibar4, Ibar5), hand-derived per law."""
    key = canonical_law(law)
    p = as_params(key, params, need_kappa=False)
    zero = np.zeros_like(kin.J)
    if key == "neo-hookean":
        return zero + 0.5 * p.mu, zero, zero, zero
    if key == "mooney-rivlin":
        return p.c10 + 2.0 * p.c20 * (kin.I1 - 3.0), zero + p.c01, zero, zero
    if key == "trans-iso-mooney-rivlin":
        sn = np.asarray(fibres.transiso_fibre_stress(kin.lam, p.c3, p.c4, p.c5, p.lam_max))
        # dW_f/dI4 = (dW_f/dlam) / (2 lam) = sn / (2 lam^2)
        return zero + p.c1, zero + p.c2, sn / (2.0 * kin.I4), zero
    if key == "blemker":
        I1, I4, I5, lam = kin.I1, kin.I4, kin.I5, kin.lam
        beta = np.asarray(fibres.acosh_ratio(_blemker_omega(kin)))  # d(acosh^2)/domega = 2 beta
        # B1^2 = I5/I4^2 - 1
        d4_b1 = -2.0 * p.g1 * I5 / I4**3
        d5_b1 = p.g1 / I4**2
        # B2^2 = acosh(w)^2, w = (I1 I4 - I5) / (2 sqrt(I4))
        # dw/dI1 = sqrt(I4)/2, dw/dI4 = (I1 I4 + I5)/(4 I4^{3/2}), dw/dI5 = -1/(2 sqrt(I4))
        d1_b2 = p.g2 * beta * lam
        d4_b2 = p.g2 * beta * (I1 * I4 + I5) / (2.0 * I4 * lam)
        d5_b2 = -p.g2 * beta / lam
        # FEBio's G3 term: W3 = (9/16) g3 (ln I4)^2 -> dW3/dI4 = (9/8) g3 ln(I4)/I4
        d4_g3 = 9.0 / 8.0 * p.g3 * np.log(I4) / I4
        # fibre: dW_f/dI4 = s~/(2 lam)
        s_f = np.asarray(fibres.blemker_fibre_stress(lam, p))
        d4_f = s_f / (2.0 * lam)
        return d1_b2, zero, d4_b1 + d4_b2 + d4_g3 + d4_f, d5_b1 + d5_b2
    raise AssertionError(key)  # pragma: no cover


def deviatoric_energy(law, params, kin: Kinematics):
    """W_dev(Cbar) in closed form (fibre energies zero at lambda~ = 1)."""
    key = canonical_law(law)
    p = as_params(key, params, need_kappa=False)
    if key == "neo-hookean":
        return 0.5 * p.mu * (kin.I1 - 3.0)
    if key == "mooney-rivlin":
        return p.c10 * (kin.I1 - 3.0) + p.c01 * (kin.I2 - 3.0) + p.c20 * (kin.I1 - 3.0) ** 2
    if key == "trans-iso-mooney-rivlin":
        wf = np.asarray(fibres.transiso_fibre_energy(kin.lam, p.c3, p.c4, p.c5, p.lam_max))
        return p.c1 * (kin.I1 - 3.0) + p.c2 * (kin.I2 - 3.0) + wf
    if key == "blemker":
        b1sq = kin.I5 / kin.I4**2 - 1.0
        b2sq = np.asarray(fibres.acosh_squared(_blemker_omega(kin)))
        w3 = 9.0 / 16.0 * p.g3 * np.log(kin.I4) ** 2
        wf = np.asarray(fibres.blemker_fibre_energy(kin.lam, p))
        return p.g1 * b1sq + p.g2 * b2sq + w3 + wf
    raise AssertionError(key)  # pragma: no cover


# --------------------------------------------------------------------------------------------
# volumetric part
# --------------------------------------------------------------------------------------------
def _check_vol(volumetric):
    if volumetric not in VOLUMETRIC:
        raise ValueError(f"volumetric must be one of {VOLUMETRIC}, got {volumetric!r}")


def volumetric_energy(J, kappa, volumetric="log"):
    """U(J) = kappa/2 (ln J)^2 ('log') or kappa/2 (J - 1)^2 ('quadratic')."""
    _check_vol(volumetric)
    J = np.asarray(J, dtype=float)
    if volumetric == "log":
        return 0.5 * kappa * np.log(J) ** 2
    return 0.5 * kappa * (J - 1.0) ** 2


def volumetric_pressure(J, kappa, volumetric="log"):
    """p = U'(J) = kappa ln(J)/J ('log') or kappa (J - 1) ('quadratic')."""
    _check_vol(volumetric)
    J = np.asarray(J, dtype=float)
    if volumetric == "log":
        return kappa * np.log(J) / J
    return kappa * (J - 1.0)


# --------------------------------------------------------------------------------------------
# public stresses
# --------------------------------------------------------------------------------------------
def _dev(A):
    tr = np.trace(A, axis1=-2, axis2=-1)
    return A - (tr / 3.0)[..., None, None] * np.eye(3)


def _outer(x, y):
    return np.einsum("...i,...j->...ij", x, y)


def _e(s):
    return np.asarray(s)[..., None, None]


def cauchy_stress(law, params, F, a0=(1.0, 0.0, 0.0), volumetric="log", extra_fibre_stress=None):
    """Cauchy stress sigma = (2/J) dev(T) + U'(J) I for F of shape (3, 3) or (..., 3, 3).

    ``extra_fibre_stress(lam_bar)``: an added fibre traction s (an active muscle law), with
    Cauchy stress (lam_bar s / J) dev(a x a)."""
    key = canonical_law(law)
    p = as_params(key, params)
    _check_vol(volumetric)
    k = kinematics(F, a0)
    W1, W2, W4, W5 = invariant_derivatives(key, p, k)
    T = (
        _e(W1 + W2 * k.I1) * k.Bbar
        - _e(W2) * k.Bbar2
        + _e(k.I4 * W4) * _outer(k.a, k.a)
        + _e(k.I4 * W5) * (_outer(k.a, k.Ba) + _outer(k.Ba, k.a))
    )
    if extra_fibre_stress is not None:
        s = np.asarray(extra_fibre_stress(k.lam), dtype=float)
        T = T + _e(0.5 * k.lam * s) * _outer(k.a, k.a)
    pressure = volumetric_pressure(k.J, p.kappa, volumetric)
    return _e(2.0 / k.J) * _dev(T) + _e(pressure) * np.eye(3)


def first_piola(law, params, F, a0=(1.0, 0.0, 0.0), volumetric="log", extra_fibre_stress=None):
    """First Piola-Kirchhoff stress P = J sigma F^{-T} (force per reference area)."""
    F = np.asarray(F, dtype=float)
    sigma = cauchy_stress(law, params, F, a0, volumetric, extra_fibre_stress)
    J = np.linalg.det(F)
    return J[..., None, None] * sigma @ np.swapaxes(np.linalg.inv(F), -1, -2)


def strain_energy(law, params, F, a0=(1.0, 0.0, 0.0), volumetric="log"):
    """W(F) = W_dev(Cbar) + U(J); zero at F = I (fibre energies referenced to lambda~ = 1)."""
    key = canonical_law(law)
    p = as_params(key, params)
    k = kinematics(F, a0)
    w = deviatoric_energy(key, p, k) + volumetric_energy(k.J, p.kappa, volumetric)
    return w if np.ndim(w) else float(w)
