"""1D (lumped) twins of the active laws: a muscle as a line of rest length L0 and reference
cross-section A0, with the same parameters (``DFMParams``, ``HillParams``) as the 3D muscles, so
a 3D result can be set against its 1D counterpart.

Stresses are fibre tractions per reference area (Pa), as in ``laws``; force = A0 (s + P(lam)),
with P an optional passive fibre-direction stress (the tissue in parallel in the 3D model).

DFM (Feldman 1986, in stretch units; lambda* acts at t - command_delay)::

    A(t) = [lam(t - d) - lambda*(t - d_c) + mu dlam/dt(t - d)]^+
    s_target = cap(sigma_max (exp(k A) - 1), sigma_max f_L(lam(t)/lofl) / lofl)
    tau ds/dt = s_target - s                      (tau = 0: s = s_target)

lam(t - d) comes from a time-stamped buffer of the stretch history (linear interpolation; the
initial stretch before the start time; dlam/dt(t - d) is the slope of that interpolant, or the
given current rate when d = 0). The stretch at the time being evaluated enters the interpolant
as a provisional last knot, so an implicit step can treat it as the unknown.

Hill (Blemker 2005 / Thelen 2003)::

    s = sigma_max a(t) f_L(x) f_V(vn) / lofl,  x = lam / lofl,
    vn = (dlam/dt / lofl) / ((0.25 + 0.75 a) vmax)       (f_V = 1 when the rate is None)

a(t) prescribed, or from the excitation u(t) by ``activation_step`` (backward Euler).

State is explicit: ``initial_state`` makes it, ``stress``/``force`` evaluate without changing it,
``advance`` evaluates and commits (t, lam) into it. States ``copy()`` and ``snapshot()`` /
``from_snapshot()`` (plain arrays, e.g. for ``np.savez``) so a run restarts bitwise-identically.

Agonist-antagonist pair (two muscles of rest length L0 in series between walls 2 L0 apart):
the junction is displaced by X = x L0, positive towards the antagonist (the agonist lengthens):
agonist stretch 1 + x, antagonist stretch 1 - x. Both pull on the junction, the agonist towards
negative X, the antagonist towards positive X; equilibrium F_ag(1 + x) = F_ant(1 - x), motion
m L0 x'' = F_ant - F_ag - b L0 x'.

Closed-form slopes (``static_stiffness``, ``pair_stiffness_closed_form``): dF/dlam = A0 (ds/dlam
+ dP/dlam) with, for the DFM, ds_raw/dlam = sigma_max k exp(k A) H(lam - lambda*) (H(0) = 1/2:
the mean of the one-sided slopes at the threshold) and the smooth cap
c(u, m) = u m / D, D = (u^n + m^n + eps^n)^(1/n) (u = s_raw / sigma_max, m = f_L / lofl):

    dc/du = (m / D) (1 - u^n / D^n),   dc/dm = (u / D) (1 - m^n / D^n),
    dm/dlam = f_L'(lam / lofl) / lofl^2;

for Hill ds/dlam = sigma_max a f_L'(x) / lofl^2 (quasi-static). The pair's joint stiffness at x is
K = dg/dX = (F_ag'(1 + x) + F_ant'(1 - x)) / L0 (N/m), X = x L0.

A muscle holding a load (``simulate_load``): one end fixed, a mass m and a dashpot b at the
other, an external force F_load(t) pulling it longer:

    m L0 lam'' + b L0 lam' = F_load(t) - F(lam, lam', t),

backward Euler like ``simulate_pair``; at rest F(lam) = F_load. For the DFM without cap the
static curve is Feldman's invariant characteristic (IC) F = A0 (sigma_max (exp(k (lam -
lambda*)) - 1) + P(lam)); ``fit_invariant_characteristic`` recovers k and lambda* from points
on it (ln(1 + s / sigma_max) = k lam - k lambda* is linear in lam where A > 0).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle.muscle import laws
from lambdamuscle.muscle.activation import a_clip, activation_step
from lambdamuscle.muscle.params import DFMParams, HillParams
from lambdamuscle.muscle.signals import feldman_rc

__all__ = [
    "CAP_EPS_REL",
    "DFMState",
    "HillState",
    "LumpedMuscle",
    "PairEquilibriumError",
    "PairResult",
    "PairState",
    "StretchHistory",
    "LoadResult",
    "feldman_force",
    "fit_invariant_characteristic",
    "force_length_slope",
    "pair_equilibrium",
    "pair_residual",
    "pair_stiffness",
    "pair_stiffness_closed_form",
    "passive_from_law",
    "rc_from_thresholds",
    "rc_pair",
    "simulate_load",
    "simulate_pair",
    "state_from_snapshot",
]

#: eps of ``smooth_cap`` relative to sigma_max (keeps 0/0 away where s = 0 and f_L = 0)
CAP_EPS_REL = 1e-9

#: open interval of x searched by ``pair_equilibrium`` (the support of Blemker's f_L)
X_RANGE = 0.6

#: half-width (in x) below which a zero of the pair force counts as one isolated point
_FLAT = 1e-9


# --------------------------------------------------------------------------------------------
# stretch history
# --------------------------------------------------------------------------------------------


@dataclass
class StretchHistory:
    """Time-stamped stretch samples; ``initial`` before ``t_start``; linear in between.

    Knots older than needed by ``keep`` (s) before the newest are dropped as the run goes."""

    initial: float
    t_start: float = 0.0
    keep: float = 0.0
    times: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.times:
            self.times = [float(self.t_start)]
            self.values = [float(self.initial)]

    # the provisional knot (t_now, lam_now) stands after the committed ones
    def _knots(self, t_now: float | None, lam_now: float | None):
        if t_now is None:
            return self.times, self.values
        last = self.times[-1]
        if t_now > last:
            return self.times + [t_now], self.values + [lam_now]
        if t_now == last:
            return self.times, self.values[:-1] + [lam_now]
        raise ValueError(f"stretch history: t = {t_now:g} is before the last committed time "
                         f"{last:g}; restart from a saved state instead of going back")

    def _segment(self, times, tq: float) -> int:
        if tq < times[0]:
            raise ValueError(f"stretch history: t = {tq:g} was dropped (oldest kept "
                             f"{times[0]:g}); raise 'keep'")
        i = bisect.bisect_right(times, tq) - 1
        return min(i, len(times) - 2)

    def value(self, tq: float, t_now: float | None = None, lam_now: float | None = None):
        if tq < self.t_start:
            return float(self.initial)
        times, values = self._knots(t_now, lam_now)
        if len(times) == 1 or tq >= times[-1]:
            return float(values[-1])
        i = self._segment(times, tq)
        t0, t1 = times[i], times[i + 1]
        w = (tq - t0) / (t1 - t0)
        return float(values[i] + w * (values[i + 1] - values[i]))

    def slope(self, tq: float, t_now: float | None = None, lam_now: float | None = None):
        """Slope of the interpolant at tq (the segment [t_i, t_i+1) holding tq; the last
        segment at the newest knot); 0 before ``t_start``."""
        if tq < self.t_start:
            return 0.0
        times, values = self._knots(t_now, lam_now)
        if len(times) == 1:
            return 0.0
        i = self._segment(times, tq)
        return float((values[i + 1] - values[i]) / (times[i + 1] - times[i]))

    def push(self, t: float, lam: float) -> None:
        t, lam = float(t), float(lam)
        if t == self.times[-1]:
            self.values[-1] = lam
        elif t > self.times[-1]:
            self.times.append(t)
            self.values.append(lam)
        else:
            raise ValueError(f"stretch history: t = {t:g} is before {self.times[-1]:g}")
        # drop knots no query can reach again (queries go to t - keep and later)
        horizon = t - self.keep
        j = bisect.bisect_right(self.times, horizon) - 1   # knot at or before the horizon
        if j > 64:
            del self.times[:j]
            del self.values[:j]

    def copy(self) -> StretchHistory:
        return StretchHistory(self.initial, self.t_start, self.keep, list(self.times),
                              list(self.values))


@dataclass
class DFMState:
    """History of the DFM twin: stretch buffer, filtered stress s (tau), last time t."""

    history: StretchHistory
    s: float
    t: float

    def copy(self) -> DFMState:
        return DFMState(self.history.copy(), self.s, self.t)

    def snapshot(self) -> dict[str, np.ndarray]:
        h = self.history
        return {"kind": np.array("dfm"), "t": np.array(self.t), "s": np.array(self.s),
                "initial": np.array(h.initial), "t_start": np.array(h.t_start),
                "keep": np.array(h.keep), "times": np.array(h.times),
                "values": np.array(h.values)}

    @classmethod
    def from_snapshot(cls, d) -> DFMState:
        h = StretchHistory(float(d["initial"]), float(d["t_start"]), float(d["keep"]),
                           [float(v) for v in d["times"]], [float(v) for v in d["values"]])
        return cls(h, float(d["s"]), float(d["t"]))


@dataclass
class HillState:
    """History of the Hill twin: activation a at the last time t."""

    a: float
    t: float

    def copy(self) -> HillState:
        return HillState(self.a, self.t)

    def snapshot(self) -> dict[str, np.ndarray]:
        return {"kind": np.array("hill"), "a": np.array(self.a), "t": np.array(self.t)}

    @classmethod
    def from_snapshot(cls, d) -> HillState:
        return cls(float(d["a"]), float(d["t"]))


def state_from_snapshot(d) -> DFMState | HillState:
    kind = str(np.asarray(d["kind"]))
    if kind == "dfm":
        return DFMState.from_snapshot(d)
    if kind == "hill":
        return HillState.from_snapshot(d)
    raise ValueError(f"unknown muscle state kind {kind!r}")


# --------------------------------------------------------------------------------------------
# the lumped muscle
# --------------------------------------------------------------------------------------------


def _passive_slope(law: str, params) -> Callable[[float], float] | None:
    """dP11/dlam in closed form for the isotropic laws (None for the others):

    neo-Hookean P = mu (l - l^-2):                dP = mu (1 + 2 l^-3)
    Mooney-Rivlin P = 2 (l - l^-2) (W1 + c01 / l), W1 = c10 + 2 c20 (I1 - 3), I1 = l^2 + 2/l:
        dP = 2 (1 + 2 l^-3) (W1 + c01 / l) + 2 (l - l^-2) (4 c20 (l - l^-2) - c01 / l^2)
    """
    from lambdamuscle.analytic.params import as_params, canonical_law

    key = canonical_law(law)
    p = as_params(key, params, need_kappa=False)
    if key == "neo-hookean":
        def dP(stretch):
            lam = np.asarray(stretch, dtype=float)
            return p.mu * (1.0 + 2.0 * lam**-3)
    elif key == "mooney-rivlin":
        def dP(stretch):
            lam = np.asarray(stretch, dtype=float)
            W1 = p.c10 + 2.0 * p.c20 * (lam**2 + 2.0 / lam - 3.0)
            d = lam - lam**-2
            return (2.0 * (1.0 + 2.0 * lam**-3) * (W1 + p.c01 / lam)
                    + 2.0 * d * (4.0 * p.c20 * d - p.c01 / lam**2))
    else:
        return None
    return dP


def passive_from_law(law: str, params) -> Callable[[float], float]:
    """P(stretch) = first Piola P11 of ``law`` in incompressible uniaxial tension along the
    fibres (``lambdamuscle.analytic.uniaxial_incompressible``), in Pa. For the isotropic laws
    the returned function carries its closed-form slope as ``P.derivative`` (used by
    ``LumpedMuscle.static_stiffness``)."""
    from lambdamuscle.analytic import uniaxial_incompressible

    def P(stretch):
        return uniaxial_incompressible(law, params, stretch).P11

    P.__name__ = f"P11[{law}]"
    P.derivative = _passive_slope(law, params)
    return P


def force_length_slope(x, kind: str = "blemker", gamma: float = 0.45):
    """df_L/dx of ``laws.force_length`` (Blemker: 18 (x - 0.4) on (0.4, 0.6], 8 (1 - x) on
    (0.6, 1.4), 18 (x - 1.6) on [1.4, 1.6), 0 outside; Gaussian: -2 (x - 1) / gamma f_L)."""
    x = np.asarray(x, dtype=float)
    if kind == "blemker":
        out = np.where(x <= 0.4, 0.0,
                       np.where(x <= 0.6, 18.0 * (x - 0.4),
                                np.where(x < 1.4, 8.0 * (1.0 - x),
                                         np.where(x < 1.6, 18.0 * (x - 1.6), 0.0))))
    elif kind == "gaussian":
        out = -2.0 * (x - 1.0) / gamma * np.exp(-((x - 1.0) ** 2) / gamma)
    else:
        raise ValueError(f"force_length = {kind!r}: allowed 'blemker', 'gaussian'")
    return float(out) if out.ndim == 0 else out


class LumpedMuscle:
    """A 1D muscle of rest length ``L0`` (m) and reference area ``area`` (m^2) with the active
    law of ``params`` (``DFMParams`` or ``HillParams``) and an optional passive stress
    ``passive(stretch)`` (Pa) in parallel."""

    def __init__(self, params: DFMParams | HillParams, L0: float, area: float = 1.0,
                 passive: Callable[[float], float] | None = None) -> None:
        if not isinstance(params, DFMParams | HillParams):
            raise TypeError(f"params must be DFMParams or HillParams, got {type(params).__name__}")
        if not (float(L0) > 0.0 and math.isfinite(float(L0))):
            raise ValueError(f"L0 = {L0!r} must be a positive length (m)")
        if not (float(area) > 0.0 and math.isfinite(float(area))):
            raise ValueError(f"area = {area!r} must be a positive area (m^2)")
        if passive is not None and not callable(passive):
            raise TypeError("passive must be a callable P(stretch) -> Pa, or None")
        self.params = params
        self.L0 = float(L0)
        self.area = float(area)
        self.passive = passive

    @property
    def is_dfm(self) -> bool:
        return isinstance(self.params, DFMParams)

    def __repr__(self) -> str:
        return (f"LumpedMuscle({type(self.params).__name__} {self.params.name!r}, "
                f"L0={self.L0:g}, area={self.area:g}, passive={self.passive is not None})")

    # ---- state ----------------------------------------------------------------------------
    def initial_state(self, stretch0: float = 1.0, t0: float = 0.0, *, s0: float | None = None,
                      a0: float | None = None) -> DFMState | HillState:
        """At rest at ``stretch0`` for all t < t0. DFM: the filtered stress starts at its
        steady value (or ``s0``); Hill: a starts at a(t0) or u(t0) (or ``a0``)."""
        p = self.params
        if self.is_dfm:
            hist = StretchHistory(float(stretch0), float(t0), keep=p.delay)
            s = self.static_stress(stretch0, t0) if s0 is None else float(s0)
            return DFMState(hist, float(s), float(t0))
        if a0 is None:
            a0 = self._prescribed_activation(t0) if p.activation is not None else a_clip(
                float(p.excitation_signal(t0)))
        return HillState(float(a0), float(t0))

    # ---- DFM --------------------------------------------------------------------------------
    def _cap(self, s_raw, stretch):
        p = self.params
        if p.cap == "none":
            return s_raw
        mvc = laws.mvc_stress(stretch, p.sigma_max, p.lofl, p.force_length, p.gamma)
        if p.cap == "hard":
            return np.minimum(s_raw, mvc)
        # smooth_cap is homogeneous of degree 1: evaluate it on stresses / sigma_max (no
        # overflow of s^n for large exp(k A))
        sm = p.sigma_max
        return sm * laws.smooth_cap(s_raw / sm, mvc / sm, p.cap_sharpness, CAP_EPS_REL)

    def drive(self, stretch: float, stretch_rate: float | None, t: float,
              state: DFMState) -> float:
        """DFM activation A(t) (stretch units) with (t, stretch) as the newest knot."""
        p = self._need_dfm()
        d = p.delay
        if d == 0.0:
            lam_d = float(stretch)
            rate_d = 0.0 if stretch_rate is None else float(stretch_rate)
        else:
            lam_d = state.history.value(t - d, t, float(stretch))
            rate_d = state.history.slope(t - d, t, float(stretch))
        return float(laws.dfm_activation(lam_d, p.lambda_star_at(t), rate_d, p.reflex_damping))

    def _dfm_stress(self, stretch, stretch_rate, t, state: DFMState) -> float:
        p = self.params
        if t < state.t:
            raise ValueError(f"t = {t:g} is before the state's time {state.t:g}")
        A = self.drive(stretch, stretch_rate, t, state)
        target = float(self._cap(laws.dfm_raw_stress(A, p.sigma_max, p.k), float(stretch)))
        if p.tau == 0.0:
            return target
        r = (t - state.t) / p.tau          # backward Euler of tau ds/dt = target - s
        return (state.s + r * target) / (1.0 + r)

    # ---- Hill -------------------------------------------------------------------------------
    def _prescribed_activation(self, t: float) -> float:
        a = float(self.params.activation_signal(t))
        if not 0.0 <= a <= 1.0:
            raise ValueError(f"hill: activation a({t:g}) = {a:g} is outside [0, 1]")
        return a

    def activation_at(self, t: float, state: HillState) -> float:
        """a(t): prescribed, or one backward-Euler step of Thelen's dynamics from the state."""
        p = self._need_hill()
        if p.activation is not None:
            return self._prescribed_activation(t)
        if t < state.t:
            raise ValueError(f"t = {t:g} is before the state's time {state.t:g}")
        return activation_step(state.a, float(p.excitation_signal(t)), t - state.t,
                               p.tau_act, p.tau_deact)

    def _hill_stress(self, stretch, stretch_rate, a) -> float:
        p = self.params
        fv = 1.0
        if p.force_velocity and stretch_rate is not None:
            vn = (float(stretch_rate) / p.lofl) / ((0.25 + 0.75 * a) * p.vmax)
            fv = float(laws.force_velocity_thelen(vn, p.af, p.flen))
        return float(laws.hill_stress(float(stretch), a, p.sigma_max, p.lofl, fv, p.force_length,
                                      p.gamma))

    # ---- public evaluation ------------------------------------------------------------------
    def stress(self, stretch: float, stretch_rate: float | None, t: float,
               state: DFMState | HillState) -> float:
        """Active fibre stress (Pa) at time t; the state is not changed."""
        if self.is_dfm:
            return self._dfm_stress(stretch, stretch_rate, t, state)
        return self._hill_stress(stretch, stretch_rate, self.activation_at(t, state))

    def advance(self, stretch: float, stretch_rate: float | None, t: float,
                state: DFMState | HillState) -> float:
        """``stress`` at t, then commit (t, stretch) into ``state`` (in place)."""
        if self.is_dfm:
            s = self._dfm_stress(stretch, stretch_rate, t, state)
            state.history.push(t, float(stretch))
            state.s = float(s)
        else:
            a = self.activation_at(t, state)
            s = self._hill_stress(stretch, stretch_rate, a)
            state.a = float(a)
        state.t = float(t)
        return s

    def passive_stress(self, stretch):
        if self.passive is None:
            return 0.0 * np.asarray(stretch, dtype=float) if np.ndim(stretch) else 0.0
        return self.passive(stretch)

    def force(self, stretch: float, stretch_rate: float | None, t: float,
              state: DFMState | HillState) -> float:
        """A0 (active + passive stress) in N; the state is not changed."""
        return self.area * (self.stress(stretch, stretch_rate, t, state)
                            + float(self.passive_stress(stretch)))

    def static_stress(self, stretch, t: float = 0.0):
        """Quasi-static active stress (Pa): constant stretch for all time, no velocity, force
        development and activation dynamics at steady state (a = u(t) for an excitation)."""
        p = self.params
        lam = np.asarray(stretch, dtype=float)
        if self.is_dfm:
            A = laws.dfm_activation(lam, p.lambda_star_at(t))
            out = self._cap(laws.dfm_raw_stress(A, p.sigma_max, p.k), lam)
        else:
            if p.activation is not None:
                a = self._prescribed_activation(t)
            else:
                a = a_clip(float(p.excitation_signal(t)))
            out = laws.hill_stress(lam, a, p.sigma_max, p.lofl, 1.0, p.force_length, p.gamma)
        out = np.asarray(out, dtype=float)
        return float(out) if out.ndim == 0 else out

    def static_force(self, stretch, t: float = 0.0):
        """A0 (static_stress + passive) in N."""
        out = self.area * (np.asarray(self.static_stress(stretch, t))
                           + np.asarray(self.passive_stress(stretch)))
        return float(out) if np.ndim(out) == 0 else out

    def static_activation(self, t: float = 0.0) -> float:
        """Hill: the activation a(t) of the quasi-static law (prescribed, or u(t))."""
        p = self._need_hill()
        if p.activation is not None:
            return self._prescribed_activation(t)
        return a_clip(float(p.excitation_signal(t)))

    def static_stress_slope(self, stretch, t: float = 0.0):
        """d(static_stress)/dlam (Pa) in closed form (module docstring)."""
        p = self.params
        lam = np.asarray(stretch, dtype=float)
        fl_slope = force_length_slope(lam / p.lofl, p.force_length, p.gamma) / p.lofl**2
        if not self.is_dfm:
            out = p.sigma_max * self.static_activation(t) * np.asarray(fl_slope)
            return float(out) if out.ndim == 0 else out
        above = lam - p.lambda_star_at(t)
        A = np.maximum(above, 0.0)
        u = np.exp(p.k * A) - 1.0                                  # s_raw / sigma_max
        # at the threshold the one-sided slopes are 0 and k: their mean (a central difference)
        du = p.k * np.exp(p.k * A) * np.where(above > 0.0, 1.0, np.where(above == 0.0, 0.5,
                                                                          0.0))
        if p.cap == "none":
            out = p.sigma_max * du
        else:
            m = np.asarray(laws.force_length(lam / p.lofl, p.force_length, p.gamma)) / p.lofl
            dm = np.asarray(fl_slope)
            if p.cap == "hard":
                out = p.sigma_max * np.where(u <= m, du, dm)
            else:
                n = p.cap_sharpness
                D = (u**n + m**n + CAP_EPS_REL**n) ** (1.0 / n)
                out = p.sigma_max * ((m / D) * (1.0 - (u / D) ** n) * du
                                     + (u / D) * (1.0 - (m / D) ** n) * dm)
        out = np.asarray(out, dtype=float)
        return float(out) if out.ndim == 0 else out

    def passive_slope(self, stretch):
        """dP/dlam (Pa) in closed form (0 without passive); a passive function without a
        ``derivative`` attribute is refused."""
        if self.passive is None:
            return 0.0 * np.asarray(stretch, dtype=float) if np.ndim(stretch) else 0.0
        d = getattr(self.passive, "derivative", None)
        if d is None:
            raise ValueError(f"passive {getattr(self.passive, '__name__', self.passive)!r} has "
                             "no closed-form slope: give it a 'derivative' attribute "
                             "(passive_from_law does for neo-hookean and mooney-rivlin)")
        return d(stretch)

    def static_stiffness(self, stretch, t: float = 0.0):
        """dF/dlam = A0 (d static_stress/dlam + dP/dlam) in N per unit stretch (closed form;
        divide by L0 for N/m)."""
        out = self.area * (np.asarray(self.static_stress_slope(stretch, t))
                           + np.asarray(self.passive_slope(stretch)))
        return float(out) if np.ndim(out) == 0 else out

    def static_stretch(self, force: float, t: float = 0.0, lo: float = 0.45,
                       hi: float = 1.55) -> float:
        """The stretch in [lo, hi] at which static_force = ``force`` (N), by Brent's method on
        a bracket found by sampling; the root nearest 1 where there are several. Raises
        ValueError naming the force when the muscle cannot hold it there."""
        from scipy.optimize import brentq

        f = float(force)
        lams = np.linspace(lo, hi, 2001)
        g = np.asarray(self.static_force(lams, t)) - f
        idx = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0.0)
        if len(idx) == 0:
            raise ValueError(f"static_stretch: force = {f:g} N is outside what "
                             f"{self.params.name!r} holds on [{lo:g}, {hi:g}] (from "
                             f"{np.min(g) + f:.4g} to {np.max(g) + f:.4g} N)")
        roots = []
        for i in idx:
            if g[i] == 0.0:
                roots.append(float(lams[i]))
            elif g[i + 1] != 0.0:
                roots.append(float(brentq(lambda x: self.static_force(x, t) - f, lams[i],
                                          lams[i + 1], xtol=1e-15,
                                          rtol=4.0 * np.finfo(float).eps, maxiter=200)))
        return min(roots, key=lambda r: abs(r - 1.0))

    def _need_dfm(self) -> DFMParams:
        if not self.is_dfm:
            raise TypeError("this is a Hill muscle; the DFM drive A is not defined")
        return self.params

    def _need_hill(self) -> HillParams:
        if self.is_dfm:
            raise TypeError("this is a DFM muscle; it has no Hill activation")
        return self.params


