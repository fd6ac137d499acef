"""CSV curves: rows accumulated in memory and rewritten atomically after each append.

Floats are written with 12 significant digits and never as ``-0`` (a signed zero reads as
a sign where there is none); :func:`clean_json` does the same for JSON summaries.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

from lambdamuscle.io.atomic import atomic_write_text


class CsvTable:
    def __init__(self, path: str | Path | None, columns: Sequence[str]):
        self.path = Path(path) if path is not None else None
        self.columns = list(columns)
        self.rows: list[list] = []

    def append(self, row: Sequence, flush: bool = True) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"row of {len(row)} values for {len(self.columns)} columns")
        self.rows.append(list(row))
        if flush:
            self.flush()

    def text(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_number(v) if isinstance(v, float) else v for v in r])
        return buf.getvalue()

    def flush(self) -> None:
        if self.path is not None:
            atomic_write_text(self.path, self.text())


def _number(v: float) -> str:
    return f"{v + 0.0:.12g}"  # -0.0 + 0.0 is +0.0


def clean_json(obj):
    """``obj`` with every float -0.0 made 0.0 and NumPy scalars made Python numbers (for
    ``json.dumps``); dicts, lists and tuples are copied."""
    if isinstance(obj, dict):
        return {k: clean_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean_json(v) for v in obj]
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    try:
        f = float(obj)
    except (TypeError, ValueError):
        return obj
    if isinstance(obj, float) or hasattr(obj, "dtype") and obj.dtype.kind == "f":
        return f + 0.0
    return int(obj) if hasattr(obj, "dtype") and obj.dtype.kind in "iu" else obj
