"""File names from a model file, resolved against its data folder without surprises
(NUL bytes, over-long names and unreadable folders are input errors, not crashes)."""

from __future__ import annotations

import os
from pathlib import Path

from lambdamuscle.modelfile.errors import ModelFileError

__all__ = ["is_dir", "is_file", "resolve"]

MAX_PATH = 4096


def resolve(base: Path, value, path, what: str = "a file name") -> Path:
    if not isinstance(value, str) or not value.strip():
        raise ModelFileError(f"must be {what} (a non-empty string)", path=path, value=value)
    if "\x00" in value or len(value) > MAX_PATH:
        raise ModelFileError(f"not {what}", path=path, value=value)
    p = Path(value).expanduser() if value.startswith("~") else Path(value)
    return p if p.is_absolute() else base / p


def _stat_ok(p: Path, test) -> bool:
    try:
        return test(os.stat(p).st_mode)
    except (OSError, ValueError):
        return False


def is_file(p: Path) -> bool:
    import stat
    return _stat_ok(p, stat.S_ISREG)


def is_dir(p: Path) -> bool:
    import stat
    return _stat_ok(p, stat.S_ISDIR)
