"""The in-memory mesh description shared by readers, generators and the FE layer."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

#: Cell types and their node counts. Node ordering is VTK's (also meshio's and ANSYS's for hex8).
CELL_NODES: dict[str, int] = {"hexahedron": 8, "tetra": 4, "tetra10": 10}

#: Number of corner (vertex) nodes of each cell type; the corners come first in the node list.
CELL_CORNERS: dict[str, int] = {"hexahedron": 8, "tetra": 4, "tetra10": 4}


@dataclass
class MeshData:
    """A volume mesh of one cell type, with named sets.

    Attributes:
        points: (n_nodes, 3) coordinates in metres.
        cells: (n_cells, k) 0-based node indices, VTK node ordering. Degenerate hexahedra
            (wedges written as hexahedra with repeated nodes) are allowed for ``hexahedron``.
        cell_type: one of ``CELL_NODES``.
        cell_sets: name -> sorted unique 0-based cell indices.
        node_sets: name -> sorted unique 0-based node indices.
        cell_fibres: optional (n_cells, 3) unit fibre directions, one per cell.
        cell_ids: optional (n_cells,) original element ids as written in the source file
            (``None``: the ids are ``index + 1``).
        node_ids: optional (n_nodes,) original node ids as written in the source file
            (``None``: the ids are ``index + 1``).
        set_polylines: cell set name -> the fibre polylines ((k, 3) arrays, metres) of the
            muscle on that set (e.g. the Badin face's muscles); a muscle on such a set with
            ``fibres = "mesh"`` takes the nearest segment's direction at its points.
    """

    points: np.ndarray
    cells: np.ndarray
    cell_type: str
    cell_sets: dict[str, np.ndarray] = field(default_factory=dict)
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    cell_fibres: np.ndarray | None = None
    cell_ids: np.ndarray | None = None
    node_ids: np.ndarray | None = None
    set_polylines: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.cell_type not in CELL_NODES:
            raise ValueError(
                f"unknown cell_type {self.cell_type!r}; expected one of {sorted(CELL_NODES)}"
            )
        self.points = np.asarray(self.points, dtype=np.float64)
        self.cells = np.asarray(self.cells, dtype=np.int64)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ValueError(f"points must have shape (n, 3), got {self.points.shape}")
        k = CELL_NODES[self.cell_type]
        if self.cells.ndim != 2 or self.cells.shape[1] != k:
            raise ValueError(
                f"cells of type {self.cell_type!r} must have shape (n, {k}), got {self.cells.shape}"
            )
        if self.cell_ids is not None:
            self.cell_ids = np.asarray(self.cell_ids, dtype=np.int64)
            if self.cell_ids.shape != (self.num_cells,):
                raise ValueError(
                    f"cell_ids must have shape ({self.num_cells},), got {self.cell_ids.shape}"
                )
        if self.node_ids is not None:
            self.node_ids = np.asarray(self.node_ids, dtype=np.int64)
            if self.node_ids.shape != (self.num_nodes,):
                raise ValueError(
                    f"node_ids must have shape ({self.num_nodes},), got {self.node_ids.shape}"
                )
        if self.cell_fibres is not None:
            self.cell_fibres = np.asarray(self.cell_fibres, dtype=np.float64)
            if self.cell_fibres.shape != (self.num_cells, 3):
                raise ValueError(
                    f"cell_fibres must have shape ({self.num_cells}, 3), "
                    f"got {self.cell_fibres.shape}"
                )

    @property
    def num_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def num_nodes(self) -> int:
        return int(self.points.shape[0])

    @property
    def original_cell_ids(self) -> np.ndarray:
        """Element ids as in the source file (``index + 1`` when none were kept)."""
        if self.cell_ids is None:
            return np.arange(1, self.num_cells + 1, dtype=np.int64)
        return self.cell_ids

    @property
    def original_node_ids(self) -> np.ndarray:
        """Node ids as in the source file (``index + 1`` when none were kept)."""
        if self.node_ids is None:
            return np.arange(1, self.num_nodes + 1, dtype=np.int64)
        return self.node_ids

    def corner_cells(self) -> np.ndarray:
        """(n_cells, n_corners) node indices of the cell corners (tetra10: first 4)."""
        return self.cells[:, : CELL_CORNERS[self.cell_type]]

    def cell_centroids(self) -> np.ndarray:
        """(n_cells, 3) mean of each cell's distinct corner nodes.

        For a degenerate hexahedron (wedge) a repeated node counts once, so the value is the
        mean of the wedge's six vertices.
        """
        corners = self.corner_cells()
        k = corners.shape[1]
        first = np.ones(corners.shape, dtype=bool)
        for i in range(1, k):
            first[:, i] = ~np.any(corners[:, :i] == corners[:, i : i + 1], axis=1)
        xyz = self.points[corners] * first[:, :, None]
        return xyz.sum(axis=1) / first.sum(axis=1)[:, None]

    def copy(self, **changes) -> MeshData:
        """A deep copy (arrays and set dictionaries copied), with optional field changes."""
        new = dataclasses.replace(
            self,
            points=self.points.copy(),
            cells=self.cells.copy(),
            cell_sets={k: v.copy() for k, v in self.cell_sets.items()},
            node_sets={k: v.copy() for k, v in self.node_sets.items()},
            cell_fibres=None if self.cell_fibres is None else self.cell_fibres.copy(),
            cell_ids=None if self.cell_ids is None else self.cell_ids.copy(),
            node_ids=None if self.node_ids is None else self.node_ids.copy(),
            set_polylines={k: [p.copy() for p in v] for k, v in self.set_polylines.items()},
        )
        return dataclasses.replace(new, **changes) if changes else new
