"""Values of time (muscle commands, prescribed displacements, load scales), displacement
components and fibre specifications, from their model-file forms:

    command = 0.8                                  # a constant
    command = [[0.0, 1.0], [0.4, 0.8], [2.0, 0.8]]  # (t, value) rows, times increasing
    command = "lambda_star.csv"                    # a CSV / whitespace table (t, value)
    command = { file = "probe.txt", time_column = 0, value_column = 1 }
    command = { r = [[0, 0], [1, 0.05]], c = 0.02, role = "agonist" }   # Feldman R and C

    fibres = "mesh" | "ring" | { constant = [1, 0, 0] }
           | { ring = true, closed = true, order = "angle", smooth = false }
           | { polyline = "fibre.txt", closed = false, smooth = false }
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambdamuscle.modelfile.errors import ModelFileError, suggest
from lambdamuscle.modelfile.paths import check_input_file, is_file, resolve
from lambdamuscle.modelfile.units import UnitError, parse_quantity
from lambdamuscle.muscle.signals import (
    Constant,
    FunctionSignal,
    PiecewiseLinear,
    SignalError,
    read_table,
)

__all__ = ["FibreSpec", "parse_components", "parse_fibres", "parse_rc", "parse_signal"]

MAX_ROWS = 1_000_000


def _keys(d: dict, allowed, path, what: str) -> None:
    for k in d:
        if k not in allowed:
            raise ModelFileError(f"unknown key of {what}{suggest(k, allowed)}; allowed: "
                                 f"{', '.join(allowed)}", path=(*path, k), value=d[k])


def _number(value, dimension: str, path) -> float:
    try:
        return parse_quantity(value, dimension)
    except UnitError as exc:
        raise ModelFileError(str(exc), path=path, value=value) from None


def _table(rows: list, dimension: str, path, name: str) -> PiecewiseLinear:
    if not rows:
        raise ModelFileError("an empty table; give (time, value) rows, e.g. [[0, 1.0], "
                             "[0.4, 0.8]]", path=path, value=rows)
    if len(rows) > MAX_ROWS:
        raise ModelFileError(f"more than {MAX_ROWS} rows", path=path)
    times, values = [], []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 2:
            raise ModelFileError("each row must be [time, value]", path=(*path, i), value=row)
        times.append(_number(row[0], "time", (*path, i, 0)))
        values.append(_number(row[1], dimension, (*path, i, 1)))
        if i and not times[i] > times[i - 1]:
            raise ModelFileError(
                f"times must increase strictly; t = {times[i]:g} follows t = "
                f"{times[i - 1]:g} (row {i - 1}); sort the table by time", path=(*path, i),
                value=row)
    return PiecewiseLinear(tuple(times), tuple(values), name=name)


def _file(value: str, base: Path, path, tcol=0, vcol=1) -> PiecewiseLinear:
    full = resolve(base, value, path)
    if not is_file(full) and os.path.lexists(full):
        check_input_file(full, "table file", path, value)  # a device, folder, pipe...
    if not is_file(full):
        raise ModelFileError(f"no such file {str(full)!r} (relative paths are relative to "
                             "data_folder, itself relative to the model file)", path=path,
                             value=value)
    check_input_file(full, "table file", path, value)
    try:
        return read_table(full, tcol, vcol, name=str(full))
    except SignalError as exc:
        raise ModelFileError(str(exc), path=path, value=value) from None
    except (OSError, UnicodeDecodeError, ValueError, IndexError) as exc:
        raise ModelFileError(f"cannot read the table: {exc}", path=path, value=value) from None


def parse_signal(value, path, base: Path, dimension: str = "dimensionless",
                 name: str = "table"):
    """A callable s(t) from a number, a table of rows, a file name or a file table."""
    if isinstance(value, bool):
        raise ModelFileError("must be a number, a table of [time, value] rows or a file",
                             path=path, value=value)
    if isinstance(value, int | float):
        return Constant(_number(value, dimension, path))
    if isinstance(value, str):
        try:
            return Constant(parse_quantity(value, dimension))
        except UnitError as exc:
            looks_numeric = re.match(r"\s*[+-]?(\d|\.\d)", value) is not None
            if looks_numeric and not is_file(resolve(base, value, path)):
                raise ModelFileError(str(exc), path=path, value=value) from None
            return _file(value, base, path)
    if isinstance(value, list):
        return _table(value, dimension, path, name)
    if isinstance(value, dict):
        _keys(value, ("file", "time_column", "value_column"), path, "a table file")
        if "file" not in value or not isinstance(value["file"], str):
            raise ModelFileError("a table needs file = \"name.csv\"", path=path, value=value)
        cols = []
        for key, default in (("time_column", 0), ("value_column", 1)):
            c = value.get(key, default)
            if isinstance(c, bool) or not isinstance(c, int | str) or \
                    (isinstance(c, int) and not 0 <= c < 10_000):
                raise ModelFileError("must be a column number (0, 1, ...) or a header name",
                                     path=(*path, key), value=c)
            cols.append(c)
        return _file(value["file"], base, (*path, "file"), *cols)
    raise ModelFileError("must be a number, a table of [time, value] rows, a file name or "
                         "{ file = ... }", path=path, value=value)


def is_rc(value) -> bool:
    return isinstance(value, dict) and ("r" in value or "c" in value or "role" in value)


def parse_rc(value: dict, path, base: Path):
    """Feldman's commands: the threshold of the agonist 1 + r - c or antagonist 1 - r - c."""
    _keys(value, ("r", "c", "role"), path, "an R/C command")
    for k in ("r", "c", "role"):
        if k not in value:
            raise ModelFileError("an R/C command needs r, c and role (agonist or antagonist)",
                                 path=(*path, k))
    role = value["role"]
    if role not in ("agonist", "antagonist"):
        hint = suggest(role, ("agonist", "antagonist")) if isinstance(role, str) else ""
        raise ModelFileError(f"not allowed{hint}; allowed: agonist, antagonist",
                             path=(*path, "role"), value=role)
    r = parse_signal(value["r"], (*path, "r"), base, name="r")
    c = parse_signal(value["c"], (*path, "c"), base, name="c")
    if role == "agonist":
        return FunctionSignal(lambda t: 1.0 + r(t) - c(t), "lambda*_agonist = 1 + r - c"), role
    return FunctionSignal(lambda t: 1.0 - r(t) - c(t), "lambda*_antagonist = 1 - r - c"), role


