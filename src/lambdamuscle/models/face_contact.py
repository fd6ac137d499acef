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
"""

from __future__ import annotations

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


def lip_contact_surfaces(md: MeshData, folder: str | Path, z_slit: float) -> str:
    """Add the node sets ``upper_lip_contact`` and ``lower_lip_contact`` to ``md``; returns
    the source ("ply" or "slit faces")."""
    folder = Path(folder)
    paths = {name: folder / f for name, f in PLY_FILES.items()}
    if all(p.exists() for p in paths.values()):
        sets = {name: _ply_nodes(md, p) for name, p in paths.items()}
        source = "ply"
    else:
        sets = _slit_faces(md, z_slit)
        source = "slit faces"
    shared = np.intersect1d(sets["upper_lip_contact"], sets["lower_lip_contact"])
    if len(shared):
        raise LipSurfaceError(f"the upper and lower lip contact surfaces share {len(shared)} "
                              "nodes")
    md.node_sets.update(sets)
    return source
