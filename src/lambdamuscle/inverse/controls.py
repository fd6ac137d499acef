"""The unknowns of an inverse: muscle commands, each with bounds.

A control theta_j moves the commands m_i of one or more muscles linearly,

    m = m0 + A (theta - theta0)

where m_i is the threshold lambda*_i of a DFM muscle or the activation a_i of a Hill muscle
(both held in the muscle's UFL constant), and m0, theta0 are their values at the start. A
muscle's own command is one control with A = 1; Feldman's pair commands (r, c) move two
thresholds: lambda*_ag = 1 + r - c, lambda*_ant = 1 - r - c (Feldman 1986).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle.muscle.params import DFMParams
from lambdamuscle.muscle.signals import as_signal

__all__ = ["CommandMap", "Control", "ControlError", "command_kind", "feldman_controls",
           "muscle_control"]


class ControlError(ValueError):
    """A control names an unknown muscle, has bounds in the wrong order or out of range."""


@dataclass
class Control:
    """One unknown: ``name``, bounds [lower, upper], and its effect on the muscle commands
    (muscle name -> dm/dtheta)."""

    name: str
    lower: float
    upper: float
    effect: dict[str, float] = field(default_factory=dict)
    #: the value at the start (None: ``value_of(commands)`` of the muscles' commands)
    initial: float | None = None
    #: the control's value given the commands (muscle name -> value)
    value_of: Callable[[dict[str, float]], float] | None = None

    def __post_init__(self) -> None:
        for nm in ("lower", "upper"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v):
                raise ControlError(f"control {self.name!r}: {nm} = {v!r} must be a number")
        if not self.lower < self.upper:
            raise ControlError(f"control {self.name!r}: bounds [{self.lower:g}, "
                               f"{self.upper:g}] must have lower < upper")
        if not self.effect:
            raise ControlError(f"control {self.name!r} moves no muscle command")


def command_kind(fe_muscle) -> str:
    """'lambda_star' (DFM) or 'activation' (Hill)."""
    return "lambda_star" if isinstance(fe_muscle.law, DFMParams) else "activation"


#: default bounds of a muscle's own command: lambda* (stretch) and a
DEFAULT_BOUNDS = {"lambda_star": (0.3, 1.5), "activation": (0.0, 1.0)}


def muscle_control(name: str, fe_muscle, lower: float | None = None,
                   upper: float | None = None) -> Control:
    """A muscle's own command as a control (default bounds: lambda* in [0.3, 1.5],
    a in [0, 1])."""
    lo, hi = DEFAULT_BOUNDS[command_kind(fe_muscle)]
    lo = lo if lower is None else lower
    hi = hi if upper is None else upper
    if command_kind(fe_muscle) == "activation" and (lo < 0.0 or hi > 1.0):
        raise ControlError(f"control {name!r}: the activation of a Hill muscle lies in "
                           f"[0, 1]; got bounds [{lo:g}, {hi:g}]")
    return Control(name, float(lo), float(hi), {name: 1.0}, value_of=lambda m: m[name])


def feldman_controls(agonist: str, antagonist: str, free=("r", "c"),
                     bounds: dict[str, tuple[float, float]] | None = None) -> list[Control]:
    """Feldman's reciprocal r and co-activation c of an agonist-antagonist pair
    (lambda*_ag = 1 + r - c, lambda*_ant = 1 - r - c); default bounds r in [-0.5, 0.5],
    c in [-0.2, 0.5]."""
    bounds = {"r": (-0.5, 0.5), "c": (-0.2, 0.5)} | (bounds or {})
    effects = {"r": {agonist: 1.0, antagonist: -1.0}, "c": {agonist: -1.0, antagonist: -1.0}}
    values = {"r": lambda m: 0.5 * (m[agonist] - m[antagonist]),
              "c": lambda m: 1.0 - 0.5 * (m[agonist] + m[antagonist])}
    out = []
    for nm in free:
        if nm not in effects:
            raise ControlError(f"pair control {nm!r}: allowed 'r', 'c'")
        out.append(Control(nm, *bounds[nm], effects[nm], value_of=values[nm]))
    return out


class CommandMap:
    """Sets the commands of the muscles that the controls move (their UFL constants, and
    constant command signals, so that ``problem.set_time`` keeps them)."""

    def __init__(self, fe_muscles: dict, controls: list[Control]):
        names = [c.name for c in controls]
        if len(set(names)) != len(names):
            raise ControlError(f"controls {names}: each control may appear once")
        self.controls = list(controls)
        used = []
        for c in controls:
            for m in c.effect:
                if m not in fe_muscles:
                    raise ControlError(f"control {c.name!r}: no muscle named {m!r} (muscles: "
                                       f"{', '.join(fe_muscles) or 'none'})")
                if m not in used:
                    used.append(m)
        self.muscles = used
        self.fe = {m: fe_muscles[m] for m in used}
        self.A = np.array([[c.effect.get(m, 0.0) for c in controls] for m in used])
        self.m0 = self.commands()
        now = dict(zip(used, self.m0, strict=True))
        self.theta0 = np.array([c.initial if c.initial is not None else c.value_of(now)
                                for c in controls], dtype=float)
        # the commands follow m0 + A (theta - theta0); an initial value off the current
        # commands moves them there
        self.m0 = self.m0 + self.A @ (self.theta0 - np.array([c.value_of(now)
                                                               for c in controls]))

    @property
    def lower(self) -> np.ndarray:
        return np.array([c.lower for c in self.controls])

    @property
    def upper(self) -> np.ndarray:
        return np.array([c.upper for c in self.controls])

    def constant(self, m: str):
        fe = self.fe[m]
        return fe.command

    def constants(self) -> list:
        return [self.constant(m) for m in self.muscles]

    def commands(self) -> np.ndarray:
        return np.array([float(self.constant(m).value) for m in self.muscles])

    def commands_at(self, theta) -> np.ndarray:
        return self.m0 + self.A @ (np.asarray(theta, float) - self.theta0)

    def set_commands(self, m) -> None:
        for name, v in zip(self.muscles, np.asarray(m, float), strict=True):
            fe = self.fe[name]
            if command_kind(fe) == "lambda_star":
                fe.law.lambda_star = float(v)
                fe.law.signal = as_signal(float(v))
                fe.command.value = float(v)
            else:
                fe.law.activation_signal = as_signal(float(v))
                fe.command.value = float(np.clip(v, 0.0, 1.0))

    def set_theta(self, theta) -> None:
        self.set_commands(self.commands_at(theta))

    def command_dict(self, theta) -> dict[str, float]:
        return {m: float(v) for m, v in zip(self.muscles, self.commands_at(theta), strict=True)}
