"""The mesh numbered as the input file numbered it, gathered on rank 0 for output.

DOLFINx renumbers nodes and cells (and distributes them over ranks). Output files written
through :class:`OutputMesh` instead keep the input mesh's order: node i of the file is node i
of the :class:`~lambdamuscle.mesh.meshdata.MeshData` (cell j likewise), and they carry

    node_id          (point field) the source file's node id (e.g. ANSYS node 292)
    cell_id          (cell field)  the source file's element id
    region           (cell field)  index of the material region of the cell (0, 1, ...)
    set_NAME         (cell field)  1 on the cells of the named cell set NAME, else 0
    muscle_NAME      (cell field)  1 on the cells of the active muscle NAME, else 0

Cells are written in VTK node order (XDMF's for hexahedra and 4- and 10-node tetrahedra).
Every rank calls the methods (they gather); only rank 0 holds the arrays.
"""

from __future__ import annotations

import re

import numpy as np

from lambdamuscle._dolfinx import MPI, dolfinx
from lambdamuscle.io.fields import FieldSampler, muscle_cells

#: XDMF topology type of each cell type
XDMF_TOPOLOGY = {"hexahedron": "Hexahedron", "tetra": "Tetrahedron",
                 "tetra10": "Tetrahedron_10"}
_DOLFINX_CELL = {"hexahedron": dolfinx.mesh.CellType.hexahedron,
                 "tetra": dolfinx.mesh.CellType.tetrahedron,
                 "tetra10": dolfinx.mesh.CellType.tetrahedron}


def field_name(text: str) -> str:
    """A field name safe in every reader: letters, digits and underscores."""
    return re.sub(r"\W+", "_", str(text)).strip("_") or "unnamed"


class OutputMesh:
    """Input-ordered geometry, topology and static fields of a problem's mesh (rank 0)."""

    def __init__(self, problem, sampler: FieldSampler):
        fm = problem.fm
        mesh = fm.mesh
        self.comm = comm = mesh.comm
        self.cell_type = fm.cell_type
        self.topology_type = XDMF_TOPOLOGY[fm.cell_type]
        geo = mesh.geometry
        gdof = np.asarray(geo.dofmaps[0])
        igi = np.asarray(geo.input_global_indices, dtype=np.int64)
        self.nodes_per_cell = int(gdof.shape[1])
        tdim = mesh.topology.dim
        n_owned = mesh.topology.index_map(tdim).size_local
        orig = np.asarray(fm.original_cell_index[:n_owned], dtype=np.int64)
        self.num_nodes = comm.allreduce(int(igi.max(initial=-1)) + 1, op=MPI.MAX)
        self.num_cells = comm.allreduce(n_owned, op=MPI.SUM)
        # geometry node -> displacement dof (the same local ordering in every cell)
        vdof = np.asarray(sampler.Vu.dofmap.list)
        n_all = gdof.shape[0]
        node_dof = np.full(len(geo.x), -1, dtype=np.int64)
        node_dof[gdof[:n_all].ravel()] = vdof[:n_all].ravel()
        xv = sampler.Vu.tabulate_dof_coordinates()
        scale = max(fm.bounding_box_diagonal(), 1e-300)
        if np.any(node_dof < 0) or not np.allclose(xv[node_dof], geo.x, atol=1e-9 * scale,
                                                   rtol=0.0):
            raise RuntimeError("output: the displacement space does not match the geometry")
        self._node_dof = node_dof
        self._igi = igi
        self._owned_cells = np.arange(n_owned, dtype=np.int32)
        self._orig = orig
        perm = dolfinx.io.utils.cell_perm_vtk(_DOLFINX_CELL[fm.cell_type], gdof.shape[1])
        conn = np.empty((n_owned, gdof.shape[1]), dtype=np.int64)
        conn[:, perm] = igi[gdof[:n_owned]]
        self._node_index = self._gather_index(igi)
        self._cell_index = self._gather_index(orig)
        self.points = self._to_rank0(np.asarray(geo.x, dtype=np.float64), self._node_index,
                                     self.num_nodes)
        self.cells = self._to_rank0(conn, self._cell_index, self.num_cells)
        # static fields
        owned = np.zeros(fm.num_local_cells, dtype=bool)
        owned[:n_owned] = True
        region = np.full(fm.num_local_cells, -1, dtype=np.int32)
        for tag, cells in enumerate(problem.region_cells):
            region[cells] = tag
        self.region_names = [r.cell_set for r in problem.regions]
        static: dict[str, np.ndarray] = {"region": region[:n_owned]}
        for name, cells in sorted(fm.cell_sets.items()):
            flag = np.zeros(fm.num_local_cells, dtype=np.int32)
            flag[cells] = 1
            static[f"set_{field_name(name)}"] = flag[:n_owned]
        self.muscle_names = []
        for name, cells in muscle_cells(problem).items():
            flag = np.zeros(fm.num_local_cells, dtype=np.int32)
            flag[cells] = 1
            static[f"muscle_{field_name(name)}"] = flag[:n_owned]
            self.muscle_names.append(name)
        self.node_ids = np.asarray(fm.node_ids, dtype=np.int64) if fm.node_ids is not None \
            else np.arange(1, self.num_nodes + 1, dtype=np.int64)
        cell_ids = np.asarray(fm.cell_ids, dtype=np.int64) if fm.cell_ids is not None \
            else np.arange(1, self.num_cells + 1, dtype=np.int64)
        self.cell_fields: dict[str, np.ndarray | None] = {"cell_id": cell_ids}
        for name, local in static.items():
            self.cell_fields[name] = self._to_rank0(local.astype(np.int32), self._cell_index,
                                                    self.num_cells)
        #: name -> dtype of each static cell field (ids int64, flags and regions int32)
        self.cell_field_types = {k: np.dtype(np.int64 if k == "cell_id" else np.int32)
                                 for k in self.cell_fields}
        if comm.rank != 0:
            self.cell_fields = {k: None for k in self.cell_fields}
            self.node_ids = None

    # ------------------------------------------------------------------ gathering
    def _gather_index(self, local: np.ndarray) -> np.ndarray | None:
        parts = self.comm.gather(np.asarray(local, dtype=np.int64), root=0)
        return np.concatenate(parts) if self.comm.rank == 0 else None

    def _to_rank0(self, local: np.ndarray, index: np.ndarray | None, n: int):
        parts = self.comm.gather(np.ascontiguousarray(local), root=0)
        if self.comm.rank != 0:
            return None
        vals = np.concatenate(parts)
        out = np.full((n, *vals.shape[1:]), np.nan if vals.dtype.kind == "f" else -1,
                      dtype=vals.dtype)
        out[index] = vals
        return out

    def displacement(self, sampler: FieldSampler) -> np.ndarray | None:
        """(num_nodes, 3) displacement in input node order (rank 0; None elsewhere)."""
        u = sampler.u.x.array.reshape(-1, 3)[self._node_dof]
        return self._to_rank0(u, self._node_index, self.num_nodes)

    def cell_values(self, sampler: FieldSampler, name: str) -> np.ndarray | None:
        """(num_cells,) values of a sampler's cell field in input cell order (rank 0)."""
        f = sampler.cell_fields[name]
        dofs = f.function_space.dofmap.list[self._owned_cells, 0]
        return self._to_rank0(f.x.array[dofs], self._cell_index, self.num_cells)
