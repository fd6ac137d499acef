"""Off-screen renderings of face meshes with pyvista (no X server needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lambdamuscle.mesh.meshdata import MeshData

_VTK_TYPE = {"hexahedron": 12, "tetra": 10, "tetra10": 24}


def to_pyvista(md: MeshData, displacement: np.ndarray | None = None):
    import pyvista as pv

    pts = md.points + (displacement if displacement is not None else 0.0)
    k = md.cells.shape[1]
    cells = np.hstack([np.full((md.num_cells, 1), k), md.cells]).ravel()
    types = np.full(md.num_cells, _VTK_TYPE[md.cell_type], dtype=np.uint8)
    return pv.UnstructuredGrid(cells, types, pts)


def nodal_displacement(md: MeshData, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Displacement at the mesh nodes from values at dof coordinates x."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(x).query(md.points)
    return u[i]


def render_face(setup, x, u, path: Path, title: str = "", others=None) -> None:
    """The deformed face (grey) with the muscle cells (red), seen from the front-left;
    ``others``: more (label, x, u) to draw side by side."""
    import pyvista as pv

    panels = [(title, x, u)] + list(others or [])
    plotter = pv.Plotter(off_screen=True, shape=(1, len(panels)),
                         window_size=(700 * len(panels), 650))
    md = setup.mesh
    muscle = np.zeros(md.num_cells)
    muscle[md.cell_sets[setup.muscle_set]] = 1.0
    for j, (label, xj, uj) in enumerate(panels):
        plotter.subplot(0, j)
        grid = to_pyvista(md, nodal_displacement(md, xj, uj))
        ref = to_pyvista(md)
        grid.cell_data["muscle"] = muscle
        dx = nodal_displacement(md, xj, uj)[:, 0]
        grid.point_data["protrusion_mm"] = -1e3 * dx
        plotter.add_mesh(ref.extract_surface(), color="lightgrey", opacity=0.15)
        plotter.add_mesh(grid.extract_surface(), scalars="protrusion_mm", cmap="coolwarm",
                         opacity=0.55,
                         show_edges=False, scalar_bar_args={"title": "protrusion (mm)"})
        ring = grid.extract_cells(np.flatnonzero(muscle > 0))
        plotter.add_mesh(ring, color="red", opacity=0.6)
        plotter.add_text(label, font_size=11)
        plotter.camera_position = [(-1, -0.8, 0.35), (0, 0, 0), (0, 0, 1)]
        plotter.reset_camera()
        plotter.camera.position = tuple(np.array(grid.center) + 1.6 * grid.length * np.array(
            [-0.8, -0.55, 0.25]))
        plotter.camera.focal_point = grid.center
        plotter.camera.up = (0, 0, 1)
    plotter.screenshot(str(path))
    plotter.close()
