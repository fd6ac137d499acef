"""Parameters of the active muscle laws (shared by the 3D muscles and their 1D twins)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from lambdamuscle.muscle.protocol import ActiveLaw
from lambdamuscle.muscle.signals import as_signal

#: c = 0.112 /mm of the jaw and tongue literature, in 1/m
C_LITERATURE = 112.0


class MuscleParameterError(ValueError):
    """A muscle-law parameter is missing, of the wrong type or out of range."""


def _check_number(law: str, name: str, value, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MuscleParameterError(f"{law}: {name} = {value!r} must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise MuscleParameterError(f"{law}: {name} = {value} must be finite")
    if positive and value <= 0.0:
        raise MuscleParameterError(f"{law}: {name} = {value:g} must be > 0")
    if nonneg and value < 0.0:
        raise MuscleParameterError(f"{law}: {name} = {value:g} must be >= 0")
    return value


@dataclass
class DFMParams(ActiveLaw):
    """Distributed Feldman Model. ``k`` = l0/lc (dimensionless); or give ``c`` (1/m) with
    ``l0`` (m) and k = c l0. ``lambda_star``: the central command (a number, a table, a CSV
    file, a function of t). ``delay`` d (s) of the stretch reflex; ``command_delay`` d_c (s)
    of the command (None: the same d, so a step of lambda* acts d later); ``reflex_damping``
mu (s), the weight of the stretch rate in A = [lam(t-d) - lambda* + mu dlam/dt(t-d)]^+;
    ``tau`` (s) first-order force development (0: none); ``cap`` 'hill' (smooth min with the
    maximum voluntary stress), 'hard' (min) or 'none'."""

    sigma_max: float
    lambda_star: Any = 1.0
    k: float | None = None
    c: float | None = None
    l0: float | None = None
    reflex_damping: float = 0.0
    delay: float = 0.0
    command_delay: float | None = None
    tau: float = 0.0
    cap: str = "hill"
    cap_sharpness: float = 16.0
    lofl: float = 1.0
    force_length: str = "blemker"
    gamma: float = 0.45
    name: str = "dfm"
    signal: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        law = "dfm"
        self.sigma_max = _check_number(law, "sigma_max", self.sigma_max, positive=True)
        if self.k is None:
            if self.c is None or self.l0 is None:
                raise MuscleParameterError(
                    "dfm: give k = l0/lc, or both c (1/m; 112 /m in the jaw and tongue "
                    "literature) and l0 (m)")
            self.c = _check_number(law, "c", self.c, positive=True)
            self.l0 = _check_number(law, "l0", self.l0, positive=True)
            self.k = self.c * self.l0
        else:
            if self.c is not None or self.l0 is not None:
                raise MuscleParameterError("dfm: give either k or (c, l0), not both")
            self.k = _check_number(law, "k", self.k, positive=True)
        self.reflex_damping = _check_number(law, "reflex_damping", self.reflex_damping,
                                            nonneg=True)
        self.delay = _check_number(law, "delay", self.delay, nonneg=True)
        if self.command_delay is None:
            self.command_delay = self.delay
        self.command_delay = _check_number(law, "command_delay", self.command_delay,
                                           nonneg=True)
        self.tau = _check_number(law, "tau", self.tau, nonneg=True)
        self.lofl = _check_number(law, "lofl", self.lofl, positive=True)
        self.cap_sharpness = _check_number(law, "cap_sharpness", self.cap_sharpness,
                                           positive=True)
        if self.cap not in ("hill", "hard", "none"):
            raise MuscleParameterError(f"dfm: cap = {self.cap!r}; allowed 'hill', 'hard', "
                                       "'none'")
        if self.force_length not in ("blemker", "gaussian"):
            raise MuscleParameterError(f"dfm: force_length = {self.force_length!r}; allowed "
                                       "'blemker', 'gaussian'")
        self.signal = as_signal(self.lambda_star)

    def lambda_star_at(self, t: float) -> float:
        """The threshold acting at time t: lambda*(t - command_delay)."""
        return float(self.signal(t - self.command_delay))

    def realise(self, points):
        from lambdamuscle.muscle.fe_dfm import DFMStress

        return DFMStress(self, points)


@dataclass
class HillParams(ActiveLaw):
    """Hill-type active stress (Blemker 2005 / FEBio; Thelen 2003 f_V and activation).
    Give either ``activation`` a(t) (prescribed) or ``excitation`` u(t) (then first-order
    activation dynamics with ``tau_act``, ``tau_deact``)."""

    sigma_max: float
    activation: Any = None
    excitation: Any = None
    lofl: float = 1.0
    force_length: str = "blemker"
    gamma: float = 0.45
    force_velocity: bool = True
    vmax: float = 10.0
    af: float = 0.25
    flen: float = 1.4
    tau_act: float = 0.015
    tau_deact: float = 0.050
    name: str = "hill"
    activation_signal: Any = field(init=False, repr=False, default=None)
    excitation_signal: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        law = "hill"
        self.sigma_max = _check_number(law, "sigma_max", self.sigma_max, positive=True)
        for nm in ("lofl", "vmax", "af", "tau_act", "tau_deact"):
            setattr(self, nm, _check_number(law, nm, getattr(self, nm), positive=True))
        self.flen = _check_number(law, "flen", self.flen, positive=True)
        if self.flen <= 1.0:
            raise MuscleParameterError(f"hill: flen = {self.flen:g} must be > 1")
        if self.force_length not in ("blemker", "gaussian"):
            raise MuscleParameterError(f"hill: force_length = {self.force_length!r}; allowed "
                                       "'blemker', 'gaussian'")
        if (self.activation is None) == (self.excitation is None):
            raise MuscleParameterError("hill: give exactly one of activation a(t) or "
                                       "excitation u(t)")
        if self.activation is not None:
            self.activation_signal = as_signal(self.activation)
        else:
            self.excitation_signal = as_signal(self.excitation)

    def realise(self, points):
        from lambdamuscle.muscle.fe_hill import HillStress

        return HillStress(self, points)


def parameter_names(cls) -> list[str]:
    return [f.name for f in fields(cls) if f.init]