# --------------------------------------------------------------------------------------------
# Feldman's original form and the R, C commands
# --------------------------------------------------------------------------------------------


def feldman_force(l, l_delayed, ldot_delayed, lam, rho, c, mu):
    """Feldman's force M = rho (exp(c A) - 1), A = [l(t - d) - lam + mu l'(t - d)]^+, lengths in
    m, c in 1/m, rho in N, mu in s. ``l_delayed = None``: no delay (l(t - d) = l and
    ``ldot_delayed`` is l'(t)). Equal to the stretch form with k = c l0, lambda* = lam / l0,
    sigma_max = rho / A0."""
    ld = np.asarray(l if l_delayed is None else l_delayed, dtype=float)
    ldot = np.asarray(0.0 if ldot_delayed is None else ldot_delayed, dtype=float)
    A = np.maximum(ld - lam + mu * ldot, 0.0)
    out = rho * (np.exp(c * A) - 1.0)
    return float(out) if np.ndim(out) == 0 else out


def _with_threshold(base: DFMParams, lambda_star) -> DFMParams:
    if not isinstance(base, DFMParams):
        raise TypeError(f"rc_pair needs DFMParams, got {type(base).__name__}")
    changes = {"lambda_star": lambda_star}
    if base.c is not None and base.l0 is not None:
        changes["k"] = None          # k was derived from (c, l0): let it be derived again
    return dataclasses.replace(base, **changes)


