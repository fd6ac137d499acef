"""What a lip-protrusion simulation needs of a face model, for the Badin face and for the
built-in lips model alike.

Teeth: the Badin face holds no teeth; its lips' mucosal surface (``teeth_surface``) rests
on them. ``teeth`` says how the simulation stands in for them: ``"contact"`` (a rigid,
frictionless, one-sided penalty support of that surface at its reference position: it may
leave the teeth, not move into them; the Badin face's default), ``"hold-x"`` (that surface
held in x, both ways) or ``"none"`` (free). The built-in lips model is a block on its bone
with no teeth-side surface: ``"none"``.

Each setup names its bundled model files (``model_name``: ``models/data/<model_name>_dfm.toml``
and ``_hill.toml``) and the changes (``model_changes``: dotted key -> value) that make those
files describe this very mesh (its data folder, its ring, its resolution): the runs of
:mod:`lambdamuscle.experiments.protrusion` are those model files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lambdamuscle.mesh.meshdata import MeshData

TEETH = ("contact", "hold-x", "none")


@dataclass
class FaceSetup:
    name: str
    mesh: MeshData
    muscle_set: str               # the orbicularis oris cells (carry the active law)
    tissue_set: str               # every other cell
    fixed_sets: tuple[str, ...]   # node sets held fixed (bone, cut boundary, static jaw)
    upper_lip_node: int
    lower_lip_node: int
    #: node set of the teeth-side lip surface (None: the model has none)
    teeth_set: str | None = None
    #: keep facets of teeth_set whose reference outward normal N has N . d > c
    teeth_facing: tuple[tuple[float, float, float], float] | None = None
    #: default stand-in for the teeth, one of TEETH
    teeth: str = "none"
    #: bundled model files of its protrusion runs: models/data/<model_name>_<law>.toml
    model_name: str = "lips"
    #: dotted model-file key -> value making the bundled files describe this mesh
    model_changes: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.teeth not in TEETH:
            raise ValueError(f"teeth = {self.teeth!r}: allowed {', '.join(TEETH)}")
        if self.teeth != "none" and self.teeth_set is None:
            raise ValueError(f"{self.name}: teeth = {self.teeth!r} needs a teeth_set")


def badin_setup(folder: str | Path, ring: str = "7M") -> FaceSetup:
    from lambdamuscle.models.badin_face import TEETH_FACING, load_badin_face

    f = load_badin_face(folder, ring, muscles=())  # the ring and tissue: no face muscles
    return FaceSetup("badin-face", f.mesh, f.muscle_set, "tissue", f.fixed_sets,
                     f.upper_lip_node, f.lower_lip_node, teeth_set="teeth_surface",
                     teeth_facing=TEETH_FACING, teeth="contact", model_name="badin_face",
                     model_changes={"data_folder": str(Path(folder).resolve()),
                                    "mesh.parameters.ring": ring})


def lips_setup(resolution: int = 2, cell_type: str = "hexahedron") -> FaceSetup:
    from lambdamuscle.mesh.lips import lips_mesh

    md = lips_mesh(resolution=resolution, cell_type=cell_type)
    return FaceSetup("lips", md, "orbicularis_oris", "tissue", ("bone", "outer_edge"),
                     int(md.node_sets["upper_lip_point"][0]),
                     int(md.node_sets["lower_lip_point"][0]), model_name="lips",
                     model_changes={"mesh.parameters.resolution": resolution,
                                    "mesh.parameters.cell_type": cell_type})
