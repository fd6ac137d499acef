"""The active fibre laws, written once for NumPy and UFL (``ops``).

All stresses are fibre tractions per reference area s (Pa, first Piola along the fibre); in the
FE solver they enter the fibre-stress slot as s d(lam_bar)/dF, so the Cauchy stress is
(lam_bar s / J) dev(a x a). lam is the (deviatoric) fibre stretch, x = lam / lofl.

Distributed Feldman Model (Feldman 1986; Laboissiere et al. 1996; Nazari, Perrier, Payan):

    A = [lam(t - d) - lambda*(t - d_c) + mu dlam/dt(t - d)]^+        (stretch units)
    s_DFM = sigma_max (exp(k A) - 1),   k = l0 / lc = c l0

capped by the maximum voluntary stress, the Hill law at full activation, s_MVC =
sigma_max f_L(x) / lofl, through a smooth minimum that keeps s = 0 where A = 0:

    s = s_DFM s_MVC / (s_DFM^n + s_MVC^n + eps^n)^(1/n)     (n = cap_sharpness)

Hill-type (Blemker et al. 2005 as in FEBio; Thelen 2003 force-velocity):

    s_Hill = sigma_max a(t) f_L(x) f_V(v) / lofl
    f_L Blemker:  9 (x - 0.4)^2 on (0.4, 0.6], 1 - 4 (1 - x)^2 on (0.6, 1.4), 9 (x - 1.6)^2 on
                  [1.4, 1.6), 0 outside;     Gaussian:  exp(-(x - 1)^2 / gamma)
    f_V Thelen (v = fibre velocity in optimal lengths/s, vn = v / ((0.25 + 0.75 a) vmax)):
        shortening  vn <= 0:  (1 + vn) / (1 - vn / Af), 0 below vn = -1
        lengthening vn > 0:   (flen - 1 + c vn flen) / (flen - 1 + c vn),  c = 2 + 2/Af
"""

from __future__ import annotations

from lambdamuscle.muscle.ops import NP


def force_length_blemker(x, ops=NP):
    return ops.where(
        ops.le(x, 0.4), 0.0 * x,
        ops.where(ops.le(x, 0.6), 9.0 * (x - 0.4) ** 2,
                  ops.where(ops.lt(x, 1.4), 1.0 - 4.0 * (1.0 - x) ** 2,
                            ops.where(ops.lt(x, 1.6), 9.0 * (x - 1.6) ** 2, 0.0 * x))))


def force_length_gaussian(x, gamma=0.45, ops=NP):
    return ops.exp(-((x - 1.0) ** 2) / gamma)


def force_length(x, kind: str = "blemker", gamma: float = 0.45, ops=NP):
    if kind == "blemker":
        return force_length_blemker(x, ops)
    if kind == "gaussian":
        return force_length_gaussian(x, gamma, ops)
    raise ValueError(f"force_length = {kind!r}: allowed 'blemker', 'gaussian'")


def force_velocity_thelen(v_norm, af: float = 0.25, flen: float = 1.4, ops=NP):
    """f_V of the normalised fibre velocity vn = v / ((0.25 + 0.75 a) vmax)."""
    c = 2.0 + 2.0 / af
    vs = ops.min(ops.max(v_norm, -1.0), 0.0)
    short = (1.0 + vs) / (1.0 - vs / af)
    vl = ops.max(v_norm, 0.0)
    longer = (flen - 1.0 + c * vl * flen) / (flen - 1.0 + c * vl)
    return ops.where(ops.le(v_norm, 0.0), short, longer)


def dfm_activation(lam_delayed, lam_star, lamdot_delayed=0.0, mu=0.0, ops=NP):
    """A = [lam(t-d) - lambda* + mu lamdot(t-d)]^+."""
    return ops.max(lam_delayed - lam_star + mu * lamdot_delayed, 0.0 * lam_delayed)


def dfm_raw_stress(A, sigma_max, k, ops=NP):
    """sigma_max (exp(k A) - 1)."""
    return sigma_max * (ops.exp(k * A) - 1.0)


def smooth_cap(s, s_max, n: float = 16.0, eps: float = 0.0, ops=NP):
    """Smooth min(s, s_max) for s, s_max >= 0 that is exactly 0 where s = 0:
    s s_max / (s^n + s_max^n + eps^n)^(1/n)."""
    return s * s_max / ops.pow(ops.pow(s, n) + ops.pow(s_max, n) + eps**n, 1.0 / n)


def mvc_stress(lam, sigma_max, lofl=1.0, force_length_kind="blemker", gamma=0.45, ops=NP):
    """Maximum voluntary stress: the Hill law at full activation (quasi-static)."""
    return sigma_max * force_length(lam / lofl, force_length_kind, gamma, ops) / lofl


def hill_stress(lam, activation, sigma_max, lofl=1.0, fv=1.0, force_length_kind="blemker",
                gamma=0.45, ops=NP):
    return (sigma_max * activation * force_length(lam / lofl, force_length_kind, gamma, ops)
            * fv / lofl)