def rc_pair(r, c, base_params_agonist: DFMParams,
            base_params_antagonist: DFMParams | None = None) -> tuple[DFMParams, DFMParams]:
    """The DFMParams of an agonist-antagonist pair under Feldman's reciprocal ``r`` and
    co-activation ``c`` commands (numbers or signals of t): lambda* = 1 + r - c (agonist) and
    1 - r - c (antagonist); every other parameter from the base records (the antagonist's
    defaults to the agonist's)."""
    if base_params_antagonist is None:
        base_params_antagonist = base_params_agonist
    ag, an = feldman_rc(r, c)
    return _with_threshold(base_params_agonist, ag), _with_threshold(base_params_antagonist, an)


def rc_from_thresholds(lambda_agonist: float, lambda_antagonist: float) -> tuple[float, float]:
    """Inverse of ``feldman_rc``: r = (l_ag - l_ant) / 2, c = 1 - (l_ag + l_ant) / 2."""
    return (0.5 * (lambda_agonist - lambda_antagonist),
            1.0 - 0.5 * (lambda_agonist + lambda_antagonist))


# --------------------------------------------------------------------------------------------
# the agonist-antagonist pair
# --------------------------------------------------------------------------------------------


class PairEquilibriumError(RuntimeError):
    """No (unique, isolated) equilibrium of the pair in the searched range."""


