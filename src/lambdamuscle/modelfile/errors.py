"""Errors and warnings of model files: one line naming the file, the field (a TOML path such
as ``materials[1].parameters.mu``), the value and what is allowed."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = ["ModelFileError", "ModelWarnings", "fmt_path", "fmt_value", "suggest"]


def fmt_path(parts: Sequence[str | int]) -> str:
    """('materials', 1, 'parameters', 'mu') -> 'materials[1].parameters.mu'."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def fmt_value(value, limit: int = 60) -> str:
    """A short TOML-like rendering of a value for messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float) and math.isnan(value):
        text = "nan"
    elif isinstance(value, float) and math.isinf(value):
        text = "inf" if value > 0 else "-inf"
    elif isinstance(value, str):
        text = '"' + value[: 2 * limit].replace("\n", "\\n") + '"'
    elif isinstance(value, dict):
        items = list(value.items())
        text = "{ " + ", ".join(f"{str(k)[:limit]} = {fmt_value(v, 20)}" for k, v in
                                items[:8]) + (", ..." if len(items) > 8 else "") + " }"
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(fmt_value(v, 20) for v in value[:10]) + \
            (", ...]" if len(value) > 10 else "]")
    else:
        text = repr(value)[: 2 * limit]
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def suggest(word, choices: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest choice, or ''."""
    choices = [str(c) for c in choices]
    if len(str(word)) > 100:
        return ""
    close = difflib.get_close_matches(str(word), choices, n=1, cutoff=0.6)
    if not close:
        lower = {c.lower(): c for c in choices}
        close = [lower[c] for c in difflib.get_close_matches(str(word).lower(), list(lower),
                                                             n=1, cutoff=0.6)]
    return f" (did you mean {close[0]!r}?)" if close else ""


class ModelFileError(ValueError):
    """A model file is wrong. ``str()`` is one line: ``FILE: FIELD = VALUE: problem``."""

    _UNSET = object()

    def __init__(self, problem: str, *, file: str | Path | None = None,
                 path: Sequence[str | int] | str = (), value=_UNSET):
        self.problem = " ".join(str(problem).split())
        self.file = None if file is None else str(file)
        self.path = path if isinstance(path, str) else fmt_path(path)
        self.value = value
        super().__init__(self._text())

    def _text(self) -> str:
        head = []
        if self.file:
            head.append(self.file)
        field = self.path
        if field and self.value is not ModelFileError._UNSET:
            field += f" = {fmt_value(self.value)}"
        if field:
            head.append(field)
        return ": ".join([*head, self.problem])

    def with_context(self, file=None, prefix: Sequence[str | int] | str = ()) -> ModelFileError:
        """A copy with the file set (when missing) and the path prefixed."""
        pre = prefix if isinstance(prefix, str) else fmt_path(prefix)
        path = self.path
        if pre:
            path = pre + ("" if not path or path.startswith("[") else ".") + path
        return ModelFileError(self.problem, file=self.file or file, path=path,
                              value=self.value)

    def __str__(self) -> str:
        return self._text()


class ModelWarnings(list):
    """Warnings collected while reading and building a model (one line each, naming the
    model file)."""

    def __init__(self, file=None):
        super().__init__()
        self.file = file

    def add(self, problem: str, *, file=None, path=(), value=ModelFileError._UNSET) -> None:
        self.append(str(ModelFileError(problem, file=file or self.file, path=path,
                                       value=value)))
