"""The model-file schema and the Python objects it serialises cannot drift: every default of
the schema is the default of the dataclass or signature it fills in, the step sizes follow
the stepper's own rule, --print-defaults states the schema's defaults, and the bundled
model files are what the face commands and the examples run."""

from __future__ import annotations

import dataclasses
import inspect
import re
import tomllib

import pytest

from lambdamuscle.fem.boundary import UnilateralSupport
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.solid import SolidProblem
from lambdamuscle.modelfile import DEFAULTS_TOML, load_model, model_from_dict
from lambdamuscle.modelfile.schema import AnalysisSpec, NewtonSpec, SupportBC
from lambdamuscle.models import BUNDLED_MODELS, bundled_model_dict, bundled_model_path
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl
from shared_data import REPO


def _dataclass_defaults(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def _signature_defaults(fn) -> dict:
    return {k: p.default for k, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _schema_defaults(model) -> dict:
    return {k: f.default for k, f in model.model_fields.items()}


#: analysis.newton keys that are not NewtonOptions fields, and who reads them instead
NEWTON_SPEC_ONLY = {"continuation": "the runner: solvers.continuation.ContinuedProblem"}


def test_newton_spec_is_newton_options():
    spec, opts = _schema_defaults(NewtonSpec), _dataclass_defaults(NewtonOptions)
    for key in NEWTON_SPEC_ONLY:
        assert key in spec and key not in opts, key
        spec.pop(key)
    assert set(spec) <= set(opts), set(spec) - set(opts)
    for key, value in spec.items():
        assert value == opts[key], key


def test_analysis_spec_defaults_are_those_of_the_objects_it_builds():
    spec = _schema_defaults(AnalysisSpec)
    targets = {"StepControl": _dataclass_defaults(StepControl),
               "Dynamics": _signature_defaults(Dynamics.__init__),
               "SolidProblem": _signature_defaults(SolidProblem.__init__)}
    checked = set()
    for name, defaults in targets.items():
        for key in set(spec) & set(defaults):
            if key in ("dt_min", "dt_max", "newton"):  # the rule (below), NewtonSpec (above)
                continue
            want = list(defaults[key]) if isinstance(defaults[key], tuple) else defaults[key]
            assert spec[key] == want, f"analysis.{key} vs {name}.{key}"
            checked.add(key)
    assert {"t_end", "dt", "grow", "cut", "easy_iterations", "scheme", "rho_inf",
            "rayleigh_alpha", "rayleigh_beta", "initial_acceleration", "predictor",
            "formulation", "variations", "quadrature_degree", "point_masses"} <= checked


def test_support_defaults_are_unilateral_support_defaults():
    spec, opts = _schema_defaults(SupportBC), _dataclass_defaults(UnilateralSupport)
    for key in ("normal", "penalty", "modulus", "factor", "origin", "facing"):
        assert spec[key] == opts[key], key


@pytest.mark.parametrize("t_end,dt,dt_min,dt_max", [(1.0, 0.1, None, None),
                                                    (2.0, 1e-7, None, None),
                                                    (1.0, 0.1, 1e-3, 0.2)])
def test_step_sizes_follow_the_stepper_rule(t_end, dt, dt_min, dt_max):
    a = AnalysisSpec.model_validate({"t_end": t_end, "dt": dt, "dt_min": dt_min,
                                     "dt_max": dt_max})
    ref = StepControl(t_end=t_end, dt=dt, dt_min=dt_min, dt_max=dt_max)
    assert (a.dt_min_value, a.dt_max_value) == (ref.dt_min, ref.dt_max)


def _commented_analysis_defaults(text: str) -> dict:
    """The ``# key = value`` lines of --print-defaults' [analysis] section."""
    section = text.split("\n[analysis]\n", 1)[1].split("\n[", 1)[0]
    out = {}
    for line in section.splitlines():
        m = re.match(r"^# ([a-z_]+) = (\"[^\"]*\"|[0-9.e+-]+)\s", line + " ")
        if m:
            out[m.group(1)] = tomllib.loads(f"v = {m.group(2)}")["v"]
    return out


def test_print_defaults_states_the_schema_defaults():
    raw = tomllib.loads(DEFAULTS_TOML)
    newton = _schema_defaults(NewtonSpec)
    for key, value in raw["analysis"]["newton"].items():
        assert value == newton[key], f"analysis.newton.{key}"
    analysis = _schema_defaults(AnalysisSpec)
    given = {k: v for k, v in raw["analysis"].items() if k != "newton"}
    commented = _commented_analysis_defaults(DEFAULTS_TOML)
    assert {"scheme", "rho_inf", "density", "rayleigh_alpha", "rayleigh_beta",
            "initial_acceleration", "predictor"} <= set(commented)
    for key, value in (given | commented).items():
        if analysis[key] is None:  # dt_min, dt_max, quadrature_degree: a rule, not a value
            continue
        assert value == analysis[key], f"analysis.{key}"


@pytest.mark.parametrize("name", BUNDLED_MODELS)
def test_bundled_models_validate(name, tmp_path):
    raw = bundled_model_dict(name)
    if name.startswith("badin"):
        from shared_data import require_badin
        raw["data_folder"] = str(require_badin())
    model = model_from_dict(raw, bundled_model_path(name))
    assert not model.warnings, model.warnings
    assert bundled_model_path(name).is_file()


def test_dfm_and_hill_files_differ_only_in_the_muscle_law():
    for face in ("lips", "badin_face"):
        dfm, hill = bundled_model_dict(f"{face}_dfm"), bundled_model_dict(f"{face}_hill")
        for raw in (dfm, hill):
            raw.pop("title")
            for key in ("law", "parameters", "command", "command_is"):
                raw["muscles"][0].pop(key, None)
        assert dfm == hill, face


def test_lips_examples_are_the_bundled_files():
    for law in ("dfm", "hill"):
        example = REPO / "examples" / f"lips_protrusion_{law}.toml"
        assert example.resolve() == bundled_model_path(f"lips_{law}").resolve()
        assert load_model(example).spec == model_from_dict(
            bundled_model_dict(f"lips_{law}"), bundled_model_path(f"lips_{law}")).spec


def test_calibrated_lambda_lives_in_the_bundled_files():
    from lambdamuscle.experiments.protrusion import ProtrusionSettings, dfm_final_lambda
    from lambdamuscle.models.face_setup import lips_setup

    lips = lips_setup(1)
    assert bundled_model_dict("lips_dfm")["muscles"][0]["command"][-1][1] == 0.70
    assert bundled_model_dict("badin_face_dfm")["muscles"][0]["command"][-1][1] == 0.65
    assert dfm_final_lambda(lips, ProtrusionSettings()) == 0.70
    assert dfm_final_lambda(lips, ProtrusionSettings(dfm_lambda_final=0.8)) == 0.8


def test_run_takes_a_bundled_model_by_name(capsys, tmp_path, monkeypatch):
    from lambdamuscle.cli.run_cmd import main

    monkeypatch.chdir(tmp_path)  # no file of that name here
    assert main(["lips_hill", "--check"]) == 0
    assert "valid (400 hexahedron cells" in capsys.readouterr().err


def _comment_block(start: str, stop: str) -> dict:
    """``name = value`` pairs (numbers, booleans, the first of "a" | "b") of the comment lines
    of --print-defaults from the one starting with ``start`` to the one before ``stop``."""
    lines = DEFAULTS_TOML.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(start))
    j = next(k for k, ln in enumerate(lines) if k > i and ln.startswith(stop))
    text = " ".join(ln.lstrip("# ") for ln in lines[i:j])
    out = {}
    for m in re.finditer(r"([a-z_0-9]+) = (\"[^\"]*\"|true|false|[0-9][0-9.e+-]*)", text):
        out[m.group(1)] = tomllib.loads(f"v = {m.group(2)}")["v"]
    return out


def test_print_defaults_states_the_muscle_law_defaults():
    from lambdamuscle.muscle.params import DFMParams, HillParams

    for law, cls, start, stop in (("dfm", DFMParams, "# dfm:", "# hill:"),
                                  ("hill", HillParams, "# hill:", "parameters =")):
        stated = _comment_block(start, stop)
        defaults = _dataclass_defaults(cls)
        assert len(stated) >= 5, (law, stated)
        for key, value in stated.items():
            assert value == defaults[key], f"{law}.{key}: --print-defaults says {value!r}"


def test_print_defaults_states_the_generator_defaults():
    from lambdamuscle.modelfile.meshbuild import GENERATOR_PARAMETERS

    for gen, start, stop in (("box", "# box:", "# fusiform:"),
                             ("fusiform", "# fusiform:", "# lips:"),
                             ("lips", "# lips:", "lx =")):
        stated = _comment_block(start, stop)
        table = {k: d for k, (_, d) in GENERATOR_PARAMETERS[gen].items()}
        assert len(stated) >= 2, (gen, stated)
        for key, value in stated.items():
            assert value == table[key], f"{gen}.{key}: --print-defaults says {value!r}"


def test_the_badin_face_setup_states_what_its_model_file_holds():
    from lambdamuscle.models.face_setup import badin_setup
    from shared_data import require_badin

    setup = badin_setup(require_badin())
    raw = bundled_model_dict("badin_face_hill")
    supports = [b for b in raw["boundary"] if b["type"] == "support"]
    assert setup.teeth == "contact" and len(supports) == 1
    assert supports[0]["node_set"] == setup.teeth_set
    assert (tuple(supports[0]["facing"]["direction"]), supports[0]["facing"]["min_cos"]) == \
        setup.teeth_facing
    fixed = tuple(b["node_set"] for b in raw["boundary"] if b["type"] == "fixed")
    assert fixed == setup.fixed_sets
