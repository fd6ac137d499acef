"""Model files: a whole simulation described in TOML, checked before anything is computed,
run with outputs written as it goes, checkpoints and resume.

    model = load_model("examples/lips_protrusion_hill.toml", overrides=["analysis.t_end=0.05"])
    result = run_model(model, out="out/lips")

Stages: :mod:`.loader` (TOML, overrides, pydantic structure of :mod:`.schema`),
:mod:`.model` (law parameters :mod:`.params`, commands and fibres :mod:`.signals`),
:mod:`.meshbuild` (mesh, sets, fibres; :mod:`.expressions` for ``where`` predicates),
:mod:`.build` (the FE problem), :mod:`.runner` (:mod:`.outputs`, checkpoints,
:mod:`.failure`). Every input error is a :class:`ModelFileError` naming the file and field.
"""

from lambdamuscle.modelfile.defaults import DEFAULTS_TOML
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.meshbuild import build_mesh
from lambdamuscle.modelfile.model import Model, load_model, model_from_dict
from lambdamuscle.modelfile.runner import RunResult, prepare, run_model

__all__ = ["DEFAULTS_TOML", "Model", "ModelFileError", "RunResult", "build_mesh", "load_model",
           "model_from_dict", "prepare", "run_model"]
