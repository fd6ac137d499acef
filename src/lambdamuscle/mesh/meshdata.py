"""The in-memory mesh description shared by readers, generators and the FE layer."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Cell types and their node counts. Node ordering is VTK's (also meshio's and ANSYS's for hex8).
CELL_NODES: dict[str, int] = {"hexahedron": 8, "tetra": 4, "tetra10": 10}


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
    """

    points: np.ndarray
    cells: np.ndarray
    cell_type: str
    cell_sets: dict[str, np.ndarray] = field(default_factory=dict)
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    cell_fibres: np.ndarray | None = None

    @property
    def num_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def num_nodes(self) -> int:
        return int(self.points.shape[0])
