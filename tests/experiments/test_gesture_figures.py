"""histories.png of a gesture (experiments/gesture_figures.py): drawn from gesture.csv rows,
read back as an image; the lip-lip and lips-teeth penetrations drawn apart when given."""

from __future__ import annotations

import numpy as np
from PIL import Image

from lambdamuscle.experiments.gesture_figures import plot_histories


def _rows(n: int = 41) -> tuple[list[list[float]], list[tuple[float, float]]]:
    t = np.linspace(0.0, 0.4, n)
    ramp = np.minimum(t / 0.15, 1.0)
    rows = [[ti, 1e-3 * r, 2e-3 * r, 1.8e-3 * (1 - r), 0.0514 - 2e-3 * r, 8e-5 * r]
            for ti, r in zip(t, ramp, strict=True)]
    split = [(4e-5 * r, 8e-5 * r) for r in ramp]
    return rows, split


def _curves(t):
    return [("OOM", "lambda*", 1.0 - 0.3 * np.minimum(t / 0.15, 1.0)),
            ("jaw", "jaw", -1.5 * np.minimum(t / 0.15, 1.0))]


def test_histories_png_with_and_without_the_split(tmp_path):
    rows, split = _rows()
    tc = np.linspace(0.0, 0.4, 400)
    plain, apart = tmp_path / "plain.png", tmp_path / "apart.png"
    plot_histories(rows, _curves(tc), "closure /p/", plain, "dfm")
    plot_histories(rows, _curves(tc), "closure /p/", apart, "dfm", split=split,
                   tolerance=5e-5)
    a = np.asarray(Image.open(plain).convert("RGB"), dtype=float)
    b = np.asarray(Image.open(apart).convert("RGB"), dtype=float)
    assert a.shape == b.shape and a.shape[0] > 500 and a.shape[1] > 500
    assert a.std() > 10  # not blank
    assert np.abs(a - b).mean() > 0.1  # panel d) differs: two curves and the marks
    # a split of the wrong length (a resumed run) falls back to the maximum
    same = tmp_path / "same.png"
    plot_histories(rows, _curves(tc), "closure /p/", same, "dfm", split=split[:-1],
                   tolerance=5e-5)
    c = np.asarray(Image.open(same).convert("RGB"), dtype=float)
    assert np.abs(a - c).max() == 0.0


def test_histories_png_marks_the_volumetric_overlap(tmp_path):
    rows, split = _rows()
    tc = np.linspace(0.0, 0.4, 400)
    without, marked = tmp_path / "without.png", tmp_path / "marked.png"
    plot_histories(rows, _curves(tc), "closure /p/", without, "dfm", split=split,
                   tolerance=5e-5)
    plot_histories(rows, _curves(tc), "closure /p/", marked, "dfm", split=split,
                   tolerance=5e-5, overlaps=[(0.1, 2e-5), (0.2, 6e-5), (0.4, 3e-5)])
    a = np.asarray(Image.open(without).convert("RGB"), dtype=float)
    b = np.asarray(Image.open(marked).convert("RGB"), dtype=float)
    assert a.shape == b.shape
    diff = np.argwhere(np.abs(a - b).sum(axis=2) > 30)
    # only panel d) (the right column, middle row) changes
    h, w = a.shape[:2]
    assert len(diff) > 20
    assert diff[:, 1].min() > w // 2 and h // 3 < np.median(diff[:, 0]) < 2 * h // 3
