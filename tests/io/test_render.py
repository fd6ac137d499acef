"""Pictures: the midsagittal section against the box's closed-form outline, and quiet
off-screen renders (no X-server complaint, no third-party warnings) that write PNGs."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from lambdamuscle.io import render
from lambdamuscle.mesh.generators import box_mesh


def test_section_of_a_box_is_its_rectangle():
    lx, ly, lz = 0.02, 0.01, 0.03
    md = box_mesh(lx, ly, lz, 4, 2, 3)
    seg = render.midsagittal_section(md, np.zeros_like(md.points), 0.5 * ly)
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()
    assert length == pytest.approx(2 * (lx + lz), rel=1e-12)
    np.testing.assert_allclose(seg[..., 1], 0.5 * ly, atol=1e-15)
    # a uniform shift moves the outline with it
    u = np.tile([-1e-3, 0.0, 2e-3], (md.num_nodes, 1))
    moved = render.midsagittal_section(md, u, 0.5 * ly)
    assert moved[..., 0].min() == pytest.approx(-1e-3, abs=1e-15)
    assert moved[..., 2].max() == pytest.approx(lz + 2e-3, rel=1e-12)


def test_headless_vtk_picks_egl_only_without_a_display(monkeypatch):
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW", raising=False)
    monkeypatch.setenv("DISPLAY", ":0")
    render.headless_vtk()
    assert "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ
    monkeypatch.delenv("DISPLAY")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(render.ctypes.util, "find_library", lambda name: "libEGL.so.1")
    render.headless_vtk()
    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkEGLRenderWindow"
    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    render.headless_vtk()  # a user's choice stays
    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkOSOpenGLRenderWindow"


SCRIPT = """
import sys, warnings
warnings.simplefilter("always")
import numpy as np
from lambdamuscle.models.face_setup import lips_setup
from lambdamuscle.io.render import plot_midsagittal_profile, render_views
s = lips_setup(1)
p = s.mesh.points
u = np.zeros_like(p)
u[:, 0] = -1e-3 * np.exp(-((p[:, 1] / 0.02) ** 2))
shapes = [("DFM", p, u), ("Hill", p, 0.8 * u)]
render_views(s, shapes, sys.argv[1] + "/views.png", title="lips")
plot_midsagittal_profile(s, shapes, sys.argv[1] + "/profile.png")
"""


def test_renders_write_pngs_quietly(tmp_path):
    """Without a display (as on a cluster node) and with every warning shown."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "X server" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr[-3000:]
    for name in ("views.png", "profile.png"):
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000, name
    import matplotlib.image as mpimg

    img = mpimg.imread(tmp_path / "views.png")
    assert img.shape[:2] == (1120, 1300)  # two rows of front and side views
    assert img[..., :3].std() > 0.05  # something drawn, not a blank page
