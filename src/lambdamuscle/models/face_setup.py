"""What a lip-protrusion simulation needs of a face model, for the Badin face and for the
built-in lips model alike."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lambdamuscle.mesh.meshdata import MeshData


@dataclass
class FaceSetup:
    name: str
    mesh: MeshData
    muscle_set: str               # the orbicularis oris cells (carry the active law)
    tissue_set: str               # every other cell
    fixed_sets: tuple[str, ...]   # node sets held fixed (bone, cut boundary, static jaw)
    upper_lip_node: int
    lower_lip_node: int


def badin_setup(folder: str | Path, ring: str = "7M") -> FaceSetup:
    from lambdamuscle.models.badin_face import load_badin_face

    f = load_badin_face(folder, ring)
    return FaceSetup("badin-face", f.mesh, f.muscle_set, "tissue", f.fixed_sets,
                     f.upper_lip_node, f.lower_lip_node)


def lips_setup(resolution: int = 2, cell_type: str = "hexahedron") -> FaceSetup:
    from lambdamuscle.mesh.lips import lips_mesh

    md = lips_mesh(resolution=resolution, cell_type=cell_type)
    return FaceSetup("lips", md, "orbicularis_oris", "tissue", ("bone", "outer_edge"),
                     int(md.node_sets["upper_lip_point"][0]),
                     int(md.node_sets["lower_lip_point"][0]))
