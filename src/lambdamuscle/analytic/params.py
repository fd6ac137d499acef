"""Material parameter records for the analytic (closed-form) oracle.

Each law has a small frozen dataclass whose field names are the project's parameter names.
Plain dicts with exactly these keys are accepted everywhere a parameter record is expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "LAWS",
    "Blemker",
    "MooneyRivlin",
    "NeoHookean",
    "TransIsoMooneyRivlin",
    "as_params",
    "canonical_law",
]


@dataclass(frozen=True)
class NeoHookean:
    """W_dev = mu/2 (I1bar - 3)."""

    mu: float
    kappa: float | None = None


@dataclass(frozen=True)
class MooneyRivlin:
    """W_dev = c10 (I1bar - 3) + c01 (I2bar - 3) + c20 (I1bar - 3)^2."""

    c10: float
    c01: float = 0.0
    c20: float = 0.0
    kappa: float | None = None


@dataclass(frozen=True)
class TransIsoMooneyRivlin:
    """Weiss et al. 1996 / FEBio "trans iso Mooney-Rivlin".

    W_dev = c1 (I1bar - 3) + c2 (I2bar - 3) + F2(lambda~), with the fibre stress
    lambda~ dF2/dlambda~ = 0 (lambda~ <= 1), c3 (exp(c4 (lambda~ - 1)) - 1) (1 < lambda~ < lam_max),
    c5 lambda~ + c6 (lambda~ >= lam_max).  c3 == 0 means: c3 := c5/c4 exp(-c4 (lam_max - 1)).
    """

    c1: float
    c2: float
    c3: float
    c4: float
    c5: float
    lam_max: float
    kappa: float | None = None


@dataclass(frozen=True)
class Blemker:
    """Blemker et al. 2005 as FEBio's "muscle material" (FEBioMech/FEMuscleMaterial.cpp)."""

    g1: float
    g2: float
    p1: float
    p2: float
    lofl: float
    lam_max: float
    smax: float
    activation: float = 0.0
    g3: float = 0.0
    kappa: float | None = None


LAWS: dict[str, type] = {
    "neo-hookean": NeoHookean,
    "mooney-rivlin": MooneyRivlin,
    "trans-iso-mooney-rivlin": TransIsoMooneyRivlin,
    "blemker": Blemker,
}


def canonical_law(law: str) -> str:
    """Normalise a law name ('Neo_Hookean' -> 'neo-hookean'); raise on unknown names."""
    key = str(law).strip().lower().replace("_", "-").replace(" ", "-")
    if key not in LAWS:
        raise ValueError(f"unknown law {law!r}; expected one of {sorted(LAWS)}")
    return key


def as_params(law: str, params: Any, *, need_kappa: bool = True):
    """Return the dataclass record for ``law`` from a dict or a record; validate values."""
    key = canonical_law(law)
    cls = LAWS[key]
    if isinstance(params, cls):
        rec = params
    elif isinstance(params, dict):
        names = {f.name for f in fields(cls)}
        unknown = set(params) - names
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} for law {key!r}")
        rec = cls(**{k: float(v) if v is not None else None for k, v in params.items()})
    else:
        raise TypeError(f"params for {key!r} must be a dict or {cls.__name__}, got {params!r}")
    for f in fields(rec):
        v = getattr(rec, f.name)
        if v is not None and not math.isfinite(v):
            raise ValueError(f"parameter {f.name} = {v} is not finite")
    if need_kappa and (rec.kappa is None or rec.kappa <= 0.0):
        raise ValueError(f"law {key!r} needs a positive bulk modulus 'kappa' (got {rec.kappa})")
    if key == "trans-iso-mooney-rivlin":
        if rec.lam_max < 1.0:
            raise ValueError("lam_max must be >= 1 (FEBio's range for this parameter)")
        if rec.c3 == 0.0 and rec.c4 == 0.0 and rec.c5 != 0.0:
            raise ValueError("c3 = 0 rule c3 = c5/c4 exp(-c4 (lam_max - 1)) needs c4 != 0")
    if key == "blemker" and rec.lofl <= 0.0:
        raise ValueError("lofl must be positive")
    return rec
