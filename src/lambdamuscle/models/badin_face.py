"""The Badin face model (GIPSA-lab face mesh of Nazari et al. 2010, 2011, via ArtiSynth
Models), loaded from a folder laid out like ``../shared/data/badin-face/``.

- mesh: ANSYS ``badinface_oop_csa_midsagittal.node/.elem`` (metres; hexahedra reoriented,
  318 degenerate hexahedra = wedges kept as such);
- fixed nodes: ``edge_nodes.nodenum`` (cut boundary), ``nose_nodes_to_fix.txt``,
  ``zygomatic_ligament_attachments.txt`` and ``face_jaw_attachments.txt`` (0-based indices;
  the jaw is static here, so its nodes are fixed too), less the free lip nodes (the nose list
  holds 15 of them);
- orbicularis oris rings ``oop/*_elements.txt`` as cell sets ``oop_<ring>`` (e.g. ``oop_7M``);
  the muscle ring (default 7M) gets fibres along the closed loop through its element
  centroids (wedges skipped), the other cells the tissue law only;
- lips: ``lip_free_nodes.nodenum`` (free); the upper / lower lip measuring points are the most
  anterior (smallest x) midsagittal (|y| < 0.5 mm) lip nodes above and below the mouth slit
  (midway between the ring's lower-lip 'l' and upper-lip 'u' halves).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambdamuscle.mesh.fibres import ring_fibres
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.readers import read_ansys, read_id_list
from lambdamuscle.mesh.sets import cell_set_from_ids, node_set_from_ids

FIXED_SETS = ("edge", "nose", "zygomatic", "jaw")
MESH_FILES = ("badinface_oop_csa_midsagittal.node", "badinface_oop_csa_midsagittal.elem")


class FaceDataError(FileNotFoundError):
    """The face folder lacks a file the model needs."""


@dataclass
class FaceModelData:
    mesh: MeshData
    muscle_set: str
    upper_lip_node: int
    lower_lip_node: int
    fixed_sets: tuple[str, ...] = FIXED_SETS


def _need(folder: Path, name: str) -> Path:
    p = folder / name
    if not p.exists():
        raise FaceDataError(f"face model folder {folder}: missing {name} (expected the layout "
                            "of the Badin face data: mesh .node/.elem, node lists, oop/ rings)")
    return p


def load_badin_face(folder: str | Path, ring: str = "7M") -> FaceModelData:
    folder = Path(folder)
    if not folder.is_dir():
        raise FaceDataError(f"face model folder {folder} does not exist")
    md = read_ansys(_need(folder, MESH_FILES[0]), _need(folder, MESH_FILES[1]))
    node_set_from_ids(md, read_id_list(_need(folder, "edge_nodes.nodenum")), name="edge")
    node_set_from_ids(md, read_id_list(_need(folder, "nose_nodes_to_fix.txt")), name="nose")
    node_set_from_ids(md, read_id_list(_need(folder, "zygomatic_ligament_attachments.txt")),
                      name="zygomatic")
    node_set_from_ids(md, read_id_list(_need(folder, "face_jaw_attachments.txt"), base=0),
                      name="jaw")
    node_set_from_ids(md, read_id_list(_need(folder, "lip_free_nodes.nodenum")), name="lips")
    # the lips must stay free: drop lip nodes from the fixed sets (15 nose nodes are lip nodes)
    for name in FIXED_SETS:
        md.node_sets[name] = np.setdiff1d(md.node_sets[name], md.node_sets["lips"])
    oop = folder / "oop"
    if not oop.is_dir():
        raise FaceDataError(f"face model folder {folder}: missing the oop/ ring folder")
    for f in sorted(oop.glob("*_elements.txt")):
        cell_set_from_ids(md, read_id_list(f), name="oop_" + f.name[: -len("_elements.txt")])
    muscle = "oop_" + ring
    if muscle not in md.cell_sets:
        known = sorted(k[4:] for k in md.cell_sets if k.startswith("oop_"))
        raise FaceDataError(f"ring {ring!r} not found in {oop}; rings: {', '.join(known)}")
    # tissue = everything but the muscle ring
    md.cell_sets["tissue"] = np.setdiff1d(np.arange(md.num_cells), md.cell_sets[muscle])
    fibres = np.tile([0.0, 1.0, 0.0], (md.num_cells, 1))
    fibres[md.cell_sets[muscle]] = ring_fibres(md, muscle)
    md.cell_fibres = fibres
    # lip measuring points: the mouth slit lies between the ring's lower-lip ('l') and
    # upper-lip ('u') halves; each lip's point is its most anterior midsagittal lip node
    cen = md.cell_centroids()
    zu = cen[md.cell_sets[muscle + "u"], 2].min() if muscle + "u" in md.cell_sets else None
    zl = cen[md.cell_sets[muscle + "l"], 2].max() if muscle + "l" in md.cell_sets else None
    z_slit = 0.5 * (zu + zl) if zu is not None and zl is not None else float(
        cen[md.cell_sets[muscle], 2].mean())
    lips = md.node_sets["lips"]
    mid = lips[np.abs(md.points[lips, 1]) < 0.5e-3]

    def front_node(side: np.ndarray) -> int:
        if len(side) == 0:
            raise FaceDataError("no midsagittal lip node found on one side of the mouth")
        return int(side[np.argmin(md.points[side, 0])])

    up = front_node(mid[md.points[mid, 2] > z_slit])
    lo = front_node(mid[md.points[mid, 2] < z_slit])
    md.node_sets["upper_lip_point"] = np.array([up])
    md.node_sets["lower_lip_point"] = np.array([lo])
    return FaceModelData(md, muscle, up, lo)