def _check_pair(agonist: LumpedMuscle, antagonist: LumpedMuscle) -> float:
    if agonist.L0 != antagonist.L0:
        raise ValueError(f"the pair needs equal rest lengths (agonist L0 = {agonist.L0:g}, "
                         f"antagonist L0 = {antagonist.L0:g})")
    return agonist.L0


def pair_residual(agonist: LumpedMuscle, antagonist: LumpedMuscle, x, t: float = 0.0):
    """g(x) = F_ag(1 + x) - F_ant(1 - x) (N), quasi-static; equilibrium where g = 0, the
    junction force is -g (towards +x)."""
    x = np.asarray(x, dtype=float)
    out = agonist.static_force(1.0 + x, t) - antagonist.static_force(1.0 - x, t)
    return float(out) if np.ndim(out) == 0 else out


def pair_stiffness(agonist: LumpedMuscle, antagonist: LumpedMuscle, x: float, t: float = 0.0,
                   h: float = 1e-6) -> float:
    """dg/dx at x (N per unit x; divide by L0 for N/m) by a central difference."""
    return (pair_residual(agonist, antagonist, x + h, t)
            - pair_residual(agonist, antagonist, x - h, t)) / (2.0 * h)


def pair_stiffness_closed_form(agonist: LumpedMuscle, antagonist: LumpedMuscle, x: float,
                               t: float = 0.0) -> float:
    """Joint stiffness K = dg/dX = (F_ag'(1 + x) + F_ant'(1 - x)) / L0 in N/m (closed form):
    the force needed per metre of junction displacement from the equilibrium."""
    L0 = _check_pair(agonist, antagonist)
    return float((agonist.static_stiffness(1.0 + x, t)
                  + antagonist.static_stiffness(1.0 - x, t)) / L0)


