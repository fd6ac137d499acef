"""Command signals of time: constants, piecewise-linear tables, CSV files, Python callables.

Every signal is a callable ``s(t) -> float`` with a ``describe()``; tables hold their value
before the first and after the last knot. Feldman's reciprocal (R) and co-activation (C)
commands give the thresholds of an agonist-antagonist pair:

    lambda*_agonist = 1 + r - c,   lambda*_antagonist = 1 - r - c
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class SignalError(ValueError):
    """A command signal is malformed (unsorted times, NaN, unreadable file)."""


@dataclass(frozen=True)
class Constant:
    value: float

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.value)):
            raise SignalError(f"constant signal value = {self.value} must be finite")

    def __call__(self, t: float) -> float:
        return float(self.value)

    def describe(self) -> str:
        return f"constant {self.value:g}"


@dataclass(frozen=True)
class PiecewiseLinear:
    """Linear interpolation through (times[i], values[i]); constant outside."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    name: str = "table"

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or t.shape != v.shape or len(t) == 0:
            raise SignalError(f"{self.name}: times and values must be two lists of the same "
                              f"nonzero length (got {t.shape} and {v.shape})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            bad = int(np.flatnonzero(~(np.isfinite(t) & np.isfinite(v)))[0])
            raise SignalError(f"{self.name}: row {bad + 1} holds NaN or infinity "
                              f"(t = {t[bad]}, value = {v[bad]})")
        if np.any(np.diff(t) <= 0.0):
            bad = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
            raise SignalError(f"{self.name}: times must increase strictly; row {bad + 2} "
                              f"(t = {t[bad + 1]:g}) follows t = {t[bad]:g}")

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.values))

    def describe(self) -> str:
        return f"{self.name}: {len(self.times)} points on [{self.times[0]:g}, {self.times[-1]:g}]"


@dataclass(frozen=True)
class FunctionSignal:
    func: Callable[[float], float]
    name: str = "function"

    def __call__(self, t: float) -> float:
        value = float(self.func(t))
        if not math.isfinite(value):
            raise SignalError(f"{self.name}({t:g}) = {value} is not finite")
        return value

    def describe(self) -> str:
        return self.name


@dataclass(frozen=True)
class Delayed:
    """s(t - delay)."""

    signal: Callable[[float], float]
    delay: float

    def __call__(self, t: float) -> float:
        return float(self.signal(t - self.delay))

    def describe(self) -> str:
        inner = getattr(self.signal, "describe", lambda: "signal")()
        return f"{inner}, delayed by {self.delay:g} s"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_table(path: str | Path, time_column: str | int = 0, value_column: str | int = 1,
               name: str | None = None) -> PiecewiseLinear:
    """A CSV file (header optional) or whitespace table as a piecewise-linear signal.

    Also reads ArtiSynth-style probe files (``oop_excitation.txt``): a header line of three
    numbers, an interpolation line, then ``time value`` rows."""
    path = Path(path)
    label = name or str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SignalError(f"{label}: cannot read ({exc.strerror})") from None
    lines = [(n, ln.strip()) for n, ln in enumerate(text.splitlines(), start=1)
             if ln.strip() and not ln.startswith("#")]
    rows: list[list[str]] = []
    header: list[str] | None = None
    for k, (n, ln) in enumerate(lines):
        cells = next(csv.reader([ln])) if "," in ln else ln.split()
        try:
            rows.append([str(float(c)) for c in cells])
        except ValueError:
            # a header (the first line), or the interpolation line of an ArtiSynth probe
            # (after its three-number first line); any other text is an error, not dropped
            if k == 0:
                header = [c.strip() for c in cells]
                continue
            if k == 1 and len(rows) == 1 and len(rows[0]) == 3:
                continue
            bad = next(c for c in cells if not _is_number(c))
            raise SignalError(f"{label}, line {n}: {bad.strip()!r} is not a number (a row "
                              "holds numbers only; a header may be the first line)") from None
    # ArtiSynth probes: first numeric line has 3 fields (start stop scale): skip it
    if rows and len(rows[0]) == 3 and all(len(r) == 2 for r in rows[1:]) and len(rows) > 1:
        rows = rows[1:]
    if not rows:
        raise SignalError(f"{label}: no numeric rows")

    def col(c: str | int) -> int:
        if isinstance(c, int):
            return c
        if header is None or c not in header:
            raise SignalError(f"{label}: no column {c!r} (header: {header})")
        return header.index(c)

    it, iv = col(time_column), col(value_column)
    try:
        times = tuple(float(r[it]) for r in rows)
        values = tuple(float(r[iv]) for r in rows)
    except IndexError:
        raise SignalError(f"{label}: a row has fewer than {max(it, iv) + 1} columns") from None
    return PiecewiseLinear(times, values, name=label)


def as_signal(spec) -> Callable[[float], float]:
    """A float, a (times, values) pair, a list of (t, v) rows, a CSV path or a callable."""
    if isinstance(spec, Constant | PiecewiseLinear | FunctionSignal | Delayed):
        return spec
    if isinstance(spec, int | float) and not isinstance(spec, bool):
        return Constant(float(spec))
    if isinstance(spec, str | Path):
        return read_table(spec)
    if callable(spec):
        return FunctionSignal(spec, getattr(spec, "__name__", "function"))
    if isinstance(spec, dict) and "times" in spec and "values" in spec:
        return PiecewiseLinear(tuple(spec["times"]), tuple(spec["values"]))
    if isinstance(spec, Sequence) and len(spec) > 0:
        arr = np.asarray(spec, dtype=float)
        if arr.ndim == 2 and arr.shape[1] == 2:
            return PiecewiseLinear(tuple(arr[:, 0]), tuple(arr[:, 1]))
        if arr.ndim == 2 and arr.shape[0] == 2:
            return PiecewiseLinear(tuple(arr[0]), tuple(arr[1]))
    raise SignalError(f"cannot make a command signal of {spec!r}: give a number, a list of "
                      "(time, value) rows, a CSV file or a function of t")


def feldman_rc(r, c) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """Thresholds (agonist, antagonist) from reciprocal r and co-activation c commands
    (signals or numbers, in stretch units): 1 + r - c and 1 - r - c."""
    rs, cs = as_signal(r), as_signal(c)
    ag = FunctionSignal(lambda t: 1.0 + rs(t) - cs(t), "lambda*_agonist = 1 + r - c")
    an = FunctionSignal(lambda t: 1.0 - rs(t) - cs(t), "lambda*_antagonist = 1 - r - c")
    return ag, an
