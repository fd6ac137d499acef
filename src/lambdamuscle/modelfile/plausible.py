"""Physical plausibility of a model file, checked by ``--check`` and before every run.

Refused (a ModelFileError naming the field):

- a DFM threshold lambda*(t) <= 0, or outside [LAMBDA_STAR_MIN, LAMBDA_STAR_MAX] = [0.25, 2.5]:
  muscle fibres neither shorten to a quarter nor stretch to 2.5 times their rest length,
  so such a threshold can never be crossed (lambda* > lam for every reachable stretch: the
  muscle never acts; lambda* far below: it is always fully on);
- a Hill excitation or activation outside [0, 1] (a fraction of the maximum; never clipped).

Warned (one line naming the field, with the likely unit mistake):

- lambda* outside [0.5, 1.6], the stretches a muscle reaches in life;
- a muscle's maximum stress (sigma_max, smax; about 100-1000 kPa in muscle) or a bulk
  modulus kappa below 1 kPa, or a passive tissue modulus (mu, c1, g1, ...; from ~100 Pa in
  soft tissue) below 10 Pa: SI units are Pa, so a value meant in kPa is 1000 times too small;
- a mesh larger than 1 m (after mesh.scale): a mesh in mm read as m is 1000 times too large.

The commands are sampled at their table times and at 1001 times over [0, t_end].
"""

from __future__ import annotations

import numpy as np

from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.params import DIMENSION
from lambdamuscle.modelfile.units import UnitError, parse_quantity

__all__ = ["LAMBDA_STAR_MAX", "LAMBDA_STAR_MIN", "check_mesh_size", "check_plausible",
           "signal_range"]

LAMBDA_STAR_MIN, LAMBDA_STAR_MAX = 0.25, 2.5
LAMBDA_STAR_USUAL = (0.5, 1.6)
MIN_STRESS = 1e3    # Pa: sigma_max, smax, kappa
MIN_MODULUS = 10.0  # Pa: passive moduli
MAX_LENGTH = 1.0    # m


def signal_range(signal, t_end: float) -> tuple[float, float]:
    """(min, max) of s(t) over [0, t_end] (table points and 1001 samples)."""
    times = list(np.linspace(0.0, t_end, 1001))
    times += [t for t in getattr(signal, "times", ()) if 0.0 <= t <= t_end]
    vals = np.array([float(signal(t)) for t in times])
    return float(vals.min()), float(vals.max())


def _command_path(m) -> tuple:
    return ("muscles", m.index, "command")


def _check_muscle(model, m) -> None:
    t_end = model.spec.analysis.t_end
    lo, hi = signal_range(m.signal, t_end)
    path = _command_path(m)
    if m.command_is == "lambda_star":
        if lo <= 0.0:
            raise ModelFileError(f"the threshold lambda* reaches {lo:g}; a stretch is > 0 "
                                 f"(allowed: {LAMBDA_STAR_MIN:g} <= lambda* <= "
                                 f"{LAMBDA_STAR_MAX:g}, usually 0.5 to 1.6)", path=path)
        if lo < LAMBDA_STAR_MIN or hi > LAMBDA_STAR_MAX:
            bad = lo if lo < LAMBDA_STAR_MIN else hi
            raise ModelFileError(f"the threshold lambda* reaches {bad:g}, outside the "
                                 "stretches a muscle can reach (allowed: "
                                 f"{LAMBDA_STAR_MIN:g} <= lambda* <= {LAMBDA_STAR_MAX:g}, "
                                 "usually 0.5 to 1.6)", path=path)
        if lo < LAMBDA_STAR_USUAL[0] or hi > LAMBDA_STAR_USUAL[1]:
            model.warnings.add(f"the threshold lambda* spans [{lo:g}, {hi:g}], outside the "
                               "stretches muscles usually reach (0.5 to 1.6)", path=path)
    elif lo < 0.0 or hi > 1.0:
        bad = lo if lo < 0.0 else hi
        raise ModelFileError(f"the {m.command_is} reaches {bad:g}; it is a fraction of the "
                             "maximum (allowed: 0 <= value <= 1; it is not clipped)", path=path)


def _moduli(model):
    for i, mat in enumerate(model.spec.materials):
        for k, raw in mat.parameters.items():
            if DIMENSION.get(k) == "pressure":
                try:
                    value = parse_quantity(raw, "pressure")
                except UnitError:
                    continue
                yield ("materials", i, "parameters", k), value
    for m in model.muscles:
        for k in ("sigma_max", "smax"):
            if k in m.params:
                yield ("muscles", m.index, "parameters", k), m.params[k]


def check_plausible(model) -> None:
    """Refuse the impossible, warn on the implausible (module docstring)."""
    for m in model.muscles:
        _check_muscle(model, m)
    for path, value in _moduli(model):
        low = MIN_STRESS if path[-1] in ("sigma_max", "smax", "kappa") else MIN_MODULUS
        if isinstance(value, int | float) and 0.0 < value < low:
            model.warnings.add(f"{path[-1]} = {value:g} Pa is below {low:g} Pa: units are "
                               f"SI (Pa); if {value:g} was meant in kPa, write {value:g}e3 or "
                               f"\"{value:g} kPa\"", path=path, value=value)


def check_mesh_size(model, points: np.ndarray) -> None:
    """Warn when the mesh (after mesh.scale) is larger than 1 m."""
    if len(points) == 0:
        return
    size = float(np.ptp(points, axis=0).max())
    if size > MAX_LENGTH:
        m = model.spec.mesh
        path = ("mesh", "scale") if m.file is not None else ("mesh", "parameters")
        model.warnings.add(f"the mesh is {size:g} m across (larger than 1 m); lengths are in "
                           "metres: a mesh in mm needs mesh.scale = 0.001, generator lengths "
                           "are in m", path=path)
