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
  anterior (smallest x) midsagittal (|y| < 0.5 mm) lip nodes above and below the mouth slit,
  found where two height-neighbouring midsagittal lip nodes share no cell.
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


def _lip_points(md: MeshData, mid: np.ndarray) -> tuple[int, int]:
    """(upper, lower) lip points from the z-sorted midsagittal lip nodes ``mid``."""
    if len(mid) < 2:
        raise FaceDataError("fewer than two midsagittal lip nodes: cannot find the mouth slit")
    member = np.zeros((len(mid), md.num_cells), dtype=bool)
    for k, n in enumerate(mid):
        member[k] = np.any(md.cells == n, axis=1)
    apart = ~np.any(member[:-1] & member[1:], axis=1)
    gaps = np.flatnonzero(apart)
    if len(gaps) == 0:
        raise FaceDataError("the midsagittal lip nodes form one connected surface: no mouth "
                            "slit found between the lips")
    # the slit: the gap with the largest height difference
    g = gaps[np.argmax(md.points[mid[gaps + 1], 2] - md.points[mid[gaps], 2])]
    lower, upper = mid[: g + 1], mid[g + 1:]
    return (int(upper[np.argmin(md.points[upper, 0])]),
            int(lower[np.argmin(md.points[lower, 0])]))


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
    # lip measuring points: the midsagittal lip nodes sorted by height, split where two
    # neighbours share no cell (the mouth slit); each lip's point is its most anterior node
    lips = md.node_sets["lips"]
    mid = lips[np.abs(md.points[lips, 1]) < 0.5e-3]
    mid = mid[np.argsort(md.points[mid, 2])]
    up, lo = _lip_points(md, mid)
    md.node_sets["upper_lip_point"] = np.array([up])
    md.node_sets["lower_lip_point"] = np.array([lo])
    return FaceModelData(md, muscle, up, lo)
