"""The gesture model files and run_gesture: every file validates and builds on the Badin
face, the settings reach the model, unknown names are refused with the closest one; one
short run (1 step) and its resume in the default suite, the full gestures ``slow`` with
the physical outcome each gesture is for."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from lambdamuscle.experiments.gestures import (
    CSV_COLUMNS,
    GESTURES,
    LAWS,
    gesture_model,
    gesture_model_dict,
    gesture_model_path,
    run_gesture,
)
from lambdamuscle.modelfile.meshbuild import build_mesh


@pytest.fixture(scope="module")
def badin():
    from shared_data import require_badin

    return require_badin()


def test_unknown_gesture_names_the_closest():
    with pytest.raises(ValueError, match="did you mean 'rounding'"):
        gesture_model_path("roundng", "dfm")
    with pytest.raises(ValueError, match="model = 'febio'"):
        gesture_model_path("closure", "febio")


def test_settings_reach_the_model(tmp_path):
    raw = gesture_model_dict("closure", "dfm", tmp_path, t_end=0.02, dt=0.0025)
    a = raw["analysis"]
    assert a["t_end"] == 0.02 and a["dt"] == 0.0025
    assert a["dt_max"] == pytest.approx(0.0025)          # keeps its ratio to dt (1)
    assert a["dt_min"] == pytest.approx(7.8125e-5 / 2)
    assert raw["data_folder"] == str(tmp_path.resolve())
    with pytest.raises(ValueError, match="t_end"):
        gesture_model_dict("closure", "dfm", tmp_path, t_end=-1.0)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", list(GESTURES))
def test_gesture_file_validates_and_builds(badin, name, law):
    """Each file: its muscles exist on the mesh, with the law's command; closure and
    opening move the jaw (closing: negative angle, opening: positive), the others hold
    it; lip contact is on."""
    model = gesture_model(name, law, badin)
    md = build_mesh(model)
    assert model.muscles, "a gesture without muscles"
    for mu in model.muscles:
        assert len(md.cell_sets[mu.cell_set]) > 0
        assert mu.law == law
        start, end = mu.signal(0.0), mu.signal(10.0)
        if law == "dfm":
            assert start == 1.0 and 0.25 <= end < 1.0      # lambda* from rest, shortening
        else:
            assert start == 0.0 and 0.0 < end <= 1.0        # excitation
    rigid = [b for b in model.boundary if b.type == "rigid-motion"]
    if name in ("closure", "opening"):
        assert len(rigid) == 1 and rigid[0].node_set == "mandible"
        final = rigid[0].rigid["angle"](10.0)
        assert (final < 0) if name == "closure" else (final > 0)
        assert abs(math.degrees(final)) <= 15.0
    else:
        assert not rigid
        assert any(b.type == "fixed" and b.node_set == "mandible" for b in model.boundary)
    supports = {b.node_set: b for b in model.boundary if b.type == "support"}
    if rigid:
        # the upper teeth stay; the lower teeth ride on the jaw
        assert supports["upper_teeth_surface"].moves_with is None
        assert supports["lower_teeth_surface"].moves_with == "mandible"
        assert set(md.node_sets["lower_teeth_surface"]) & set(md.node_sets["lips"])
    else:
        assert supports["teeth_surface"].moves_with is None
    factor = 300.0 if name == "closure" else 3000.0
    assert all(b.support["factor"] == factor for b in supports.values())
    assert all(b.support["smoothing"] == pytest.approx(1e-5) for b in supports.values())
    assert [c.name for c in model.spec.contact] == ["lips"]
    # the package's default contact: the augmented Lagrangian at factor 10, 0.05 mm
    (lips,) = model.spec.contact
    assert lips.method == "augmented-lagrangian" and lips.factor is None
    assert lips.penetration_tol == pytest.approx(5e-5)
    # the mandible is the jaw set less nodes other fixed sets hold
    assert set(md.node_sets["mandible"]) <= set(md.node_sets["jaw"])
    assert not set(md.node_sets["mandible"]) & set(md.node_sets["zygomatic"])


def test_short_closure_run_and_resume(badin, tmp_path):
    """1 step of the closure, then resumed for 1 more: gesture.csv (pandas) has the rest
    row and one row per step without repeats; gesture.json the final values and muscles."""
    out = tmp_path / "closure"
    s = run_gesture("closure", badin, "dfm", out, t_end=0.005, progress=False,
                    figures=False)
    tab = pd.read_csv(out / "gesture.csv")
    assert list(tab.columns) == CSV_COLUMNS
    assert np.allclose(tab["time"], [0.0, 0.005])
    rest = tab.iloc[0]
    assert rest["upper_lip_protrusion"] == 0.0 and rest["lower_lip_protrusion"] == 0.0
    assert rest["aperture_height"] == pytest.approx(1.837e-3, abs=1e-5)
    assert rest["aperture_width"] == pytest.approx(0.05144, abs=1e-5)
    # the jaw closes and the OOM contracts: the gap narrows from the first step on
    assert tab["aperture_height"].iloc[-1] < rest["aperture_height"]
    js = json.loads((out / "gesture.json").read_text())
    assert js["muscles"] == ["OOM"] and s["muscles"] == ["OOM"]
    for key, col in [("upper_lip_protrusion_m", "upper_lip_protrusion"),
                     ("aperture_height_m", "aperture_height"),
                     ("aperture_width_m", "aperture_width"),
                     ("max_penetration_m", "max_penetration")]:
        assert js[key] == pytest.approx(tab[col].iloc[-1], rel=1e-9, abs=1e-15)
    assert js["wall_s"] > 0 and js["status"] == "finished"
    # the volumetric lip overlap: the lips are apart but for the slit's ends, where the two
    # surfaces meet (9.4 um at rest, 21 um after this step, at a node beside the right
    # commissure); no frames, no run maximum
    assert 0.0 <= js["lip_overlap_m"] <= 5e-5 and s["lip_overlap_m"] == js["lip_overlap_m"]
    assert js["max_lip_overlap_over_run_m"] is None
    # a fresh run into the folder is refused; resume continues it
    with pytest.raises(ValueError, match="not empty"):
        run_gesture("closure", badin, "dfm", out, t_end=0.005, progress=False,
                    figures=False)
    run_gesture("closure", badin, "dfm", out, t_end=0.01, progress=False, figures=False,
                resume=True)
    tab2 = pd.read_csv(out / "gesture.csv")
    assert np.allclose(tab2["time"], [0.0, 0.005, 0.01])
    assert np.allclose(tab2.iloc[:2].to_numpy(), tab.to_numpy(), rtol=1e-12, atol=0)


# ---------------------------------------------------------------------- full gestures
def _final(badin, tmp_path, name, law):
    s = run_gesture(name, badin, law, tmp_path / f"{name}_{law}", progress=False,
                    figures=False)
    tab = pd.read_csv(tmp_path / f"{name}_{law}" / "gesture.csv")
    return s, tab


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_rounding_protrudes_both_lips(badin, tmp_path, law):
    s, _ = _final(badin, tmp_path, "rounding", law)
    assert s["upper_lip_protrusion_m"] > 0.5e-3
    assert s["lower_lip_protrusion_m"] > 0.5e-3
    assert s["aperture_width_m"] < s["rest"]["aperture_width_m"]   # the corners come in


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_spreading_widens_the_mouth(badin, tmp_path, law):
    s, _ = _final(badin, tmp_path, "spreading", law)
    assert s["aperture_width_m"] > s["rest"]["aperture_width_m"] + 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_closure_ends_in_contact(badin, tmp_path, law):
    """The lips meet (aperture 0); the augmented Lagrangian keeps the lip-lip penetration
    within its 0.05 mm tolerance at every step, and the lips stay within 0.1 mm of the
    teeth (the support's penalty)."""
    s, tab = _final(badin, tmp_path, "closure", law)
    assert s["aperture_height_m"] == 0.0
    assert s["penetration_from"] == "contact"
    assert s["max_lip_lip_penetration_over_run_m"] <= 5e-5 * (1 + 1e-9)
    assert s["max_lip_teeth_penetration_over_run_m"] <= 1e-4
    assert tab["max_penetration"].max() <= 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_opening_opens_the_mouth(badin, tmp_path, law):
    s, _ = _final(badin, tmp_path, "opening", law)
    assert s["aperture_height_m"] > s["rest"]["aperture_height_m"] + 5e-3
