"""CSV curves: rows accumulated in memory and rewritten atomically after each append."""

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
            w.writerow([f"{v:.12g}" if isinstance(v, float) else v for v in r])
        return buf.getvalue()

    def flush(self) -> None:
        if self.path is not None:
            atomic_write_text(self.path, self.text())
