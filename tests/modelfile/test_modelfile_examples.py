"""The shipped examples and --print-defaults: they validate, and the runnable ones give what
the hand-built experiments give (lips protrusion, the antagonist pair, the DFM cube)."""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel

from lambdamuscle import analytic
from lambdamuscle.modelfile import DEFAULTS_TOML, build_mesh, load_model, model_from_dict, run_model
from lambdamuscle.modelfile.schema import ModelSpec
from shared_data import REPO, require_badin

EXAMPLES = REPO / "examples"
#: every shipped model file validates (a renamed parameter in one of them is caught here)
NAMES = sorted(p.stem for p in EXAMPLES.glob("*.toml"))


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


@pytest.mark.parametrize("name", NAMES)
def test_example_validates(name):
    overrides = []
    if "data_folder" in (EXAMPLES / f"{name}.toml").read_text():
        overrides = [f"data_folder=\"{require_badin()}\""]
    model = load_model(EXAMPLES / f"{name}.toml", overrides)
    assert not model.warnings, model.warnings
    md = build_mesh(model)
    assert md.num_cells > 0 and md.cell_fibres is not None


def test_badin_example_default_folder_is_the_shared_data():
    text = (EXAMPLES / "badin_face_hill.toml").read_text()
    assert 'data_folder = "../../shared/data/badin-face"' in text
    if (REPO.parent / "shared/data/badin-face").is_dir():
        model = load_model(EXAMPLES / "badin_face_hill.toml")
        assert model.data_folder.resolve() == (REPO.parent / "shared/data/badin-face").resolve()


@pytest.mark.slow
def test_badin_example_matches_the_face_experiment(tmp_path):
    from lambdamuscle.experiments.protrusion import (
        LipProbe,
        ProtrusionSettings,
        protrusion_simulation,
    )
    from lambdamuscle.models.face_setup import badin_setup
    from lambdamuscle.solvers.stepping import run_steps

    folder = require_badin()
    model = load_model(EXAMPLES / "badin_face_hill.toml",
                       [f"data_folder=\"{folder}\"", "analysis.t_end=0.1"])
    assert run_model(model, out=tmp_path, progress=False).status == "finished"
    last = _rows(tmp_path / "results.csv")[-1]
    setup = badin_setup(folder)
    s = ProtrusionSettings(model="hill", t_end=0.1, show_progress=False)
    sim, control = protrusion_simulation(setup, s)
    pr = sim.problem
    probe = LipProbe(pr, setup.mesh.points[[setup.upper_lip_node, setup.lower_lip_node]])
    run_steps(pr, control)
    np.testing.assert_allclose([last["upper_lip_ux_m"], last["lower_lip_ux_m"]], probe.values(),
                               rtol=1e-9)


def _fields(model_cls: type[BaseModel], prefix=""):
    for name, f in model_cls.model_fields.items():
        yield prefix + name
        ann = f.annotation
        for sub in (ann, *getattr(ann, "__args__", ())):
            if isinstance(sub, type) and issubclass(sub, BaseModel):
                yield from _fields(sub, prefix + name + ".")


def test_defaults_are_complete_and_valid(tmp_path):
    raw = tomllib.loads(DEFAULTS_TOML)
    model = model_from_dict(raw, tmp_path / "defaults.toml")
    assert not model.warnings
    text = DEFAULTS_TOML
    for path in _fields(ModelSpec):
        key = path.rsplit(".", 1)[-1]
        assert f"{key} =" in text or f"[{path}]" in text or f"[[{path}]]" in text, path
    spec = ModelSpec.model_validate(raw)
    # the values shown are the defaults (where the file sets a key the schema defaults)
    assert spec.analysis.newton == ModelSpec.model_fields["analysis"].default.newton
    for key in ("grow", "cut", "easy_iterations", "formulation", "variations", "t_end", "dt"):
        assert getattr(spec.analysis, key) == getattr(type(spec.analysis)(), key), key
    for key in ("csv_every", "xdmf_every", "checkpoint_every", "keep_checkpoints"):
        assert getattr(spec.output, key) == getattr(type(spec.output)(), key), key


