"""``lambdamuscle gesture``: its outputs read back with pandas, json and imageio after a
1-step run, and its errors (unknown gesture with the closest name, a missing data folder,
--dt above --t-end) as one line and exit code 1."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import pandas as pd
import pytest

from lambdamuscle.cli.main import main
from lambdamuscle.experiments.gestures import CSV_COLUMNS, JSON_KEYS


@pytest.fixture(scope="module")
def badin():
    from shared_data import require_badin

    return require_badin()


def test_gesture_command_outputs(badin, tmp_path, capsys):
    out = tmp_path / "g"
    rc = main(["gesture", "closure", "--mesh-dir", str(badin), "--model", "hill", "--out",
               str(out), "--t-end", "0.005", "--no-progress", "--frame-every", "1"])
    assert rc == 0, capsys.readouterr().err
    tab = pd.read_csv(out / "gesture.csv")
    assert list(tab.columns) == CSV_COLUMNS and len(tab) == 2
    js = json.loads((out / "gesture.json").read_text())
    for key in (*JSON_KEYS, "muscles", "wall_s"):
        assert key in js
    assert js["muscles"] == ["OOM"]
    assert js["aperture_width_m"] == pytest.approx(tab["aperture_width"].iloc[-1])
    for name in ("views.png", "profile.png", "histories.png"):
        img = imageio.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
        assert img[..., :3].std() > 5   # not a blank picture
    gif = imageio.mimread(out / "gesture.gif")
    assert len(gif) == 2             # rest and the step
    listed = json.loads((out / ".lambdamuscle-files.json").read_text())["files"]
    for name in ("gesture.csv", "gesture.json", "views.png", "gesture.gif"):
        assert name in listed
    # --overwrite replaces the run
    rc = main(["gesture", "closure", "--mesh-dir", str(badin), "--model", "hill", "--out",
               str(out), "--t-end", "0.01", "--no-progress", "--no-figures", "--overwrite"])
    assert rc == 0
    assert len(pd.read_csv(out / "gesture.csv")) == 3


@pytest.mark.parametrize("argv, match", [
    (["closur"], "unknown gesture 'closur' (did you mean 'closure'?)"),
    (["closure", "--t-end", "0.01", "--dt", "0.1"], "--dt 0.1 is larger than --t-end"),
])
def test_gesture_command_errors(badin, tmp_path, capsys, argv, match):
    rc = main(["gesture", *argv[:1], "--mesh-dir", str(badin), "--model", "dfm", "--out",
               str(tmp_path / "x"), *argv[1:]])
    err = capsys.readouterr().err
    assert rc == 1
    assert match in err and err.count("\n") == 1


def test_gesture_command_missing_mesh_dir(tmp_path, capsys):
    rc = main(["gesture", "closure", "--mesh-dir", str(tmp_path / "none"), "--model", "dfm",
               "--out", str(tmp_path / "x")])
    assert rc == 1
    assert "--mesh-dir" in capsys.readouterr().err


@pytest.mark.slow
def test_gesture_command_both_laws(badin, tmp_path, capsys):
    """--model both: OUT/dfm and OUT/hill, their summaries in gesture_both.json and the
    profile of both final shapes."""
    out = tmp_path / "both"
    rc = main(["gesture", "opening", "--mesh-dir", str(badin), "--model", "both", "--out",
               str(out), "--t-end", "0.005", "--no-progress", "--frame-every", "0"])
    assert rc == 0, capsys.readouterr().err
    both = json.loads((out / "gesture_both.json").read_text())
    assert set(both) == {"dfm", "hill"}
    for law in ("dfm", "hill"):
        tab = pd.read_csv(out / law / "gesture.csv")
        assert both[law]["aperture_height_m"] == pytest.approx(tab["aperture_height"].iloc[-1])
    # the jaw opens in both: the gap grows in the first step
    assert both["dfm"]["aperture_height_m"] > both["dfm"]["rest"]["aperture_height_m"]
    img = imageio.imread(out / "profile_both.png")
    assert img.ndim == 3 and img[..., :3].std() > 5
