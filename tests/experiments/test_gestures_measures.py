"""The lip measures (experiments/lip_measures.py) on a synthetic mouth with known answers:
two blocks (upper and lower lip, 10 mm deep, 30 mm wide, 5 mm high) with a slit of g = 2 mm
between them at z = 0, moved by known rigid motions and shears; and the Badin face's
landmarks (its commissures, the rest aperture)."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle.experiments.lip_measures import lip_landmarks, measure_lips
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.meshdata import MeshData

D, W, H, G = 0.010, 0.015, 0.005, 0.002


def _mouth() -> tuple[MeshData, np.ndarray, np.ndarray]:
    """(mesh, upper-lip node mask, lower-lip node mask) of the two blocks."""
    up = box_mesh(D, 2 * W, H, 5, 4, 2, origin=(0.0, -W, G / 2))
    lo = box_mesh(D, 2 * W, H, 5, 4, 2, origin=(0.0, -W, -G / 2 - H))
    pts = np.vstack([up.points, lo.points])
    cells = np.vstack([up.cells, lo.cells + len(up.points)])
    md = MeshData(pts, cells, "hexahedron")
    n = len(up.points)
    upper = np.arange(len(pts)) < n
    return md, upper, ~upper


def _commissures(md: MeshData) -> tuple[int, int]:
    p = md.points
    left = int(np.argmin(np.linalg.norm(p - [0.0, -W, G / 2], axis=1)))
    right = int(np.argmin(np.linalg.norm(p - [0.0, W, G / 2], axis=1)))
    return left, right


@pytest.fixture(scope="module")
def mouth():
    md, upper, lower = _mouth()
    return md, upper, lower, lip_landmarks(md, 0.0, _commissures(md))


def test_rest(mouth):
    md, _, _, lm = mouth
    m = measure_lips(lm, md.points)
    assert m["upper_lip_protrusion"] == 0.0 and m["lower_lip_protrusion"] == 0.0
    assert m["aperture_height"] == pytest.approx(G, rel=1e-12)
    assert m["aperture_width"] == pytest.approx(2 * W, rel=1e-12)
    assert m["crossing"] == 0.0


def test_upper_lip_forward_and_down(mouth):
    """Upper lip 1.5 mm forward (-x), 0.5 mm down: protrusion 1.5 mm, aperture 1.5 mm."""
    md, upper, _, lm = mouth
    x = md.points.copy()
    x[upper] += [-1.5e-3, 0.0, -0.5e-3]
    m = measure_lips(lm, x)
    assert m["upper_lip_protrusion"] == pytest.approx(1.5e-3, rel=1e-12)
    assert m["lower_lip_protrusion"] == pytest.approx(0.0, abs=1e-15)
    assert m["aperture_height"] == pytest.approx(G - 0.5e-3, rel=1e-9)


def test_retraction_is_negative(mouth):
    md, _, lower, lm = mouth
    x = md.points.copy()
    x[lower] += [0.7e-3, 0.0, 0.0]
    assert measure_lips(lm, x)["lower_lip_protrusion"] == pytest.approx(-0.7e-3, rel=1e-12)


def test_crossing_lips_aperture_zero(mouth):
    """Upper lip pushed 2.3 mm down: the surfaces cross by 0.3 mm, aperture 0."""
    md, upper, _, lm = mouth
    x = md.points.copy()
    x[upper, 2] -= G + 0.3e-3
    m = measure_lips(lm, x)
    assert m["aperture_height"] == 0.0
    assert m["crossing"] == pytest.approx(0.3e-3, rel=1e-9)


def test_sheared_lower_lip_smallest_gap_at_the_back(mouth):
    """Lower lip sheared z += s x (s = 0.1): gap g - s x, smallest at x = D: g - s D."""
    md, _, lower, lm = mouth
    x = md.points.copy()
    x[lower, 2] += 0.1 * x[lower, 0]
    assert measure_lips(lm, x)["aperture_height"] == pytest.approx(G - 0.1 * D, rel=1e-9)


def test_lips_apart_in_x_nearest_nodes(mouth):
    """Lower lip moved back by D + e: no common x; the gap is the nodes' distance."""
    md, _, lower, lm = mouth
    e = 1e-3
    x = md.points.copy()
    x[lower, 0] += D + e
    assert measure_lips(lm, x)["aperture_height"] == pytest.approx(np.hypot(e, G), rel=1e-9)


def test_width_follows_the_commissures(mouth):
    md, _, _, lm = mouth
    x = md.points.copy()
    x[:, 1] *= 0.9
    x[:, 0] += 0.002 * np.abs(x[:, 1]) / W   # corners drawn back: width stays lateral
    assert measure_lips(lm, x)["aperture_width"] == pytest.approx(1.8 * W, rel=1e-12)


def test_missing_commissure_sets_refused():
    md, _, _ = _mouth()
    with pytest.raises(ValueError, match="commissure_left"):
        lip_landmarks(md, 0.0)


def test_badin_face_landmarks(require_badin_dir):
    from lambdamuscle.models.badin_face import load_badin_face

    f = load_badin_face(require_badin_dir)
    md = f.mesh
    left, right = md.node_sets["commissure_left"][0], md.node_sets["commissure_right"][0]
    p = md.points
    # the lateral ends of the slit, symmetric, near the slit height, 45-55 mm apart (adult
    # mouth widths at rest)
    assert p[left, 1] < 0 < p[right, 1]
    assert p[left, 1] == pytest.approx(-p[right, 1], rel=1e-6)
    assert abs(p[left, 2] - f.z_slit) < 3e-3
    m = measure_lips(lip_landmarks(md, f.z_slit), p)
    assert 0.045 <= m["aperture_width"] <= 0.055
    # the mouth is slightly open at rest: 1.84 mm at the midline
    assert m["aperture_height"] == pytest.approx(1.837e-3, abs=0.01e-3)
    assert m["upper_lip_protrusion"] == 0.0


@pytest.fixture
def require_badin_dir():
    from shared_data import require_badin

    return require_badin()
