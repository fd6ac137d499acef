"""Law parameters of ``[[materials]]`` and ``[[muscles]]``: names (closest suggested), kinds
and units, signs, required ones, then the law's own checks, each error naming the TOML path
(``materials[1].parameters.mu``)."""

from __future__ import annotations

import re
import warnings
from dataclasses import MISSING, fields

from lambdamuscle.materials.base import VOLUMETRIC_LAWS, MaterialError, UncoupledMaterial
from lambdamuscle.materials.registry import MATERIALS
from lambdamuscle.modelfile.errors import ModelFileError, ModelWarnings, suggest
from lambdamuscle.modelfile.units import UnitError, parse_quantity
from lambdamuscle.muscle.params import DFMParams, HillParams, MuscleParameterError

__all__ = ["KAPPA_RATIO", "check_material", "muscle_parameters"]

#: kappa below this multiple of the shear modulus draws a warning
KAPPA_RATIO = 100.0

#: physical kind of each parameter (by name; the others are plain numbers)
DIMENSION = {
    **dict.fromkeys(("mu", "kappa", "c10", "c01", "c20", "c1", "c2", "c3", "c5", "g1", "g2",
                     "g3", "p1", "smax", "sigma_max"), "pressure"),
    "c": "inverse_length", "l0": "length", "vmax": "rate",
    **dict.fromkeys(("delay", "command_delay", "tau", "tau_act", "tau_deact"), "time"),
}
CHOICES = {"volumetric": VOLUMETRIC_LAWS, "cap": ("hill", "hard", "none"),
           "force_length": ("blemker", "gaussian")}
BOOLEANS = {"force_velocity"}
#: muscle parameters that must be >= 0 or > 0 (checked here to name the field)
MUSCLE_NONNEG = {"reflex_damping", "delay", "command_delay", "tau"}
MUSCLE_POSITIVE = {"sigma_max", "k", "c", "l0", "lofl", "cap_sharpness", "smax", "vmax", "af",
                   "flen", "tau_act", "tau_deact"}
#: DFM / Hill fields that come from elsewhere in the model file
MUSCLE_EXCLUDED = {"lambda_star", "activation", "excitation", "name"}
_NAMED = re.compile(r"(?:parameter |: )(\w+) = ")


#: muscle parameters whose kind differs from the material parameter of the same name
MUSCLE_DIMENSION = {**DIMENSION, "reflex_damping": "time"}


def _convert(name: str, value, path, dims=DIMENSION) -> object:
    if name in CHOICES:
        allowed = CHOICES[name]
        if not isinstance(value, str) or value not in allowed:
            hint = suggest(value, allowed) if isinstance(value, str) else ""
            raise ModelFileError(f"not allowed{hint}; allowed: {', '.join(allowed)}",
                                 path=path, value=value)
        return value
    if name in BOOLEANS:
        if not isinstance(value, bool):
            raise ModelFileError("must be true or false", path=path, value=value)
        return value
    try:
        return parse_quantity(value, dims.get(name, "dimensionless"))
    except UnitError as exc:
        raise ModelFileError(str(exc), path=path, value=value) from None


#: muscle-law parameters renamed so that one name has one meaning: old -> new
RENAMED = {"smax": "sigma_max", "mu": "reflex_damping"}


def _check_names(given: dict, allowed: list[str], required: list[str], what: str, path):
    for key in given:
        if key not in allowed:
            new = RENAMED.get(key)
            hint = (f" ({key!r} is now {new!r})" if new in allowed
                    else suggest(key, allowed))
            raise ModelFileError(
                f"unknown parameter of {what}{hint}; allowed: "
                f"{', '.join(allowed)}", path=(*path, key), value=given[key])
    for key in required:
        if key not in given:
            raise ModelFileError(f"is required by {what} (parameters: {', '.join(allowed)})",
                                 path=(*path, key))


def _law_error(exc: Exception, params: dict, path) -> ModelFileError:
    """The law's own message, at the parameter it names when it names one."""
    text = str(exc)
    m = _NAMED.search(text)
    if m and m.group(1) in params:
        return ModelFileError(text.split(": ", 1)[-1], path=(*path, m.group(1)),
                              value=params[m.group(1)])
    return ModelFileError(text, path=path)


def check_material(law: str, params: dict, path, warn: ModelWarnings) -> UncoupledMaterial:
    """The material of ``law`` with ``params`` (units converted, signs checked)."""
    cls = MATERIALS[law]
    names = cls.parameter_names()
    required = [f.name for f in fields(cls)
                if f.default is MISSING and f.default_factory is MISSING]
    ppath = (*path, "parameters")
    _check_names(params, names, required, f"material law {law!r}", ppath)
    values = {k: _convert(k, v, (*ppath, k)) for k, v in params.items()}
    for k, v in values.items():
        if isinstance(v, float) and (k in cls.positive or k in ("mu", "kappa")) and v <= 0.0:
            raise ModelFileError(f"must be > 0 (a modulus of {law})", path=(*ppath, k),
                                 value=params[k])
        if isinstance(v, float) and k in cls.nonnegative and v < 0.0:
            raise ModelFileError(f"must be >= 0 ({law})", path=(*ppath, k), value=params[k])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mat = cls(**values)
    except (MaterialError, TypeError, ValueError) as exc:
        raise _law_error(exc, params, ppath) from None
    mu = mat.shear_modulus()
    if mu > 0 and mat.kappa < KAPPA_RATIO * mu:
        warn.add(f"kappa is only {mat.kappa / mu:.3g} times the shear modulus {mu:g} Pa; "
                 f"nearly incompressible tissue needs kappa >~ {KAPPA_RATIO:g}-1000 times it "
                 "(Poisson's ratio > 0.495)", path=(*ppath, "kappa"), value=params["kappa"])
    return mat


def _muscle_fields(cls) -> tuple[list[str], list[str]]:
    names = [f.name for f in fields(cls) if f.init and f.name not in MUSCLE_EXCLUDED]
    required = [f.name for f in fields(cls) if f.init and f.name not in MUSCLE_EXCLUDED
                and f.default is MISSING and f.default_factory is MISSING]
    return names, required


def muscle_parameters(law: str, params: dict, path) -> dict:
    """Checked and converted parameters of a dfm or hill muscle (without its command)."""
    cls = DFMParams if law == "dfm" else HillParams
    names, required = _muscle_fields(cls)
    ppath = (*path, "parameters")
    _check_names(params, names, required, f"the {law} muscle law", ppath)
    values = {k: _convert(k, v, (*ppath, k), MUSCLE_DIMENSION) for k, v in params.items()}
    for k, v in values.items():
        if k in MUSCLE_NONNEG and v < 0.0:
            raise ModelFileError("must be >= 0", path=(*ppath, k), value=params[k])
        if k in MUSCLE_POSITIVE and v <= 0.0:
            raise ModelFileError("must be > 0", path=(*ppath, k), value=params[k])
    if law == "dfm":
        has_k = "k" in values
        has_cl = "c" in values or "l0" in values
        if has_k == has_cl or ("c" in values) != ("l0" in values):
            raise ModelFileError("give k = l0/lc, or both c (1/m; 112 /m in the jaw and tongue "
                                 "literature) and l0 (m), not both", path=ppath)
    try:
        cls(**values, **({"lambda_star": 1.0} if law == "dfm" else {"activation": 0.0}))
    except (MuscleParameterError, TypeError, ValueError) as exc:
        raise _law_error(exc, params, ppath) from None
    return values
