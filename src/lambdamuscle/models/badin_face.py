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
- face muscles (when the folder has ``face_muscles_CH_with_LLS.node`` and
  ``face_muscles_topology_flynn.mac``): each muscle a cell set per side with its fibre
  polylines (``RIS_left``, ``RIS_right``, ``RIS`` both; :mod:`lambdamuscle.mesh.face_muscles`,
  cells within ``muscle_radius`` of the fibres, 4 mm by default); the rings are also
  muscles by their own names (``7M`` = ``oop_7M``, fibres along their centroid loop);
- lips: ``lip_free_nodes.nodenum`` (free). These are the nodes of the lips' mucosal,
  teeth-facing surface (and of the slit faces), not of the skin;
- mouth slit: the midsagittal (|y| < 0.5 mm) free lip nodes sorted by height split where two
  neighbours share no cell (the largest such height step); the slit height ``z_slit`` is
  midway between the two nodes at the split;
- lip measuring points (``upper_lip_point`` / ``lower_lip_point``): the most anterior
  (smallest x; x points backwards) midsagittal mesh node of each lip, from all mesh nodes,
  not only the free lip nodes: the smallest-x node with |y| < 0.5 mm and z in
  (z_slit, z_slit + 15 mm] (upper lip) or [z_slit - 15 mm, z_slit) (lower lip), i.e. the
  labrale superius / inferius of the mesh (node 292: x = 37.4 mm, z = 101.6 mm; node 1053:
  x = 42.1 mm, z = 91.3 mm; slit at z = 96.6 mm; the most anterior free lip nodes, at the
  slit, lie ~10 mm further back, on the lips' inner surface). The 15 mm window
  reaches neither the nose (more anterior, from z ~ 120 mm) nor the chin;
- commissures (``commissure_left`` / ``commissure_right``, one node each): the lateral
  ends of the mouth slit (:func:`commissure_nodes`; nodes 1806 / 6198, y = -/+25.7 mm, 51.4 mm
  apart). Left is the subject's left: with x backwards and z up, left = up x forward = -y;
- teeth side (``teeth_surface``): the nodes of the exterior faces whose nodes are all free
  lip nodes and whose reference outward normal points backwards (n_x > 0.5): the mucosal lip
  surface that rests on the teeth and gums, which the model itself does not contain
  (``TEETH_FACING`` is the filter, for the FE facets of the same surface);
  ``upper_teeth_surface`` / ``lower_teeth_surface``: its faces above / below the slit (the
  upper teeth stay with the skull; the lower teeth ride on the jaw, so a moving jaw carries
  their support: ``moves_with`` in a model file).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambdamuscle.mesh.face_muscles import (
    FACE_MUSCLE_RADIUS,
    MACRO_FILE,
    NODE_FILE,
    FaceMuscles,
    add_face_muscle_sets,
    read_face_muscles,
)
from lambdamuscle.mesh.fibres import ring_fibres
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.readers import read_ansys, read_id_list
from lambdamuscle.mesh.refine import refine_by_factor
from lambdamuscle.mesh.sets import boundary_face_normals, cell_set_from_ids, node_set_from_ids
from lambdamuscle.models.face_contact import lip_contact_surfaces

FIXED_SETS = ("edge", "nose", "zygomatic", "jaw")
MESH_FILES = ("badinface_oop_csa_midsagittal.node", "badinface_oop_csa_midsagittal.elem")
#: midsagittal: |y| below this (m)
MIDSAGITTAL = 0.5e-3
#: height window (m) above / below the mouth slit in which a lip's front point is sought
LIP_WINDOW = 0.015
#: the teeth-side lip surface: exterior faces of free lip nodes with outward N . d > c
TEETH_FACING = ((1.0, 0.0, 0.0), 0.5)


class FaceDataError(FileNotFoundError):
    """The face folder lacks a file the model needs."""


@dataclass
class FaceModelData:
    mesh: MeshData
    muscle_set: str
    upper_lip_node: int
    lower_lip_node: int
    fixed_sets: tuple[str, ...] = FIXED_SETS
    #: height (m) of the mouth slit at the midline
    z_slit: float = float("nan")
    #: the face muscles' fibres (None: the folder has no muscle files)
    muscles: FaceMuscles | None = None
    #: per side-muscle: cell count, cells its fibres pass through, vertices outside the mesh
    muscle_report: dict | None = None


def _need(folder: Path, name: str) -> Path:
    p = folder / name
    if not p.exists():
        raise FaceDataError(f"face model folder {folder}: missing {name} (expected the layout "
                            "of the Badin face data: mesh .node/.elem, node lists, oop/ rings)")
    return p


def mouth_slit(md: MeshData, mid: np.ndarray) -> tuple[int, int]:
    """(highest lower-lip, lowest upper-lip) node of the z-sorted midsagittal free lip nodes
    ``mid``: the neighbours that share no cell, with the largest height step between them."""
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
    g = gaps[np.argmax(md.points[mid[gaps + 1], 2] - md.points[mid[gaps], 2])]
    return int(mid[g]), int(mid[g + 1])


def _lip_points(md: MeshData, mid: np.ndarray, window: float = LIP_WINDOW
                ) -> tuple[int, int, float]:
    """(upper, lower, z_slit): the most anterior midsagittal mesh node of each lip within
    ``window`` above / below the slit found from the z-sorted midsagittal lip nodes ``mid``."""
    lo_edge, up_edge = mouth_slit(md, mid)
    p = md.points
    z_slit = 0.5 * (p[lo_edge, 2] + p[up_edge, 2])
    allmid = np.flatnonzero(np.abs(p[:, 1]) < MIDSAGITTAL)
    dz = p[allmid, 2] - z_slit
    up = allmid[(dz > 0) & (dz <= window)]
    lo = allmid[(dz < 0) & (dz >= -window)]
    if len(up) == 0 or len(lo) == 0:
        raise FaceDataError("no midsagittal node within the lip window above / below the slit")
    return int(up[np.argmin(p[up, 0])]), int(lo[np.argmin(p[lo, 0])]), float(z_slit)


def commissure_nodes(md: MeshData, z_slit: float, window: float = 3e-3,
                     depth: float = 0.03) -> tuple[int, int]:
    """(left, right) commissure: the lateral ends of the mouth slit. Of the nodes that lie
    on both a downward-facing (n_z < -0.3: the upper lip's slit surface) and an upward-facing
    (n_z > 0.3: the lower lip's) exterior face, within ``window`` of the slit height and
    ``depth`` behind the lips' front, the one with the smallest y (the subject's left, -y)
    and the one with the largest y (right)."""
    fn, n = boundary_face_normals(md)
    p = md.points
    both = np.intersect1d(fn[n[:, 2] < -0.3], fn[n[:, 2] > 0.3])
    front = float(p[np.abs(p[:, 2] - z_slit) < window, 0].min())
    both = both[(np.abs(p[both, 2] - z_slit) < window) & (p[both, 0] < front + depth)]
    left, right = both[p[both, 1] < 0], both[p[both, 1] > 0]
    if len(left) == 0 or len(right) == 0:
        raise FaceDataError("no commissure found: no node where the lips' slit surfaces meet "
                            "on both sides of the midline")
    return int(left[np.argmin(p[left, 1])]), int(right[np.argmax(p[right, 1])])


def teeth_surface_nodes(md: MeshData, z_slit: float | None = None, side: str = "both"
                        ) -> np.ndarray:
    """Nodes of the teeth-side lip surface (see the module notes); ``side`` "upper" /
    "lower": only the faces whose centroid lies above / below the slit height ``z_slit``
    (the upper lip on the upper teeth, which stay with the skull; the lower lip on the lower
    teeth, which ride on the jaw)."""
    fn, n = boundary_face_normals(md)
    d, c = TEETH_FACING
    keep = (n @ np.asarray(d) > c) & np.all(np.isin(fn, md.node_sets["lips"]), axis=1)
    if side != "both":
        if side not in ("upper", "lower") or z_slit is None:
            raise ValueError(f"teeth_surface_nodes: side = {side!r} needs z_slit and one of "
                             "'upper', 'lower', 'both'")
        zc = md.points[fn, 2].mean(axis=1)
        keep &= (zc > z_slit) if side == "upper" else (zc < z_slit)
    return np.unique(fn[keep])


def load_badin_face(folder: str | Path, ring: str = "7M",
                    muscle_radius: float = FACE_MUSCLE_RADIUS, refine: int = 1,
                    muscles: Iterable[str] | None = None) -> FaceModelData:
    """The face in ``folder`` (module notes); ``refine`` > 1 splits every cell edge into that
    many parts (a power of 2), sets, fibres, muscle polylines and lip points carried over
    (:mod:`lambdamuscle.mesh.refine`). ``muscles``: the cell-set and muscle names the caller
    will use; only the face muscles among them are made cell sets (all with None;
    :func:`~lambdamuscle.mesh.face_muscles.add_face_muscle_sets`)."""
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
    # lip measuring points: the slit from the midsagittal lip nodes sorted by height (split
    # where two neighbours share no cell); each lip's point is its most anterior midline node
    lips = md.node_sets["lips"]
    mid = lips[np.abs(md.points[lips, 1]) < MIDSAGITTAL]
    mid = mid[np.argsort(md.points[mid, 2])]
    up, lo, z_slit = _lip_points(md, mid)
    md.node_sets["upper_lip_point"] = np.array([up])
    md.node_sets["lower_lip_point"] = np.array([lo])
    md.node_sets["teeth_surface"] = teeth_surface_nodes(md)
    md.node_sets["upper_teeth_surface"] = teeth_surface_nodes(md, z_slit, "upper")
    md.node_sets["lower_teeth_surface"] = teeth_surface_nodes(md, z_slit, "lower")
    left, right = commissure_nodes(md, z_slit)
    md.node_sets["commissure_left"] = np.array([left])
    md.node_sets["commissure_right"] = np.array([right])
    lip_contact_surfaces(md, folder, z_slit)  # upper_lip_contact, lower_lip_contact
    wanted = None if muscles is None else list(muscles)
    muscles = report = None
    if (folder / NODE_FILE).exists() or (folder / MACRO_FILE).exists():
        muscles = read_face_muscles(folder)
        report = add_face_muscle_sets(md, muscles, muscle_radius, only=wanted)
    return FaceModelData(refine_by_factor(md, refine), muscle, up, lo, z_slit=z_slit,
                         muscles=muscles, muscle_report=report)