def parse_components(value, path) -> list[int]:
    """'x', 'xyz', 0, [0, 2], ['x', 'z'] -> component indices."""
    items = value if isinstance(value, list) else [value]
    if isinstance(value, str) and len(value) > 1 and set(value) <= set("xyz"):
        items = list(value)
    if not items:
        raise ModelFileError("give at least one component (x, y, z or 0, 1, 2)", path=path,
                             value=value)
    out = []
    for it in items:
        if isinstance(it, str) and it in ("x", "y", "z"):
            out.append("xyz".index(it))
        elif isinstance(it, int) and not isinstance(it, bool) and it in (0, 1, 2):
            out.append(int(it))
        else:
            raise ModelFileError("not a component; allowed: x, y, z (or 0, 1, 2)", path=path,
                                 value=value)
    if len(set(out)) != len(out):
        raise ModelFileError("a component is repeated", path=path, value=value)
    return out


@dataclass(frozen=True)
class FibreSpec:
    kind: str  # mesh, constant, ring, polyline
    vector: tuple[float, float, float] | None = None
    closed: bool = True
    smooth: bool = False
    order: str = "angle"
    points: np.ndarray | None = None  # polyline (m, 3), in the file's units


def _bool(d: dict, key: str, default: bool, path) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise ModelFileError("must be true or false", path=(*path, key), value=v)
    return v


def _read_polyline(value, base: Path, path) -> np.ndarray:
    full = resolve(base, value, path, "a file of x y z rows")
    check_input_file(full, "polyline file", path, value)
    try:
        text = full.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"cannot read {str(full)!r}: {getattr(exc, 'strerror', exc)}",
                             path=path, value=value) from None
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith(("#", "!")):
            continue
        tok = s.replace(",", " ").split()
        try:
            xyz = [float(t) for t in tok]
        except ValueError:
            raise ModelFileError(f"{full}, line {n}: expected three numbers x y z",
                                 path=path, value=value) from None
        if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
            raise ModelFileError(f"{full}, line {n}: expected three finite numbers x y z",
                                 path=path, value=value)
        rows.append(xyz)
    if len(rows) < 2:
        raise ModelFileError(f"{full}: a polyline needs at least 2 points", path=path,
                             value=value)
    return np.array(rows)


def parse_fibres(value, path, base: Path) -> FibreSpec | None:
    if value is None:
        return None
    if value == "mesh":
        return FibreSpec("mesh")
    if value == "ring":
        return FibreSpec("ring")
    if isinstance(value, str):
        raise ModelFileError(f"not a fibre field{suggest(value, ('mesh', 'ring'))}; allowed: "
                             "\"mesh\", \"ring\", { constant = [x, y, z] }, { ring = true, ... "
                             "}, { polyline = \"file\" }", path=path, value=value)
    if not isinstance(value, dict):
        raise ModelFileError("must be \"mesh\", \"ring\" or a table", path=path, value=value)
    kinds = [k for k in ("constant", "ring", "polyline") if k in value]
    if len(kinds) != 1:
        raise ModelFileError("give exactly one of constant, ring, polyline", path=path,
                             value=value)
    kind = kinds[0]
    if kind == "constant":
        _keys(value, ("constant",), path, "constant fibres")
        v = value["constant"]
        if not isinstance(v, list) or len(v) != 3:
            raise ModelFileError("must be a vector [x, y, z]", path=(*path, "constant"),
                                 value=v)
        vec = tuple(_number(c, "dimensionless", (*path, "constant", i)) for i, c in
                    enumerate(v))
        if math.sqrt(sum(c * c for c in vec)) < 1e-12:
            raise ModelFileError("a fibre direction of zero length; give a nonzero vector",
                                 path=(*path, "constant"), value=v)
        return FibreSpec("constant", vector=vec)
    if kind == "ring":
        _keys(value, ("ring", "closed", "smooth", "order"), path, "ring fibres")
        if value["ring"] is not True:
            raise ModelFileError("must be true", path=(*path, "ring"), value=value["ring"])
        order = value.get("order", "angle")
        if order not in ("angle", "nearest"):
            raise ModelFileError("not allowed; allowed: angle, nearest", path=(*path, "order"),
                                 value=order)
        return FibreSpec("ring", closed=_bool(value, "closed", True, path),
                         smooth=_bool(value, "smooth", False, path), order=order)
    _keys(value, ("polyline", "closed", "smooth"), path, "polyline fibres")
    pts = _read_polyline(value["polyline"], base, (*path, "polyline"))
    return FibreSpec("polyline", closed=_bool(value, "closed", False, path),
                     smooth=_bool(value, "smooth", False, path), points=pts)
