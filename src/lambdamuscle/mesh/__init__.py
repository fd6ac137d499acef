"""Meshes: the in-memory mesh description, generators, readers, quality checks, sets, fibres.

Pure NumPy (plus meshio for file formats); nothing here imports DOLFINx.
"""

from .fibres import (
    FibreError,
    constant_fibres,
    fibres_from_function,
    fibres_from_polyline,
    loop_through_centroids,
    normalise_directions,
    ring_fibres,
)
from .generators import (
    box_mesh,
    fusiform_fibre_field,
    fusiform_muscle_mesh,
    spindle_radius,
    spindle_volume,
)
from .meshdata import CELL_NODES, MeshData
from .quality import (
    MeshQualityError,
    OrientationReport,
    cell_volumes,
    check_and_fix_orientation,
    jacobian_determinants,
)
from .readers import MeshReadError, read_ansys, read_id_list, read_mesh, read_meshio
from .sets import (
    UnknownSetError,
    boundary_face_nodes,
    boundary_faces,
    boundary_nodes,
    cell_set_from_ids,
    cell_set_where,
    get_cell_set,
    get_node_set,
    node_set_from_ids,
    node_set_where,
)
from .writers import to_meshio, write_mesh

__all__ = [
    "CELL_NODES",
    "FibreError",
    "MeshData",
    "MeshQualityError",
    "MeshReadError",
    "OrientationReport",
    "UnknownSetError",
    "boundary_face_nodes",
    "boundary_faces",
    "boundary_nodes",
    "box_mesh",
    "cell_set_from_ids",
    "cell_set_where",
    "cell_volumes",
    "check_and_fix_orientation",
    "constant_fibres",
    "fibres_from_function",
    "fibres_from_polyline",
    "fusiform_fibre_field",
    "fusiform_muscle_mesh",
    "get_cell_set",
    "get_node_set",
    "jacobian_determinants",
    "loop_through_centroids",
    "node_set_from_ids",
    "node_set_where",
    "normalise_directions",
    "read_ansys",
    "read_id_list",
    "read_mesh",
    "read_meshio",
    "ring_fibres",
    "spindle_radius",
    "spindle_volume",
    "to_meshio",
    "write_mesh",
]
