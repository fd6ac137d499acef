"""Parameter grids: ``--grid KEY=V1,V2,...`` options, their Cartesian product and a stable,
file-system-safe folder name for each point.

A KEY is a model-file path as ``--set`` takes it (``analysis.dt``,
``muscles[0].parameters.c``); each value is TOML as ``--set`` reads it (a bare word is a
string). Values are split at the commas outside brackets, braces and quotes, so a value can
be an array: ``--grid 'muscles[0].command.r=[[0,0],[1,0.05]],[[0,0],[1,0.1]]'``.

Points are numbered in the order of :func:`itertools.product` over the axes as given (the
last axis varies fastest); the folder of point ``i`` is ``run-{i:04d}`` followed by
``_{label}={value}`` per axis, where the label is the key's shortest suffix that tells the
axes apart and the value keeps only ``A-Z a-z 0-9 . + -`` (anything else becomes ``_``; at
most 24 characters). The name never holds a path separator, so a value from the command
line cannot leave the sweep folder; the ``run-NNNN`` prefix keeps names unique.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass

from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.loader import parse_override

__all__ = ["GridAxis", "SweepError", "SweepPoint", "expand_grid", "parse_grid",
           "split_values"]

_OPEN = {"[": "]", "{": "}"}
_SAFE = re.compile(r"[^A-Za-z0-9.+-]+")
_VALUE_CHARS = 24


class SweepError(ValueError):
    """A sweep's grid or options are wrong; the message names the option, key and value."""


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` option: the key, its path and the values as given (TOML text)."""

    key: str
    path: tuple[str | int, ...]
    texts: tuple[str, ...]
    values: tuple[object, ...]


@dataclass(frozen=True)
class SweepPoint:
    """One run of the grid: its number, folder name and ``KEY=VALUE`` overrides."""

    index: int
    name: str
    params: dict[str, object]
    overrides: tuple[str, ...]


def split_values(option: str, key: str, text: str) -> list[str]:
    """The comma-separated values of ``text``, splitting only outside brackets and quotes."""
    values, depth, quote, start = [], [], None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in _OPEN:
            depth.append(_OPEN[ch])
        elif ch in "]}":
            if not depth or depth.pop() != ch:
                raise SweepError(f"--grid {option!r}: {key} = {text!r}: unbalanced {ch!r} "
                                 "(allowed: values split by commas, arrays in [...])")
        elif ch == "," and not depth:
            values.append(text[start:i])
            start = i + 1
    if quote or depth:
        what = quote or ("[" if depth[-1] == "]" else "{")
        raise SweepError(f"--grid {option!r}: {key} = {text!r}: an unclosed "
                         f"{what!r} (allowed: values split by commas, strings "
                         "in quotes, arrays in [...])")
    values.append(text[start:])
    return [v.strip() for v in values]


def parse_grid(options: Sequence[str]) -> list[GridAxis]:
    """``["KEY=V1,V2", ...]`` -> the axes; a :class:`SweepError` names the key and value."""
    axes: list[GridAxis] = []
    seen: dict[tuple, str] = {}
    for option in options:
        if "=" not in option:
            raise SweepError(f"--grid {option!r}: expected KEY=V1,V2,..., e.g. "
                             "--grid analysis.dt=0.1,0.05")
        key, text = (s.strip() for s in option.split("=", 1))
        if not key:
            raise SweepError(f"--grid {option!r}: no KEY before '=' (allowed: a model-file "
                             "path such as analysis.dt or muscles[0].parameters.c)")
        texts = split_values(option, key, text)
        values = []
        for n, t in enumerate(texts, 1):
            if not t:
                raise SweepError(f"--grid {option!r}: {key}: value {n} of {len(texts)} is "
                                 "empty (allowed: TOML values split by commas)")
            try:
                path, value = parse_override(f"{key}={t}")
            except ModelFileError as exc:
                raise SweepError(f"--grid {option!r}: key {key!r}: {exc.problem}") from None
            values.append(value)
        if len(set(texts)) != len(texts):
            dup = next(t for t in texts if texts.count(t) > 1)
            raise SweepError(f"--grid {option!r}: {key}: value {dup!r} is given twice "
                             "(allowed: distinct values)")
        path = tuple(path)
        if path in seen:
            raise SweepError(f"--grid {option!r}: key {key!r} is already swept by --grid "
                             f"{seen[path]!r} (allowed: one --grid per key)")
        seen[path] = option
        axes.append(GridAxis(key, path, tuple(texts), tuple(values)))
    return axes


def _labels(axes: Sequence[GridAxis]) -> list[str]:
    """Per axis, the shortest suffix of its path that no other axis shares."""
    labels = []
    for ax in axes:
        parts = [str(p) for p in ax.path]
        for n in range(1, len(parts) + 1):
            mine = parts[-n:]
            if all([str(p) for p in other.path][-n:] != mine for other in axes
                   if other is not ax):
                break
        labels.append(".".join(mine))
    return labels


def safe_text(text: str, limit: int = _VALUE_CHARS) -> str:
    """``text`` with only ``A-Z a-z 0-9 . + -`` kept (runs of others become ``_``)."""
    out = _SAFE.sub("_", text).strip("_") or "_"
    return out[:limit]


def expand_grid(axes: Sequence[GridAxis]) -> list[SweepPoint]:
    """The Cartesian product of the axes as points (see the module docstring)."""
    if not axes:
        raise SweepError("--grid: give at least one --grid KEY=V1,V2,...")
    labels = [safe_text(lab, 40) for lab in _labels(axes)]
    points = []
    combos = itertools.product(*(range(len(ax.texts)) for ax in axes))
    for index, combo in enumerate(combos):
        parts = [f"run-{index:04d}"]
        params, overrides = {}, []
        for ax, lab, j in zip(axes, labels, combo, strict=True):
            parts.append(f"{lab}={safe_text(ax.texts[j])}")
            params[ax.key] = ax.values[j]
            overrides.append(f"{ax.key}={ax.texts[j]}")
        name = "_".join(parts)[:160]
        points.append(SweepPoint(index, name, params, tuple(overrides)))
    return points
