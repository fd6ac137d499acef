"""Pictures of face meshes: off-screen pyvista views and a matplotlib midsagittal profile.

On the face models forward (anterior) is -x, up is +z and the midsagittal plane is y = 0 (the
lip points'); protrusion is -u_x, forward positive, drawn in mm.

- :func:`render_views`: per shape a front view (from -x) and a side view (from -y), parallel
  projection, the deformed surface coloured by protrusion (one colour range for all panels,
  one colour bar per panel), the rest shape's outline in black, a 10 mm scale bar (5 mm on
  models under 3 cm high);
- :func:`plot_midsagittal_profile`: the outline of the section y = 0 through the lips, at
  rest and for each final shape, with the lip points.

Without a display VTK renders through EGL (:func:`headless_vtk`), so no X server is needed and
none is complained about.
"""

from __future__ import annotations

import ctypes.util
import os
from pathlib import Path

import numpy as np

from lambdamuscle.mesh.meshdata import MeshData

_VTK_TYPE = {"hexahedron": 12, "tetra": 10, "tetra10": 24}
#: Okabe-Ito colours (colour-blind safe) for the shapes, in order
SHAPE_COLOURS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7")
PROTRUSION_CMAP = "viridis"


def headless_vtk() -> None:
    """Without $DISPLAY / $WAYLAND_DISPLAY, make VTK open EGL render windows (when libEGL is
    there) instead of X windows that fail with "bad X server connection". Call before the
    first render window; an explicit VTK_DEFAULT_OPENGL_WINDOW is left alone."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    if "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ and ctypes.util.find_library("EGL"):
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"


def to_pyvista(md: MeshData, displacement: np.ndarray | None = None):
    import pyvista as pv

    pts = md.points + (displacement if displacement is not None else 0.0)
    k = md.cells.shape[1]
    cells = np.hstack([np.full((md.num_cells, 1), k), md.cells]).ravel()
    types = np.full(md.num_cells, _VTK_TYPE[md.cell_type], dtype=np.uint8)
    return pv.UnstructuredGrid(cells, types, pts)


def surface(grid):
    """The outer surface of an unstructured grid (VTK's dataset surface filter)."""
    return grid.extract_surface(algorithm="dataset_surface")


def nodal_displacement(md: MeshData, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Displacement at the mesh nodes from values at dof coordinates x."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(x).query(md.points)
    return u[i]


def _scale_bar(plotter, start: np.ndarray, direction: np.ndarray, length: float) -> None:
    import pyvista as pv

    end = start + length * direction
    plotter.add_mesh(pv.Line(start, end), color="black", line_width=4)
    below = np.array([0.0, 0.0, -0.15 * length])
    plotter.add_point_labels(np.array([0.5 * (start + end) + below]), [f"{1e3 * length:g} mm"],
                             shape=None, show_points=False, font_size=14, text_color="black",
                             bold=False, justification_horizontal="center",
                             justification_vertical="top", always_visible=True)


#: what a view's colours show: name -> (colour-bar title, nodal displacement (n, 3) -> mm)
SCALARS = {
    "protrusion": ("protrusion (mm)", lambda d: -1e3 * d[:, 0]),
    "displacement": ("displacement (mm)", lambda d: 1e3 * np.linalg.norm(d, axis=1)),
}


def render_views(setup, shapes, path: Path, title: str = "", scalar: str = "protrusion",
                 window: tuple[int, int] = (1300, 560),
                 clim: tuple[float, float] | None = None):
    """Front and side views of each shape (a row per (label, x, u): displacement u at the
    points x), written to ``path`` (PNG). Screen right is -y in the front view (the camera
    at -x looks along +x, up +z: the subject's left on the right, as facing them) and +x in
    the side view (camera at -y: the face looks left). Colours: ``scalar`` (SCALARS), over
    ``clim`` (mm; default: the shapes' range). ``path`` None: returns the image (array)."""
    headless_vtk()
    import pyvista as pv

    md = setup.mesh
    bar_title, of = SCALARS[scalar]
    nodal = [nodal_displacement(md, x, u) for _, x, u in shapes]
    prot = [of(d) for d in nodal]
    lo = min(float(p.min()) for p in prot)
    hi = max(float(p.max()) for p in prot)
    if clim is not None:
        lo, hi = clim
    if hi - lo < 1e-9:
        hi = lo + 1.0
    rest = surface(to_pyvista(md))
    lo_b, hi_b = md.points.min(axis=0), md.points.max(axis=0)
    size = hi_b - lo_b
    bar = 0.01 if size[2] >= 0.03 else 0.005
    views = (("front", (-1.0, 0.0, 0.0), np.array([0.0, -1.0, 0.0])),
             ("side", (0.0, -1.0, 0.0), np.array([1.0, 0.0, 0.0])))
    rows = len(shapes)
    plotter = pv.Plotter(off_screen=True, shape=(rows, 2),
                         window_size=(window[0], window[1] * rows), border=False)
    for i, ((label, _, _), d, p) in enumerate(zip(shapes, nodal, prot, strict=True)):
        grid = to_pyvista(md, d)
        grid.point_data["scalar_mm"] = p
        surf = surface(grid)
        for j, (view, direction, screen_right) in enumerate(views):
            plotter.subplot(i, j)
            actor = plotter.add_mesh(surf, scalars="scalar_mm", cmap=PROTRUSION_CMAP,
                                     clim=(lo, hi), show_scalar_bar=False)
            plotter.add_silhouette(rest, color="black", line_width=1.5)
            # a colour bar per panel (VTK shares bars of equal titles: one title each)
            plotter.add_scalar_bar(
                title=f"{bar_title}{' ' * (2 * i + j)}", mapper=actor.mapper,
                vertical=True, position_x=0.86, position_y=0.18, width=0.06, height=0.64,
                n_labels=5, fmt="%.1f", title_font_size=14, label_font_size=12,
                color="black")
            start = lo_b.copy()
            start[2] = lo_b[2] - 0.06 * size[2]
            if view == "front":
                start[1] = hi_b[1] - 0.05 * size[1]
            else:
                start[0] = lo_b[0] + 0.05 * size[0]
                start[1] = lo_b[1]
            _scale_bar(plotter, start, screen_right, bar)
            heading = f"{label}, {view} view"
            if title and i == 0 and j == 0:
                heading = f"{title}\n{heading}"
            plotter.add_text(heading, position="upper_left", font_size=11, color="black")
            # parallel projection; the shape in the left 80 % of the panel (the colour bar
            # on the right), the scale bar below it
            width = size[1 if view == "front" else 0]
            aspect = window[0] / 2 / window[1]
            scale = max(0.5 * 1.3 * size[2], 0.5 * width / (0.75 * aspect))
            centre = 0.5 * (lo_b + hi_b) - 0.04 * size[2] * np.array([0.0, 0.0, 1.0])
            centre = centre + 0.12 * 2 * scale * aspect * screen_right
            plotter.enable_parallel_projection()
            plotter.camera.focal_point = tuple(centre)
            plotter.camera.position = tuple(centre + 3.0 * np.linalg.norm(size)
                                            * np.asarray(direction))
            plotter.camera.up = (0.0, 0.0, 1.0)
            plotter.camera.parallel_scale = scale
            plotter.renderer.reset_camera_clipping_range()
    plotter.set_background("white")
    if path is None:
        img = plotter.screenshot(return_img=True)
        plotter.close()
        return img
    plotter.screenshot(str(path))
    plotter.close()
    return None


def midsagittal_section(md: MeshData, displacement: np.ndarray, y0: float) -> np.ndarray:
    """Boundary segments (k, 2, 3) of the section y = y0 of the deformed mesh."""
    grid = to_pyvista(md, displacement)
    sl = grid.slice(normal=(0.0, 1.0, 0.0), origin=(0.0, y0, 0.0), generate_triangles=True)
    edges = sl.extract_feature_edges(boundary_edges=True, feature_edges=False,
                                     manifold_edges=False, non_manifold_edges=False)
    lines = edges.lines.reshape(-1, 3)[:, 1:] if edges.n_lines else np.empty((0, 2), int)
    return edges.points[lines]


def plot_midsagittal_profile(setup, shapes, path: Path, colours=SHAPE_COLOURS) -> None:
    """The midsagittal (y = lip points' y) outline around the lips at rest (grey) and for
    each (label, x, u), with the lip points; forward (-x) to the right, mm."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    md = setup.mesh
    lips = md.points[[setup.upper_lip_node, setup.lower_lip_node]]
    y0 = float(lips[:, 1].mean())
    front = -float(lips[:, 0].min())  # forward coordinate of the lip front
    # the window holds the lip points at rest and at the end (an opened jaw moves them far)
    ends = np.vstack([lips] + [lips + nodal_displacement(md, x, u)[
        [setup.upper_lip_node, setup.lower_lip_node]] for _, x, u in shapes])
    zc = float(0.5 * (ends[:, 2].min() + ends[:, 2].max()))
    half = max(0.022, 1.6 * float(np.ptp(lips[:, 2])), 0.5 * float(np.ptp(ends[:, 2])) + 0.012)
    fig, ax = plt.subplots(figsize=(6.2, 6.0))
    markers = "s^vD"
    entries = [("rest", np.zeros_like(md.points), "0.55", "-", "o")]
    entries += [(f"{label}, final", nodal_displacement(md, x, u), colours[k % len(colours)],
                 "-" if k == 0 else "--", markers[k % len(markers)])
                for k, (label, x, u) in enumerate(shapes)]
    for label, d, colour, ls, marker in entries:
        seg = midsagittal_section(md, d, y0)
        xy = 1e3 * np.stack([-seg[..., 0], seg[..., 2]], axis=-1)
        ax.add_collection(LineCollection(xy, colors=colour, linestyles=ls, linewidths=1.6,
                                         label=label))
        p = lips + d[[setup.upper_lip_node, setup.lower_lip_node]]
        ax.plot(-1e3 * p[:, 0], 1e3 * p[:, 2], marker, color=colour, mfc="none", ms=7,
                mew=1.5, label=f"{label}: lip points")
    ax.set_xlim(1e3 * (front - 1.5 * half), 1e3 * (front + 0.4 * half))
    ax.set_ylim(1e3 * (zc - half), 1e3 * (zc + half))
    ax.set_aspect("equal")
    ax.set_xlabel("forward position −x (mm)")
    ax.set_ylabel("height z (mm)")
    ax.set_title(f"{setup.name}: midsagittal lip profile (y = {1e3 * y0:.1f} mm)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(color="0.9", lw=0.5)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