def _bisect(g, lo: float, hi: float, left_neg: bool) -> float:
    """Bisection to floating-point resolution. left_neg: keep g(lo) < 0 <= g(hi); else keep
    g(lo) <= 0 < g(hi)."""
    while True:
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            return hi if left_neg else lo
        gm = g(mid)
        if (gm < 0.0) if left_neg else (gm <= 0.0):
            lo = mid
        else:
            hi = mid


def pair_equilibrium(agonist: LumpedMuscle, antagonist: LumpedMuscle, t: float = 0.0,
                     x_guess: float = 0.0, n_scan: int = 480) -> float:
    """x with F_ag(1 + x) = F_ant(1 - x) (quasi-static forces at time t) on (-0.6, 0.6).

    g is sampled on ``n_scan`` intervals; each rise of g through 0 (a stable equilibrium: the
    junction force -g restores) is refined by Brent's method and checked to be isolated
    (g < 0 < g at x -+ 1e-9; otherwise the zero set is bisected from both sides, and an
    interval of zeros wider than 1e-9 means the equilibrium is not determined). Several stable
    equilibria: the nearest to ``x_guess``. Raises ``PairEquilibriumError`` when there is no
    isolated stable equilibrium (e.g. both muscles inactive and no passive stiffness)."""
    from scipy.optimize import brentq

    _check_pair(agonist, antagonist)

    def g(x):
        return pair_residual(agonist, antagonist, x, t)

    xs = np.linspace(-X_RANGE, X_RANGE, n_scan + 1)[1:-1]
    gs = np.asarray(g(xs), dtype=float)
    if not np.all(np.isfinite(gs)):
        bad = xs[~np.isfinite(gs)][0]
        raise PairEquilibriumError(f"the pair force is not finite at x = {bad:g}")
    scale = float(np.max(np.abs(gs)))
    if scale == 0.0:
        raise PairEquilibriumError(
            f"no equilibrium at t = {t:g}: both muscles exert no force anywhere on "
            f"(-{X_RANGE}, {X_RANGE}) (inactive and no passive stiffness), so every x balances "
            "and none is determined")
    # stable crossings: last sample with g < 0 followed (through zeros) by one with g > 0
    roots, flats = [], []
    sign = np.sign(gs)
    nz = np.flatnonzero(sign != 0.0)
    for i, j in zip(nz[:-1], nz[1:], strict=True):
        if sign[i] < 0.0 < sign[j]:
            x = float(brentq(g, xs[i], xs[j], xtol=1e-15, rtol=4.0 * np.finfo(float).eps,
                             maxiter=200))
            if g(x - _FLAT) < 0.0 < g(x + _FLAT):
                roots.append(x)
                continue
            # slow path: the extent of {g = 0} by bisection from both sides
            lo = _bisect(g, xs[i], xs[j], left_neg=True)     # first x with g >= 0
            hi = _bisect(g, xs[i], xs[j], left_neg=False)    # last x with g <= 0
            if hi - lo > _FLAT:
                flats.append((lo, hi))
            else:
                roots.append(0.5 * (lo + hi))
    if roots:
        return float(min(roots, key=lambda r: abs(r - x_guess)))
    if flats:
        a, b = flats[0]
        raise PairEquilibriumError(
            f"no isolated equilibrium at t = {t:g}: the forces balance on the whole interval "
            f"x in [{a:.6g}, {b:.6g}] (both muscles silent there and no passive stiffness)")
    if np.all(gs >= 0.0):
        who = "agonist"
    elif np.all(gs <= 0.0):
        who = "antagonist"
    else:
        who = None
    if who is not None:
        raise PairEquilibriumError(
            f"no equilibrium on (-{X_RANGE}, {X_RANGE}) at t = {t:g}: the {who} pulls at "
            f"least as hard as the other muscle everywhere (max |F_ag - F_ant| = {scale:.4g} N)")
    raise PairEquilibriumError(
        f"no stable equilibrium on (-{X_RANGE}, {X_RANGE}) at t = {t:g}: the net force only "
        "crosses zero the unstable way")


