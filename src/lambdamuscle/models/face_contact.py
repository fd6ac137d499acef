"""The lip contact surfaces of the Badin face: node sets ``upper_lip_contact`` and
``lower_lip_contact`` for a lip-lip :class:`~lambdamuscle.ContactPair`.

Source: the data's collision surfaces ``face_collisionSurf_upperLip_reduced2.ply`` and
``face_collisionSurf_lowerLip_reduced.ply`` (ArtiSynth's lip-lip collision meshes). Their
vertices are mesh nodes (metres; every vertex within 1 um of a node: the PLY stores 6
significant digits) and their triangles split the mesh's exterior quadrilaterals of each lip
(the red lip and the slit faces, 223 upper and 239 lower quadrilaterals), so the sets are the
matched nodes and the contact acts on the mesh's own exterior faces with all nodes in a set.

Without the PLY files: the mesh's own lip faces beside the mouth slit, the exterior faces
within ``SLIT_WINDOW`` of the midline slit height, above it and facing down (outward
n_z < -``SLIT_FACING``) for the upper lip, below it and facing up for the lower lip, each
within ``SLIT_REACH`` of a face of the other lip.

The commissures (:func:`extend_over_commissures`, applied to either source): the PLY
surfaces end about a face short of each other at the corners of the mouth, where a strip of
exterior faces with nodes of neither set joins them and folds round the corner. A node of
one lip that slides past the other surface's edge there has no master facet (closure
gesture, lower-lip nodes 6308 / 1920, 0-based, 0.10-0.17 mm into the tissue at 0.25-0.4 s).
Each surface is grown over that strip, ring by ring (``CORNER_RINGS``): ring k adds the
exterior faces F that

- share a node with the lip's set S (as grown so far) and have a node outside it,
- have no node in the other lip's set O (as grown so far),
- face the other lip: outward n_z < -``CORNER_FACING`` for the upper lip, > for the lower
  (the lips' surfaces face down / up at the slit and round the commissures),
- lie within reach of it: |c_F - X_o| < ``CORNER_REACH`` for a node o of O (reference
  configuration, c_F the centroid),

and S gains F's nodes. A node that both lips would gain in the same ring is contested: the
faces holding it are added to neither.

That leaves the fold at each commissure, where the two grown surfaces meet: exterior faces
with all their nodes in S_upper u S_lower and some in each (the Badin face: 11 a side, all
facing down, n_z -0.22 .. -0.97; 10 a side past the facing threshold). A node of one lip
that closes the fold crosses these faces (closure: lower-lip node 6308 entered the cell
behind faces {6351, 6352, 6314, 6377} and {6348, 6201, 6314, 6352}, 0.04 mm at 0.25 s,
0.09 mm at 0.4 s). With ``fold = True`` each such face facing a lip's way (upper: n_z <
-``CORNER_FACING``, lower: > ) joins that lip's surface, and its nodes of the other lip (the
fold line) are then in both sets. A node of both surfaces is not its own master: the
contact leaves it out as a slave in both passes (:mod:`lambdamuscle.fem.contact`); its
neighbours on either side of the fold have master facets over the fold. The sets before
the extension stay available as ``upper_lip_ply`` / ``lower_lip_ply`` (or
``upper_lip_slit`` / ``lower_lip_slit``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.sets import boundary_face_normals

#: the data's lip collision surfaces
PLY_FILES = {"upper_lip_contact": "face_collisionSurf_upperLip_reduced2.ply",
             "lower_lip_contact": "face_collisionSurf_lowerLip_reduced.ply"}
#: a PLY vertex farther than this from every mesh node is an error (m)
MATCH_TOLERANCE = 1e-5
#: the fall-back slit faces: |outward n_z| above this, centroids within SLIT_REACH (m) of a
#: face of the other lip
SLIT_FACING = 0.3
SLIT_REACH = 3e-3
#: ... within this height (m) of the midline slit
SLIT_WINDOW = 0.01
#: the commissure extension (module docstring): rings of faces, the reach (m) to the other
#: lip's nodes and the facing threshold |n_z|
CORNER_RINGS = 3
CORNER_REACH = 3e-3
CORNER_FACING = 0.3
#: the two lips' sets
LIPS = ("upper_lip_contact", "lower_lip_contact")


class LipSurfaceError(ValueError):
    """A lip collision surface does not match the mesh."""


def _ply_nodes(md: MeshData, path: Path) -> np.ndarray:
    import meshio

    pts = meshio.read(path).points
    d, idx = cKDTree(md.points).query(pts)
    if np.any(d > MATCH_TOLERANCE):
        k = int(np.argmax(d))
        raise LipSurfaceError(f"{path}: vertex {k} at {pts[k].tolist()} lies {d[k] * 1e3:.3f} "
                              f"mm from the nearest mesh node (allowed: "
                              f"{MATCH_TOLERANCE * 1e3:g} mm): not a surface of this mesh")
    return np.unique(idx)


def _slit_faces(md: MeshData, z_slit: float) -> dict[str, np.ndarray]:
    fn, n = boundary_face_normals(md)
    zc = md.points[fn, 2].mean(axis=1)
    lips = np.abs(zc - z_slit) < SLIT_WINDOW
    up = lips & (zc > z_slit) & (n[:, 2] < -SLIT_FACING)
    lo = lips & (zc < z_slit) & (n[:, 2] > SLIT_FACING)
    # of those, the faces across the slit from a face of the other lip (centroids within
    # SLIT_REACH): the lips' slit faces, not the skin or mucosa beyond them
    c = md.points[fn].mean(axis=1)
    if up.any() and lo.any():
        du, _ = cKDTree(c[lo]).query(c[up])
        dl, _ = cKDTree(c[up]).query(c[lo])
        up[np.flatnonzero(up)[du > SLIT_REACH]] = False
        lo[np.flatnonzero(lo)[dl > SLIT_REACH]] = False
    if not (up.any() and lo.any()):
        raise LipSurfaceError("no lip faces across the mouth slit from each other: give the "
                              "lip collision surfaces " + ", ".join(PLY_FILES.values()))
    return {"upper_lip_contact": np.unique(fn[up]), "lower_lip_contact": np.unique(fn[lo])}


@dataclass
class CommissureExtension:
    """What :func:`extend_over_commissures` added: per lip set name, the exterior faces
    (indices into :func:`~lambdamuscle.mesh.sets.boundary_face_normals`) and the nodes, and
    the contested nodes left to neither lip."""

    faces: dict[str, np.ndarray]
    nodes: dict[str, np.ndarray]
    contested: np.ndarray
    #: the fold faces added (per lip) and the nodes both sets then hold
    fold_faces: dict[str, np.ndarray]
    shared: np.ndarray


def _check_extension(rings: int, reach: float, facing: float) -> None:
    if isinstance(rings, bool) or not isinstance(rings, (int, np.integer)) or rings < 0:
        raise LipSurfaceError(f"commissure extension: rings = {rings!r} must be a whole "
                              "number >= 0")
    if not (np.isfinite(reach) and reach > 0):
        raise LipSurfaceError(f"commissure extension: reach = {reach!r} must be a finite "
                              "length > 0 (m)")
    if not (np.isfinite(facing) and -1.0 <= facing < 1.0):
        raise LipSurfaceError(f"commissure extension: facing = {facing!r} must lie in "
                              "[-1, 1) (the outward normal's |n_z| threshold)")


def extend_over_commissures(md: MeshData, sets: dict[str, np.ndarray],
                            rings: int = CORNER_RINGS, reach: float = CORNER_REACH,
                            facing: float = CORNER_FACING, fold: bool = True
                            ) -> tuple[dict[str, np.ndarray], CommissureExtension]:
    """The lip sets ``sets`` (``upper_lip_contact``, ``lower_lip_contact``: disjoint node
    indices) grown over the exterior faces round the commissures by the rule of the module
    docstring, and (``fold``) over the folds where they meet; returns (the grown sets, what
    was added)."""
    _check_extension(rings, reach, facing)
    for name in LIPS:
        if name not in sets:
            raise LipSurfaceError(f"commissure extension: no node set {name!r} (given: "
                                  + ", ".join(sorted(sets)) + ")")
    if len(np.intersect1d(sets[LIPS[0]], sets[LIPS[1]])):
        raise LipSurfaceError("commissure extension: the upper and lower lip sets share "
                              "nodes before it")
    fn, n = boundary_face_normals(md)
    centre = md.points[fn].mean(axis=1)
    side = {LIPS[0]: -1.0, LIPS[1]: 1.0}   # the upper lip faces down, the lower up
    mine = {k: np.zeros(md.num_nodes, dtype=bool) for k in LIPS}
    for k in LIPS:
        mine[k][np.asarray(sets[k], dtype=np.int64)] = True
    added: dict[str, list[int]] = {k: [] for k in LIPS}
    contested = np.zeros(md.num_nodes, dtype=bool)
    for _ in range(int(rings)):
        cand = {}
        for k, other in (LIPS, LIPS[::-1]):
            has = mine[k][fn]
            near, _ = cKDTree(md.points[mine[other]]).query(centre)
            cand[k] = np.flatnonzero(has.any(axis=1) & ~has.all(axis=1)
                                     & ~mine[other][fn].any(axis=1)
                                     & (side[k] * n[:, 2] > facing) & (near < reach))
        gain = {k: np.setdiff1d(fn[cand[k]].ravel(), np.flatnonzero(mine[k])) for k in LIPS}
        both = np.intersect1d(gain[LIPS[0]], gain[LIPS[1]])
        contested[both] = True
        grew = False
        for k in LIPS:
            keep = cand[k][~contested[fn[cand[k]]].any(axis=1)]
            added[k].extend(keep.tolist())
            grew |= bool(len(keep))
            mine[k][fn[keep].ravel()] = True
        if not grew:
            break
    folds = {k: np.zeros(0, dtype=np.int64) for k in LIPS}
    if fold:
        a, b = mine[LIPS[0]][fn], mine[LIPS[1]][fn]
        between = (a | b).all(axis=1) & a.any(axis=1) & b.any(axis=1) & \
            ~a.all(axis=1) & ~b.all(axis=1)
        for k in LIPS:
            folds[k] = np.flatnonzero(between & (side[k] * n[:, 2] > facing))
        for k in LIPS:   # after both are chosen: each face by the sets before the folds
            mine[k][fn[folds[k]].ravel()] = True
    out = {k: np.flatnonzero(mine[k]) for k in LIPS}
    ext = CommissureExtension(
        faces={k: np.asarray(added[k], dtype=np.int64) for k in LIPS},
        nodes={k: np.setdiff1d(out[k], sets[k]) for k in LIPS},
        contested=np.flatnonzero(contested), fold_faces=folds,
        shared=np.intersect1d(out[LIPS[0]], out[LIPS[1]]))
    return out, ext


def lip_contact_surfaces(md: MeshData, folder: str | Path, z_slit: float,
                         rings: int = CORNER_RINGS, fold: bool = True) -> str:
    """Add the node sets ``upper_lip_contact`` and ``lower_lip_contact`` to ``md`` (the
    source's surfaces grown over the commissures by ``rings`` rings of faces and over the
    folds, :func:`extend_over_commissures`; ``rings = 0, fold = False``: as the source) and
    the source's own sets (``*_lip_ply`` or ``*_lip_slit``); returns the source ("ply" or
    "slit faces")."""
    folder = Path(folder)
    paths = {name: folder / f for name, f in PLY_FILES.items()}
    if all(p.exists() for p in paths.values()):
        sets = {name: _ply_nodes(md, p) for name, p in paths.items()}
        source, tag = "ply", "ply"
    else:
        sets = _slit_faces(md, z_slit)
        source, tag = "slit faces", "slit"
    shared = np.intersect1d(sets["upper_lip_contact"], sets["lower_lip_contact"])
    if len(shared):
        raise LipSurfaceError(f"the upper and lower lip contact surfaces share {len(shared)} "
                              "nodes")
    grown, _ = extend_over_commissures(md, sets, rings=rings, fold=fold)
    for lip in ("upper", "lower"):
        md.node_sets[f"{lip}_lip_{tag}"] = sets[f"{lip}_lip_contact"]
    md.node_sets.update(grown)
    return source
