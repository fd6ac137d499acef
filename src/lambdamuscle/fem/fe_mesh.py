"""Turn a :class:`~lambdamuscle.mesh.meshdata.MeshData` into a distributed DOLFINx mesh.

Every rank holds the same ``MeshData`` (meshes of muscle models are small enough); rank 0
hands the cells to DOLFINx, which partitions them. Named cell sets become local cell indices
through ``topology.original_cell_index``; named node sets keep their coordinates, which the
boundary conditions match against the degrees of freedom (this works for every element).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lambdamuscle._dolfinx import MPI, basix, dolfinx
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.wedges import arrange_wedges

_DOLFINX_CELL = {
    "hexahedron": ("hexahedron", 1, dolfinx.mesh.CellType.hexahedron, 8),
    "tetra": ("tetrahedron", 1, dolfinx.mesh.CellType.tetrahedron, 4),
    "tetra10": ("tetrahedron", 2, dolfinx.mesh.CellType.tetrahedron, 10),
}


@dataclass
class FEMesh:
    """A DOLFINx mesh with the named sets of the MeshData it came from."""

    mesh: dolfinx.mesh.Mesh
    cell_type: str
    geometry_degree: int
    #: name -> local cell indices (owned and ghost)
    cell_sets: dict[str, np.ndarray] = field(default_factory=dict)
    #: name -> (k, 3) coordinates of the set's nodes (same on all ranks)
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    #: (num_local_cells_with_ghosts, 3) reference fibre directions or None
    cell_fibres: np.ndarray | None = None
    #: original (MeshData) index of each local cell
    original_cell_index: np.ndarray | None = None
    #: the source file's node / element ids of every MeshData node / cell (same on all ranks)
    node_ids: np.ndarray | None = None
    cell_ids: np.ndarray | None = None

    @property
    def comm(self):
        return self.mesh.comm

    @property
    def tdim(self) -> int:
        return self.mesh.topology.dim

    @property
    def num_local_cells(self) -> int:
        im = self.mesh.topology.index_map(self.tdim)
        return im.size_local + im.num_ghosts

    def bounding_box_diagonal(self) -> float:
        """Diagonal of the mesh's bounding box (collective; cached)."""
        if "_bbox_diag" not in self.__dict__:
            x = self.mesh.geometry.x
            lo = x.min(axis=0) if len(x) else np.full(3, np.inf)
            hi = x.max(axis=0) if len(x) else np.full(3, -np.inf)
            glo, ghi = np.empty(3), np.empty(3)
            self.comm.Allreduce(np.ascontiguousarray(lo, dtype=np.float64), glo, op=MPI.MIN)
            self.comm.Allreduce(np.ascontiguousarray(hi, dtype=np.float64), ghi, op=MPI.MAX)
            self._bbox_diag = float(np.linalg.norm(ghi - glo))
        return self._bbox_diag


def _has_repeated_nodes(cells: np.ndarray) -> bool:
    s = np.sort(np.asarray(cells), axis=1)
    return bool(np.any(s[:, 1:] == s[:, :-1]))


def create_fe_mesh(md: MeshData, comm=MPI.COMM_WORLD) -> FEMesh:
    """Distribute ``md`` over ``comm`` as a DOLFINx mesh (VTK -> DOLFINx node order)."""
    if md.cell_type not in _DOLFINX_CELL:
        raise ValueError(
            f"cell_type = {md.cell_type!r}: allowed are {', '.join(_DOLFINX_CELL)}"
        )
    basix_name, degree, ctype, nnodes = _DOLFINX_CELL[md.cell_type]
    node_ids, cell_ids = md.original_node_ids, md.original_cell_ids
    if md.cell_type == "hexahedron" and _has_repeated_nodes(md.cells):
        # wedges written as degenerate hexahedra: no two may double the same edge
        md = arrange_wedges(md)
    cells = np.asarray(md.cells, dtype=np.int64)
    if cells.ndim != 2 or cells.shape[1] != nnodes:
        raise ValueError(
            f"cells: expected shape (n, {nnodes}) for {md.cell_type}, got {cells.shape}"
        )
    perm = dolfinx.io.utils.cell_perm_vtk(ctype, nnodes)
    cells = cells[:, perm]
    element = basix.ufl.element("Lagrange", basix_name, degree, shape=(3,))
    if comm.rank == 0:
        x = np.asarray(md.points, dtype=np.float64)
    else:
        cells = np.empty((0, nnodes), dtype=np.int64)
        x = np.empty((0, 3), dtype=np.float64)
    partitioner = None
    if comm.size > 1:
        partitioner = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet, 2)
    mesh = dolfinx.mesh.create_mesh(comm, cells, element, x, partitioner=partitioner)
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim - 1, tdim)
    im = mesh.topology.index_map(tdim)
    n_local = im.size_local + im.num_ghosts
    orig = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:n_local]
    cell_sets: dict[str, np.ndarray] = {}
    for name, ids in md.cell_sets.items():
        mask = np.zeros(md.num_cells, dtype=bool)
        mask[np.asarray(ids, dtype=np.int64)] = True
        cell_sets[name] = np.flatnonzero(mask[orig]).astype(np.int32)
    node_sets = {
        name: np.asarray(md.points[np.asarray(ids, dtype=np.int64)], dtype=np.float64)
        for name, ids in md.node_sets.items()
    }
    fibres = None
    if md.cell_fibres is not None:
        fibres = np.asarray(md.cell_fibres, dtype=np.float64)[orig]
    return FEMesh(
        mesh=mesh,
        cell_type=md.cell_type,
        geometry_degree=degree,
        cell_sets=cell_sets,
        node_sets=node_sets,
        cell_fibres=fibres,
        original_cell_index=orig,
        node_ids=node_ids,
        cell_ids=cell_ids,
    )
