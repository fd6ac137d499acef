"""Measures of a lip gesture, from the current node positions of a face mesh.

Axes as on the Badin face: x points backwards (forward is -x), y is lateral with the
midsagittal plane at y = 0, z points up. Midsagittal: |y| < 0.5 mm at rest.

- **protrusion** (upper, lower lip; m, forward positive): how far the front of the lip has
  come forward, X_f - min_i x_i(t), where i runs over the lip's midsagittal nodes within
  15 mm above (upper) or below (lower) the mouth slit and X_f is the smallest x of those
  nodes at rest (the labrale superius / inferius of the mesh). While the same node stays in
  front this is -u_x of that node (the ``face`` command's measure).
- **aperture height** (m): the smallest vertical gap between the lips in the midsagittal
  plane: the lower surface of the upper lip and the upper surface of the lower lip there
  (midsagittal boundary nodes whose exterior faces face down, n_z < -0.3, resp. up,
  n_z > 0.3, within 8 mm of the slit height) are polylines z_U(x), z_L(x) sorted by x; the
  gap is min (z_U - z_L) over the x where both exist (at the nodes of both), 0 when they
  touch or cross. Where they share no x (a wide opening) it is the smallest distance
  between their nodes.
- **crossing** (m): max(0, -min (z_U - z_L)): how far the two midsagittal surfaces cross,
  the geometric check of lip-lip penetration when no contact model reports one.
- **aperture width** (m): the distance between the commissures, two named nodes (the Badin
  face generator names them ``commissure_left`` / ``commissure_right``: the lateral ends of
  the mouth slit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.mesh.sets import boundary_face_normals

__all__ = ["LIP_MEASURES", "LipLandmarks", "lip_landmarks", "measure_lips"]

#: the measures, in the order of gesture.csv (after time), all in m
LIP_MEASURES = ("upper_lip_protrusion", "lower_lip_protrusion", "aperture_height",
                "aperture_width", "crossing")
MIDSAGITTAL = 0.5e-3
#: height window (m) of the lips' front points above / below the slit
FRONT_WINDOW = 0.015
#: height window (m) of the slit surfaces around the slit
SLIT_WINDOW = 0.008
#: |n_z| above this: a face of the lips' slit surfaces
SLIT_FACING = 0.3


@dataclass
class LipLandmarks:
    """Node indices (into the mesh's points) the measures read."""

    upper_front: np.ndarray
    lower_front: np.ndarray
    upper_slit: np.ndarray
    lower_slit: np.ndarray
    commissures: tuple[int, int]
    #: the smallest rest x of upper_front / lower_front (m)
    upper_front_x: float
    lower_front_x: float

    def __post_init__(self) -> None:
        for name in ("upper_front", "lower_front", "upper_slit", "lower_slit"):
            if len(getattr(self, name)) == 0:
                raise ValueError(f"lip landmarks: {name} holds no node")

    @property
    def nodes(self) -> np.ndarray:
        """Every node a measure reads (sorted, unique)."""
        return np.unique(np.concatenate([self.upper_front, self.lower_front, self.upper_slit,
                                         self.lower_slit, list(self.commissures)]))


def lip_landmarks(md: MeshData, z_slit: float, commissures: tuple[int, int] | None = None
                  ) -> LipLandmarks:
    """The landmarks of a face mesh with its mouth slit at height ``z_slit`` (m) and its
    commissure nodes (default: the node sets ``commissure_left`` / ``commissure_right``)."""
    p = md.points
    mid = np.flatnonzero(np.abs(p[:, 1]) < MIDSAGITTAL)
    dz = p[mid, 2] - z_slit
    up = mid[(dz > 0) & (dz <= FRONT_WINDOW)]
    lo = mid[(dz < 0) & (dz >= -FRONT_WINDOW)]
    fn, n = boundary_face_normals(md)
    down = np.unique(fn[n[:, 2] < -SLIT_FACING])
    upward = np.unique(fn[n[:, 2] > SLIT_FACING])
    near = mid[np.abs(p[mid, 2] - z_slit) <= SLIT_WINDOW]
    upper_slit = np.intersect1d(near[p[near, 2] > z_slit], down)
    lower_slit = np.intersect1d(near[p[near, 2] < z_slit], upward)
    if commissures is None:
        for name in ("commissure_left", "commissure_right"):
            if name not in md.node_sets:
                raise ValueError(f"lip landmarks: the mesh has no node set {name!r} (the "
                                 "commissures); pass commissures=(left, right)")
        commissures = (int(md.node_sets["commissure_left"][0]),
                       int(md.node_sets["commissure_right"][0]))
    if len(up) == 0 or len(lo) == 0:
        raise ValueError("lip landmarks: no midsagittal node within "
                         f"{1e3 * FRONT_WINDOW:g} mm above / below the slit z = {z_slit:g} m")
    return LipLandmarks(up, lo, upper_slit, lower_slit, (int(commissures[0]),
                                                          int(commissures[1])),
                        float(p[up, 0].min()), float(p[lo, 0].min()))


def _vertical_gap(upper: np.ndarray, lower: np.ndarray) -> float:
    """min (z_U - z_L) over the common x range of two midsagittal polylines (n, 3)."""
    u = upper[np.argsort(upper[:, 0])]
    lo = lower[np.argsort(lower[:, 0])]
    a, b = max(u[0, 0], lo[0, 0]), min(u[-1, 0], lo[-1, 0])
    if a > b:  # no common x: the nearest nodes
        d = np.linalg.norm(u[:, None, :] - lo[None, :, :], axis=2)
        return float(d.min())
    xs = np.concatenate([u[:, 0], lo[:, 0], [a, b]])
    xs = xs[(xs >= a) & (xs <= b)]
    return float(np.min(np.interp(xs, u[:, 0], u[:, 2]) - np.interp(xs, lo[:, 0], lo[:, 2])))


def measure_lips(lm: LipLandmarks, x: np.ndarray) -> dict[str, float]:
    """The measures (m) from current positions ``x`` of all mesh nodes (n_nodes, 3), or a
    mapping node index -> position (x[i] must work for the landmarks' nodes)."""
    def pos(idx) -> np.ndarray:
        return np.asarray([x[int(i)] for i in np.atleast_1d(idx)], dtype=float)

    gap = _vertical_gap(pos(lm.upper_slit), pos(lm.lower_slit))
    left, right = pos(lm.commissures)
    return {
        "upper_lip_protrusion": lm.upper_front_x - float(pos(lm.upper_front)[:, 0].min()),
        "lower_lip_protrusion": lm.lower_front_x - float(pos(lm.lower_front)[:, 0].min()),
        "aperture_height": max(gap, 0.0),
        "aperture_width": float(np.linalg.norm(left - right)),
        "crossing": max(-gap, 0.0),
    }