@dataclass
class PairState:
    """Restart record of ``simulate_pair``: time step index, x, x' and both muscle states."""

    step: int
    t0: float
    dt: float
    x: float
    v: float
    agonist: DFMState | HillState
    antagonist: DFMState | HillState

    @property
    def t(self) -> float:
        return self.t0 + self.step * self.dt

    def copy(self) -> PairState:
        return PairState(self.step, self.t0, self.dt, self.x, self.v, self.agonist.copy(),
                         self.antagonist.copy())


@dataclass
class PairResult:
    times: np.ndarray
    x: np.ndarray
    v: np.ndarray
    force_agonist: np.ndarray
    force_antagonist: np.ndarray
    state: PairState


def _solve_increasing(R, x_pred: float, slope_guess: float) -> float:
    """Root of R near x_pred: bracket by expansion from the predictor, then Brent."""
    from scipy.optimize import brentq

    r0 = R(x_pred)
    if r0 == 0.0:
        return x_pred
    direction = -1.0 if r0 > 0.0 else 1.0
    h = abs(r0) / slope_guess * 1.01 + 1e-14
    a, ra = x_pred, r0
    for _ in range(80):
        b = x_pred + direction * h
        rb = R(b)
        if rb == 0.0:
            return b
        if (rb > 0.0) != (ra > 0.0):
            lo, hi = (a, b) if a < b else (b, a)
            return float(brentq(R, lo, hi, xtol=1e-15, rtol=4.0 * np.finfo(float).eps,
                                maxiter=200))
        a, ra = b, rb
        h *= 2.0
    raise RuntimeError("simulate_pair: could not bracket the implicit step")


