"""Writing a ``MeshData`` through meshio, with its sets in a form ``read_meshio`` reads back.

Gmsh ``.msh``: each cell set is a 3D physical group, each node set a 0D physical group of
vertex elements (``gmsh:physical`` tags with ``field_data`` names). Abaqus ``.inp`` / MED:
meshio ``cell_sets`` / ``point_sets``. Other formats (VTU, XDMF, ...), which cannot store
sets: 0/1 arrays ``cell_set:<name>`` / ``node_set:<name>`` in the cell and point data.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .meshdata import MeshData

__all__ = ["to_meshio", "write_mesh"]

_NATIVE_SET_SUFFIXES = (".inp", ".med")


def _gmsh_mesh(md: MeshData):
    """Gmsh physical groups: an element has one physical tag, so (as gmsh itself does in
    MSH 2) an element in several cell sets is written once per set; ``read_meshio`` merges
    the copies. Cell sets -> 3D groups, node sets -> 0D groups of vertex elements."""
    import meshio

    field_data = {}
    tags = np.zeros(md.num_cells, dtype=int)
    cells, phys = [], []
    next_tag = 1
    extra = []
    for name in sorted(md.cell_sets):
        idx = md.cell_sets[name]
        field_data[name] = np.array([next_tag, 3])
        if not np.any(tags[idx]):
            tags[idx] = next_tag
        else:
            extra.append((idx, next_tag))
        next_tag += 1
    cells.append(meshio.CellBlock(md.cell_type, md.cells))
    phys.append(tags)
    for idx, tag in extra:
        cells.append(meshio.CellBlock(md.cell_type, md.cells[idx]))
        phys.append(np.full(len(idx), tag, dtype=int))
    for name in sorted(md.node_sets):
        nodes = md.node_sets[name]
        field_data[name] = np.array([next_tag, 0])
        cells.append(meshio.CellBlock("vertex", nodes.reshape(-1, 1)))
        phys.append(np.full(len(nodes), next_tag, dtype=int))
        next_tag += 1
    cell_data = {"gmsh:physical": phys, "gmsh:geometrical": [p.copy() for p in phys]}
    return meshio.Mesh(md.points, cells, cell_data=cell_data, field_data=field_data)


def to_meshio(md: MeshData, *, sets: str = "data"):
    """A ``meshio.Mesh`` of the cells and the fibres (cell data ``fibres``), with the sets as
    ``sets="data"``: 0/1 arrays ``cell_set:<name>`` / ``node_set:<name>``; ``"native"``:
    meshio ``cell_sets`` / ``point_sets`` (Abaqus, MED ...); ``"gmsh"``: physical groups."""
    import meshio

    if sets == "gmsh":
        return _gmsh_mesh(md)
    if sets == "native":
        m = meshio.Mesh(
            md.points,
            [meshio.CellBlock(md.cell_type, md.cells)],
            cell_sets={k: [v] for k, v in md.cell_sets.items()},
            point_sets=dict(md.node_sets),
        )
        return m
    if sets != "data":
        raise ValueError(f"sets must be 'data', 'native' or 'gmsh', got {sets!r}")
    point_data = {}
    cell_data = {}
    for name, idx in md.cell_sets.items():
        a = np.zeros(md.num_cells, dtype=np.int32)
        a[idx] = 1
        cell_data[f"cell_set:{name}"] = [a]
    for name, idx in md.node_sets.items():
        a = np.zeros(md.num_nodes, dtype=np.int32)
        a[idx] = 1
        point_data[f"node_set:{name}"] = a
    if md.cell_fibres is not None:
        cell_data["fibres"] = [md.cell_fibres]
    return meshio.Mesh(
        md.points, [meshio.CellBlock(md.cell_type, md.cells)], point_data=point_data,
        cell_data=cell_data,
    )  # fmt: skip


def write_mesh(md: MeshData, path: str | Path, file_format: str | None = None) -> None:
    """Write with meshio (format from the extension unless ``file_format``); ``.msh`` files
    are written as binary gmsh 2.2 (``file_format="gmsh"`` for 4.1)."""
    import meshio

    path = Path(path)
    is_msh = path.suffix.lower() == ".msh" or (file_format or "").startswith("gmsh")
    native = path.suffix.lower() in _NATIVE_SET_SUFFIXES or file_format in ("abaqus", "med")
    mesh = to_meshio(md, sets="gmsh" if is_msh else "native" if native else "data")
    if is_msh and file_format is None:
        file_format = "gmsh22"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # gmsh: binary, as meshio 5.3's ASCII $ElementData writer breaks under NumPy 2
        meshio.write(path, mesh, file_format=file_format)
