"""File names from a model file, resolved against its data folder without surprises
(NUL bytes, over-long names and unreadable folders are input errors, not crashes), and the
check every input file passes before it is read: a regular file (not a folder, device, FIFO
or socket: ``/dev/zero`` would never end) no larger than its kind's limit (``LIMITS``)."""

from __future__ import annotations

import os
from pathlib import Path

from lambdamuscle.modelfile.errors import ModelFileError

__all__ = ["LIMITS", "check_input_file", "is_dir", "is_file", "resolve"]

MAX_PATH = 4096
MiB = 2**20
#: the largest input file of each kind, in bytes
LIMITS = {
    "model file": 16 * MiB,
    "mesh file": 2048 * MiB,
    "set file": 64 * MiB,
    "polyline file": 64 * MiB,
    "table file": 64 * MiB,
}


def _size(n: int) -> str:
    return f"{n / MiB:.4g} MiB" if n >= MiB else f"{n} bytes"


def input_file_problem(p: Path, kind: str) -> str | None:
    """Why ``p`` cannot be read as a ``kind`` (a key of LIMITS), or None when it can."""
    import stat
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return "no such file"
    except (OSError, ValueError) as exc:
        return f"cannot be read ({getattr(exc, 'strerror', None) or exc})"
    if stat.S_ISDIR(st.st_mode):
        return f"is a folder, not a {kind}"
    if not stat.S_ISREG(st.st_mode):
        return f"not a regular file (a device, pipe or socket); a {kind} must be one"
    limit = LIMITS[kind]
    if st.st_size > limit:
        return f"{_size(st.st_size)}, larger than the {_size(limit)} allowed for a {kind}"
    if not os.access(p, os.R_OK):
        return "cannot be read (permission denied)"
    return None


def check_input_file(p: Path, kind: str, path=(), value=ModelFileError._UNSET) -> Path:
    """``p`` when it is a regular, readable file within the limit of ``kind``; else a
    ModelFileError naming the field ``path``."""
    problem = input_file_problem(p, kind)
    if problem is not None:
        raise ModelFileError(f"{str(p)!r}: {problem}", path=path, value=value)
    return p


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