def simulate_pair(agonist: LumpedMuscle, antagonist: LumpedMuscle, mass: float, t_end: float,
                  dt: float, x0: float = 0.0, v0: float = 0.0, damping: float = 0.0,
                  restart: PairState | None = None) -> PairResult:
    """Junction motion m L0 x'' = F_ant(1 - x, -x') - F_ag(1 + x, x') - b L0 x'.

    ``mass`` m (kg) at the junction, ``damping`` b (N s/m), x0 and v0 = x'(0) (1/s) in rest
    lengths. The muscles start at rest at 1 + x0, 1 - x0 for t < 0. Scheme: backward Euler on
    (x, x') with the muscle laws at t_{n+1} (delayed stretch from the buffers, the current
    stretch as their newest knot; tau and activation dynamics backward Euler too): one scalar
    equation in x_{n+1} per step, bracketed and solved by Brent's method; then both muscle
    states are committed. First order, L-stable (numerically dissipative: use dt small
    against the oscillation period when the transient matters). ``restart``: continue from a
    ``PairResult.state`` (x0, v0 ignored; same dt), bitwise identical to an unbroken run."""
    L0 = _check_pair(agonist, antagonist)
    m, b, dt = float(mass), float(damping), float(dt)
    if not (m > 0.0 and dt > 0.0 and b >= 0.0):
        raise ValueError("simulate_pair: mass > 0, dt > 0 and damping >= 0 are required")
    if restart is None:
        state = PairState(0, 0.0, dt, float(x0), float(v0),
                          agonist.initial_state(1.0 + float(x0), 0.0),
                          antagonist.initial_state(1.0 - float(x0), 0.0))
    else:
        if restart.dt != dt:
            raise ValueError(f"restart: dt = {dt:g} differs from the saved {restart.dt:g}")
        state = restart.copy()
    n_steps = max(0, int(math.ceil((float(t_end) - state.t) / dt - 1e-9)))

    times = np.empty(n_steps + 1)
    xs, vs = np.empty(n_steps + 1), np.empty(n_steps + 1)
    f_ag, f_an = np.empty(n_steps + 1), np.empty(n_steps + 1)
    t = state.t
    times[0], xs[0], vs[0] = t, state.x, state.v
    f_ag[0] = agonist.force(1.0 + state.x, state.v, t, state.agonist)
    f_an[0] = antagonist.force(1.0 - state.x, -state.v, t, state.antagonist)
    inertia = m * L0 / dt**2 + b * L0 / dt

    for n in range(1, n_steps + 1):
        t = state.t0 + (state.step + 1) * dt
        xn, vn = state.x, state.v

        def R(x, t=t, xn=xn, vn=vn):
            v = (x - xn) / dt
            return (m * L0 * (v - vn) / dt + b * L0 * v
                    + agonist.force(1.0 + x, v, t, state.agonist)
                    - antagonist.force(1.0 - x, -v, t, state.antagonist))

        x_new = _solve_increasing(R, xn + dt * vn, inertia)
        if not abs(x_new) < 1.0:
            raise RuntimeError(f"simulate_pair: x = {x_new:g} at t = {t:g} (a muscle has "
                               "collapsed); reduce dt or add damping / passive stiffness")
        v_new = (x_new - xn) / dt
        fa = agonist.advance(1.0 + x_new, v_new, t, state.agonist)
        fn = antagonist.advance(1.0 - x_new, -v_new, t, state.antagonist)
        state.step += 1
        state.x, state.v = x_new, v_new
        times[n], xs[n], vs[n] = t, x_new, v_new
        f_ag[n] = agonist.area * (fa + float(agonist.passive_stress(1.0 + x_new)))
        f_an[n] = antagonist.area * (fn + float(antagonist.passive_stress(1.0 - x_new)))
    return PairResult(times, xs, vs, f_ag, f_an, state)



