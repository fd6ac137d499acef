"""Command-line values checked before any work starts: argparse ``type=`` functions for
finite numbers in a range, counts with upper limits, output folders and files, input
folders; argparse names the flag in the message (``argument --t-end: must be ...``).
:func:`document_defaults` makes every option's help text show its default."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

__all__ = ["count", "document_defaults", "in_folder", "number", "out_file", "out_folder"]


def _fmt(v: float) -> str:
    return f"{v:g}"


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False):
    """A finite float in [low, high] (or open at either end)."""
    lo_b, hi_b = "(" if low_open else "[", ")" if high_open else "]"
    span = f"{lo_b}{_fmt(low) if low is not None else '-inf'}, " \
           f"{_fmt(high) if high is not None else 'inf'}{hi_b}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; allowed: a finite "
                                             f"number in {span}") from None
        bad = not math.isfinite(v)
        if low is not None:
            bad |= v <= low if low_open else v < low
        if high is not None:
            bad |= v >= high if high_open else v > high
        if bad:
            raise argparse.ArgumentTypeError(f"{text} is outside the allowed range; allowed: "
                                             f"a finite number in {span}")
        return v

    parse.__name__ = "number"
    return parse


def count(low: int, high: int):
    """An integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed: an "
                                             f"integer from {low} to {high}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"{v} is outside the allowed range; allowed: an "
                                             f"integer from {low} to {high}")
        return v

    parse.__name__ = "count"
    return parse


def _bad_name(text: str) -> str | None:
    if not text or "\x00" in text or len(text) > 4096:
        return "not a usable file name"
    return None


def out_folder(text: str) -> str:
    """A folder to write into: not an existing file; it or its nearest existing parent is
    a writable folder."""
    problem = _bad_name(text)
    p = Path(text)
    if problem is None and p.exists() and not p.is_dir():
        problem = "is a file; give a folder (it is created when missing)"
    if problem is None:
        q = p
        while not q.exists() and q != q.parent:
            q = q.parent
        if q.exists() and not q.is_dir():
            problem = f"{q} is a file, so the folder cannot be created"
        elif q.exists() and not os.access(q, os.W_OK | os.X_OK):
            problem = f"{q} is not writable"
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    return text


def out_file(text: str) -> str:
    """A file to write: not an existing folder; its folder exists or can be created."""
    problem = _bad_name(text)
    p = Path(text)
    if problem is None and (p.is_dir() or text.endswith(os.sep)):
        problem = "is a folder; give a file name"
    if problem is None:
        try:
            out_folder(str(p.parent) if str(p.parent) else ".")
        except argparse.ArgumentTypeError as exc:
            problem = f"its folder cannot be used ({exc})"
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    return text


def in_folder(text: str) -> str:
    """An existing folder to read from."""
    problem = _bad_name(text)
    p = Path(text)
    if problem is None and not p.exists():
        problem = "no such folder"
    elif problem is None and not p.is_dir():
        problem = "is a file; give a folder"
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    return text


def _default_text(action: argparse.Action) -> str:
    if isinstance(action, argparse._StoreTrueAction):
        return "off"
    d = action.default
    if d is None or d == []:
        return "none"
    if isinstance(d, list | tuple):
        return " ".join(map(str, d))
    return str(d)


def document_defaults(parser: argparse.ArgumentParser) -> None:
    """Append '(default: X)' to every optional argument's help (sub-commands included)
    that does not already say its default; a required option says 'required'."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                document_defaults(sub)
            continue
        if not action.option_strings or action.help == argparse.SUPPRESS or \
                isinstance(action, argparse._HelpAction | argparse._VersionAction):
            continue
        text = action.help or ""
        if "default" in text or "required" in text:
            continue
        tail = "required" if action.required else f"default: {_default_text(action)}"
        action.help = (text + " " if text else "") + f"({tail})".replace("%", "%%")