def test_defaults_run(runner):
    rc, out, _ = runner.run("--print-defaults")
    assert rc == 0 and out == DEFAULTS_TOML
    p = runner.write(out, "defaults.toml")
    rc, _, err = runner.run(p, "--no-progress", "--set", "analysis.t_end=0.3")
    assert rc == 0, err
    rows = _rows(runner.tmp / "out" / "defaults" / "results.csv")
    assert rows[-1]["time_s"] == pytest.approx(0.3) and rows[-1]["tip_ux_m"] < -1e-5
    # the same run with UFL's automatic tangent: the same answers (to the Newton tolerance)
    rc, _, err = runner.run(p, "--no-progress", "--set", "analysis.t_end=0.3", "--set",
                            "analysis.variations=automatic", "--out", "auto")
    assert rc == 0, err
    auto = _rows(runner.tmp / "auto" / "results.csv")
    assert auto[-1]["tip_ux_m"] == pytest.approx(rows[-1]["tip_ux_m"], rel=1e-8)
    # the same run factorising the whole tangent instead of the reduced system
    rc, _, err = runner.run(p, "--no-progress", "--set", "analysis.t_end=0.3", "--set",
                            "analysis.newton.linear_system=full", "--out", "full")
    assert rc == 0, err
    full = _rows(runner.tmp / "full" / "results.csv")
    assert full[-1]["tip_ux_m"] == pytest.approx(rows[-1]["tip_ux_m"], rel=1e-8)


# ------------------------------------------------------------------------------ runs
@pytest.mark.parametrize("law", ["hill", "dfm"])
def test_lips_examples_match_the_protrusion_experiment(tmp_path, law):
    from lambdamuscle.experiments.protrusion import (
        LipProbe,
        ProtrusionSettings,
        protrusion_simulation,
    )
    from lambdamuscle.models.face_setup import lips_setup
    from lambdamuscle.solvers.stepping import run_steps

    t_end = 0.04
    model = load_model(EXAMPLES / f"lips_protrusion_{law}.toml", [f"analysis.t_end={t_end}"])
    res = run_model(model, out=tmp_path / "run", progress=False)
    assert res.status == "finished" and res.steps == 8
    rows = _rows(tmp_path / "run" / "results.csv")

    setup = lips_setup(1)
    s = ProtrusionSettings(model=law, t_end=t_end, show_progress=False, dfm_lambda_final=0.7)
    sim, control = protrusion_simulation(setup, s)
    pr = sim.problem
    probe = LipProbe(pr, setup.mesh.points[[setup.upper_lip_node, setup.lower_lip_node]])
    ref = []
    run_steps(pr, control, on_step=lambda r: ref.append(probe.values()))
    got = np.array([[r["upper_lip_ux_m"], r["lower_lip_ux_m"]] for r in rows[1:]])
    np.testing.assert_allclose(got, np.array(ref), rtol=1e-9, atol=1e-15)
    assert got[-1, 0] < -1e-6  # protrusion towards -x


def test_antagonist_example_matches_the_antagonist_experiment(tmp_path):
    from lambdamuscle.experiments.antagonist import AntagonistSettings, run_antagonist_3d

    res = run_model(load_model(EXAMPLES / "antagonist.toml"), out=tmp_path, progress=False)
    assert res.status == "finished"
    last = _rows(tmp_path / "results.csv")[-1]
    ref = run_antagonist_3d(AntagonistSettings(r=0.05, c=0.05))
    assert last["junction_ux_m"] / 0.03 == pytest.approx(ref["x_3d"], rel=1e-9)
    assert last["wall_Rx_N"] == pytest.approx(-ref["force_N"], rel=1e-6)


def test_material_test_example_against_the_closed_form(tmp_path):
    res = run_model(load_model(EXAMPLES / "material_test_dfm.toml"), out=tmp_path,
                    progress=False)
    assert res.status == "finished"
    rows = _rows(tmp_path / "results.csv")[1:]
    lam = 1.0 + np.array([r["end_ux_m"] for r in rows]) / 1e-3
    force = -np.array([r["wall_Rx_N"] for r in rows])

    def s(lam_bar):  # the uncapped DFM at rest (quasi-static): sigma_max (e^{k (lam - 0.9)} - 1)
        return 1e5 * (np.exp(3.36 * max(lam_bar - 0.9, 0.0)) - 1.0)

    ref = analytic.uniaxial("neo-hookean", {"mu": 100.0, "kappa": 1e8}, lam,
                            extra_fibre_stress=s)
    np.testing.assert_allclose(force, ref.P11 * 1e-6, rtol=1e-8)  # N on the 1 mm^2 face