# --------------------------------------------------------------------------------------------
# a muscle holding a load
# --------------------------------------------------------------------------------------------


@dataclass
class LoadResult:
    times: np.ndarray
    stretch: np.ndarray
    rate: np.ndarray
    #: muscle force A0 (s + P) (N)
    force: np.ndarray
    #: external load F_load(t) (N)
    load: np.ndarray


def simulate_load(muscle: LumpedMuscle, mass: float, load: Callable[[float], float],
                  t_end: float, dt: float, stretch0: float, damping: float = 0.0,
                  t0: float = 0.0) -> LoadResult:
    """m L0 lam'' + b L0 lam' = F_load(t) - F(lam, lam', t) from rest at ``stretch0`` (the
    muscle at rest there for all t < t0); ``mass`` m (kg) and ``damping`` b (N s/m) at the
    free end, ``load(t)`` in N. Backward Euler on (lam, lam'), the law at t_{n+1} (one scalar
    equation per step, Brent), then the muscle state is committed."""
    m, b, dt = float(mass), float(damping), float(dt)
    if not (m > 0.0 and dt > 0.0 and b >= 0.0):
        raise ValueError("simulate_load: mass > 0, dt > 0 and damping >= 0 are required")
    L0 = muscle.L0
    state = muscle.initial_state(float(stretch0), float(t0))
    n_steps = max(0, int(math.ceil((float(t_end) - float(t0)) / dt - 1e-9)))
    times = float(t0) + dt * np.arange(n_steps + 1)
    lam, rate = np.empty(n_steps + 1), np.empty(n_steps + 1)
    force, loads = np.empty(n_steps + 1), np.empty(n_steps + 1)
    lam[0], rate[0] = float(stretch0), 0.0
    force[0] = muscle.force(lam[0], 0.0, times[0], state)
    loads[0] = float(load(times[0]))
    inertia = m * L0 / dt**2 + b * L0 / dt
    for n in range(1, n_steps + 1):
        t = float(times[n])
        ln, vn, fl = lam[n - 1], rate[n - 1], float(load(t))

        def R(x, t=t, ln=ln, vn=vn, fl=fl):
            v = (x - ln) / dt
            return m * L0 * (v - vn) / dt + b * L0 * v + muscle.force(x, v, t, state) - fl

        x = _solve_increasing(R, ln + dt * vn, inertia)
        if not 0.0 < x < 3.0:
            raise RuntimeError(f"simulate_load: stretch {x:g} at t = {t:g}; reduce dt or add "
                               "damping")
        v = (x - ln) / dt
        s = muscle.advance(x, v, t, state)
        lam[n], rate[n], loads[n] = x, v, fl
        force[n] = muscle.area * (s + float(muscle.passive_stress(x)))
    return LoadResult(times, lam, rate, force, loads)


def fit_invariant_characteristic(stretch, active_stress, sigma_max: float
                                 ) -> tuple[float, float]:
    """(k, lambda*) of s = sigma_max (exp(k (lam - lambda*)) - 1) from points (lam_i, s_i)
    with s_i > 0: the least-squares line ln(1 + s_i / sigma_max) = k lam_i - k lambda*."""
    lam = np.asarray(stretch, dtype=float)
    s = np.asarray(active_stress, dtype=float)
    if lam.shape != s.shape or lam.size < 2:
        raise ValueError("fit_invariant_characteristic: give at least two (stretch, stress) "
                         "points of the same shape")
    if np.any(s <= 0.0):
        raise ValueError(f"fit_invariant_characteristic: active stress {s.min():g} Pa <= 0: "
                         "only points above the threshold (A > 0) lie on the exponential")
    y = np.log1p(s / float(sigma_max))
    k, b = np.polyfit(lam, y, 1)
    return float(k), float(-b / k)
