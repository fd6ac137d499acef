"""Ready-built models: the Badin face (GIPSA-lab), the built-in lips model, and the model
files of their lip-protrusion runs, bundled with the package (``models/data/*.toml``).

The bundled files are the one definition of those runs: ``lambdamuscle face``, ``fig3`` and
``demo`` run them (with their options as overrides), ``lambdamuscle run`` runs them as any
model file, and ``examples/lips_protrusion_*.toml`` are the lips ones.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

__all__ = ["BUNDLED_MODELS", "bundled_model_dict", "bundled_model_path"]

#: names of the bundled model files (models/data/NAME.toml)
BUNDLED_MODELS = ("lips_dfm", "lips_hill", "badin_face_dfm", "badin_face_hill")


def bundled_model_path(name: str) -> Path:
    """The bundled model file ``name`` (one of :data:`BUNDLED_MODELS`)."""
    if name not in BUNDLED_MODELS:
        raise ValueError(f"bundled model {name!r}: allowed {', '.join(BUNDLED_MODELS)}")
    return Path(str(resources.files(__package__).joinpath("data", f"{name}.toml")))


def bundled_model_dict(name: str) -> dict:
    """The bundled model file ``name`` parsed (a fresh dict, free to change)."""
    return tomllib.loads(bundled_model_path(name).read_text())
