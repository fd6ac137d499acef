"""Figures 1 and 2: CSV layout, the tissue shift the paper reports, the cap in Figure 2."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from lambdamuscle.cli.main import main
from lambdamuscle.experiments.figures import FigureSettings, figure1, figure2


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def fig1(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig1")
    s = FigureSettings(points=17, lambda_stars=(0.8, 1.2))
    return out, figure1(s, out)


def test_fig1_csv(fig1):
    out, _ = fig1
    rows = _rows(out / "fig1.csv")
    assert list(rows[0]) == ["model", "lambda_star", "stretch", "P11_Pa"]
    assert {r["model"] for r in rows} == {"dfm", "dfm+passive"}
    assert len(rows) == 2 * 2 * 17
    assert (out / "fig1.png").stat().st_size > 10_000


def test_fig1_shift_right_below_rest_left_above(fig1):
    _, summary = fig1
    by = {s["lambda_star"]: s["shift"] for s in summary["shifts"]}
    assert by[0.8] > 0.0  # the tissue's compression resists: shifted right
    assert by[1.2] < 0.0  # the tissue's tension adds: shifted left


def test_fig1_dfm_alone_is_the_raw_law(fig1):
    out, summary = fig1
    rows = [r for r in _rows(out / "fig1.csv") if r["model"] == "dfm"
            and float(r["lambda_star"]) == 0.8]
    lam = np.array([float(r["stretch"]) for r in rows])
    P = np.array([float(r["P11_Pa"]) for r in rows])
    k = summary["k"]
    raw = 1e5 * (np.exp(k * np.maximum(lam - 0.8, 0)) - 1)
    matrix = 10.0 * (lam - lam**-2)  # negligible neo-Hookean, mu = 1e-4 sigma_max
    np.testing.assert_allclose(P, raw + matrix, rtol=1e-3, atol=1.0)


def test_fig2_cap_and_csv(tmp_path):
    s = FigureSettings(points=17, lambda_stars=(0.8, 1.1), activations=(0.5, 1.0))
    summary = figure2(s, tmp_path)
    rows = _rows(tmp_path / "fig2.csv")
    assert list(rows[0]) == ["model", "level", "stretch", "P11_Pa"]
    assert {r["model"] for r in rows} == {"hill", "dfm"}
    assert summary["max_dfm_over_mvc"] < 1.001  # the cap holds
    # above rest length the Hill curves fall (f_L) while the late-recruited DFM rises
    comp = {c["lambda_star"]: c for c in summary["comparisons"]}
    assert comp[1.1]["dfm_slope_above_rest"] > 0 > comp[1.1]["hill_slope_above_rest"]


def test_fig1_command(tmp_path, capsys):
    assert main(["fig1", "--out", str(tmp_path), "--points", "5"]) == 0
    assert (tmp_path / "fig1.csv").exists() and (tmp_path / "fig1_summary.json").exists()


def test_stretches_hold_every_kink_once():
    s = FigureSettings(points=5, lambda_stars=(0.73, 0.8, 1.4, 1.5))
    lam = s.stretches
    # 0.6 0.8 1.0 1.2 1.4 and the kink 0.73 (0.8 and 1.4 are there already, 1.5 is outside)
    np.testing.assert_allclose(lam, [0.6, 0.73, 0.8, 1.0, 1.2, 1.4])
    d = FigureSettings()
    lam = d.stretches  # the default grid (step 0.01) holds each lambda* already: no doubles
    assert lam.size == d.points and np.all(np.diff(lam) > 0)
    assert all(np.isclose(lam, ls, rtol=0, atol=1e-12).sum() == 1 for ls in d.lambda_stars)
    assert FigureSettings(points=41, lambda_stars=(0.77,)).stretches.size == 42


def test_fig2_kink_drawn_at_lambda_star(tmp_path):
    """The DFM curve's corner is sampled: zero (the negligible matrix only) at lambda*, and
    rising with the exact onset slope just after it."""
    s = FigureSettings(points=9, lambda_stars=(0.93,), activations=(1.0,))
    figure2(s, tmp_path)
    rows = [r for r in _rows(tmp_path / "fig2.csv") if r["model"] == "dfm"]
    lam = np.array([float(r["stretch"]) for r in rows])
    P = np.array([float(r["P11_Pa"]) for r in rows])
    i = int(np.flatnonzero(np.isclose(lam, 0.93))[0])
    assert abs(P[i]) < 1e-3 * s.sigma_max  # the matrix (mu = 1e-4 sigma_max) only
    assert P[i + 1] > 0.05 * s.sigma_max


def test_figure_jsons_and_csvs_have_no_negative_zero(fig1):
    out, _ = fig1
    for name in ("fig1.csv", "fig1_summary.json"):
        text = (out / name).read_text()
        assert "-0," not in text and "-0\n" not in text and "-0.0," not in text, name
