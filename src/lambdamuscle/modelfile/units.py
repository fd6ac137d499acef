"""Numbers with optional units in model files: ``2500`` (SI) or ``"2.5 kPa"``, ``"30 mm"``,
``"5 ms"``. A unit of the wrong kind (``"30 mm"`` for a modulus) is an error that says which
units the field takes."""

from __future__ import annotations

import math
import re

__all__ = ["DIMENSIONS", "UnitError", "parse_quantity"]


class UnitError(ValueError):
    """A value is not a number of the field's kind."""


#: dimension -> (description, {unit: factor to SI})
DIMENSIONS: dict[str, tuple[str, dict[str, float]]] = {
    "pressure": ("a stress or modulus in Pa",
                 {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "N/m^2": 1.0, "N/mm^2": 1e6}),
    "length": ("a length in m", {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6}),
    "time": ("a time in s", {"s": 1.0, "ms": 1e-3}),
    "rate": ("a rate in 1/s", {"1/s": 1.0, "/s": 1.0, "Hz": 1.0, "1/ms": 1e3}),
    "inverse_length": ("an inverse length in 1/m",
                       {"1/m": 1.0, "/m": 1.0, "1/mm": 1e3, "/mm": 1e3, "1/cm": 1e2}),
    "density": ("a density in kg/m^3", {"kg/m^3": 1.0, "g/cm^3": 1e3, "kg/m3": 1.0}),
    "force": ("a force in N", {"N": 1.0, "mN": 1e-3, "kN": 1e3}),
    "mass": ("a mass in kg", {"kg": 1.0, "g": 1e-3, "mg": 1e-6}),
    "stiffness_per_area": ("a penalty stiffness per area in Pa/m",
                           {"Pa/m": 1.0, "N/m^3": 1.0, "kPa/mm": 1e6, "Pa/mm": 1e3}),
    "dimensionless": ("a plain number", {}),
}

_QUANTITY = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\s\d].*?)?\s*$")


_TYPE = {list: "an array", dict: "a table", str: "a string"}


def _all_units() -> dict[str, str]:
    return {u: d for d, (_, units) in DIMENSIONS.items() for u in units}


def parse_quantity(value, dimension: str = "dimensionless") -> float:
    """A float in SI units from a number or a ``"number unit"`` string of ``dimension``."""
    desc, units = DIMENSIONS[dimension]
    kind = "a number" if not units else f"a number ({desc})"
    if isinstance(value, bool):
        raise UnitError(f"must be {kind}, not a boolean")
    if isinstance(value, int | float):
        v = float(value)
        if not math.isfinite(v):
            raise UnitError("must be finite (NaN and infinity are not allowed)")
        return v
    if not isinstance(value, str):
        raise UnitError(f"must be {kind}, not {_TYPE.get(type(value), type(value).__name__)}")
    m = _QUANTITY.match(value) if len(value) <= 100 else None
    if m is None:
        raise UnitError(f"must be {kind}"
                        + (f", e.g. 1.5 or \"1.5 {next(iter(units))}\"" if units else ""))
    number, unit = float(m.group(1)), (m.group(2) or "").strip()
    if not math.isfinite(number):
        raise UnitError("must be finite (NaN and infinity are not allowed)")
    if not unit:
        return number
    if unit in units:
        return number * units[unit]
    if not units:
        raise UnitError(f"is dimensionless: give a plain number, without the unit {unit!r}")
    other = _all_units().get(unit)
    kind = f" ({unit!r} is {DIMENSIONS[other][0].split(' in ')[0]})" if other else ""
    raise UnitError(f"wrong unit {unit!r}{kind}: this field is {desc}; "
                    f"allowed units: {', '.join(units)}")
