"""Lazy exports of a package: names resolved from their modules on first use (PEP 562), so
that importing a package does not import DOLFINx before it is needed."""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, tuple[str, str]]):
    """(``__getattr__``, ``__dir__``, ``__all__``) for a package's namespace."""

    def getattr_(name: str):
        try:
            module, attr = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(module), attr)

    def dir_():
        return sorted(exports)

    return getattr_, dir_, sorted(exports)


def names_from(module: str, *names: str, **aliases: str) -> dict[str, tuple[str, str]]:
    """{name: (module, name)} plus {alias: (module, name)}."""
    out = {n: (module, n) for n in names}
    out.update({a: (module, n) for a, n in aliases.items()})
    return out
