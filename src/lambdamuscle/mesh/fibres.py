"""Fibre directions: unit vectors per cell, or at arbitrary points (e.g. quadrature points).

Every function returns (n, 3) arrays of unit vectors and raises ``FibreError`` naming the
offending points (or cells) where a direction has zero or non-finite length.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .meshdata import MeshData
from .quality import valid_wedge_mask
from .sets import get_cell_set

__all__ = [
    "FibreError",
    "constant_fibres",
    "fibres_from_function",
    "fibres_from_polyline",
    "loop_through_centroids",
    "normalise_directions",
    "ring_fibres",
]


class FibreError(ValueError):
    """A fibre direction could not be made a unit vector."""


def normalise_directions(
    v: np.ndarray, what: str = "point", ids: np.ndarray | None = None
) -> np.ndarray:
    """v / |v| row-wise for a (n, 3) array; zero, tiny (< 1e-300) or non-finite rows raise
    ``FibreError`` naming their indices (or ``ids[index]`` when given) as ``what``s."""
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise FibreError(f"fibre directions must have shape (n, 3), got {v.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.linalg.norm(v, axis=1)
    bad = np.flatnonzero(~np.isfinite(n) | (n < 1e-300))
    if len(bad):
        names = bad if ids is None else np.asarray(ids)[bad]
        raise FibreError(
            f"{len(bad)} fibre direction(s) have zero or non-finite length, at {what}s "
            f"{names[:10].tolist()}{' ...' if len(bad) > 10 else ''}: e.g. {v[bad[0]].tolist()}"
        )
    return v / n[:, None]


def constant_fibres(direction, n: int) -> np.ndarray:
    """The same unit direction ``direction / |direction|`` repeated n times."""
    d = np.asarray(direction, dtype=float).reshape(1, 3)
    d = normalise_directions(d, what="constant direction")
    return np.repeat(d, int(n), axis=0)


def fibres_from_function(f: Callable[[np.ndarray], np.ndarray], points: np.ndarray) -> np.ndarray:
    """Normalised ``f(points)`` for a vectorised f: (n, 3) -> (n, 3)."""
    points = np.asarray(points, dtype=float)
    v = np.asarray(f(points), dtype=float)
    if v.shape != points.shape:
        raise FibreError(
            f"the fibre function must map an array of shape {points.shape} to the same shape, "
            f"got {v.shape}"
        )
    return normalise_directions(v)


def _segments(polyline: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(polyline, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2:
        raise FibreError(f"a polyline needs shape (m >= 2, 3), got {P.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(P), axis=1))
    if len(bad):
        raise FibreError(f"polyline points {bad[:10].tolist()} have non-finite coordinates")
    a, b = P[:-1], P[1:]
    if closed:
        a, b = np.vstack([a, P[-1:]]), np.vstack([b, P[:1]])
    length = np.linalg.norm(b - a, axis=1)
    extent = np.ptp(P, axis=0).max()
    keep = length > 1e-12 * max(extent, 1e-300)
    if not keep.any():
        raise FibreError("the polyline has no segment of non-zero length")
    return a[keep], b[keep]


def fibres_from_polyline(
    polyline_points: np.ndarray,
    points: np.ndarray,
    closed: bool = False,
    smooth: bool = False,
    chunk: int = 4_000_000,
) -> np.ndarray:
    """Unit tangent of the nearest polyline segment at each query point.

    Segment i runs from p_i to p_{i+1} (closed: also p_{m-1} -> p_0), so directions follow
    the polyline's order; zero-length segments are ignored. With ``smooth`` the tangent is
    interpolated linearly along the nearest segment between the vertex tangents
    (normalised sums of the adjacent segments' tangents), which makes it continuous.
    Distances are computed in chunks of about ``chunk`` point-segment pairs.
    """
    a, b = _segments(polyline_points, closed)
    q = np.asarray(points, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise FibreError(f"query points must have shape (n, 3), got {q.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(q), axis=1))
    if len(bad):
        raise FibreError(f"query points {bad[:10].tolist()} have non-finite coordinates")
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    tangent = d / np.sqrt(dd)[:, None]
    nearest = np.empty(len(q), dtype=np.int64)
    param = np.empty(len(q))
    step = max(1, chunk // len(a))
    for s in range(0, len(q), step):
        r = q[s : s + step, None, :] - a[None, :, :]  # (c, n_seg, 3)
        t = np.clip(np.einsum("csk,sk->cs", r, d) / dd, 0.0, 1.0)
        dist2 = np.einsum("csk,csk->cs", r - t[..., None] * d, r - t[..., None] * d)
        i = np.argmin(dist2, axis=1)
        nearest[s : s + step] = i
        param[s : s + step] = t[np.arange(len(i)), i]
    if not smooth:
        return tangent[nearest]
    n_seg = len(a)
    prev = np.arange(n_seg) - 1
    nxt = np.arange(n_seg) + 1
    if closed:
        prev %= n_seg
        nxt %= n_seg
    t_prev = np.where((prev >= 0)[:, None], tangent[np.clip(prev, 0, None)], tangent)
    t_next = np.where((nxt < n_seg)[:, None], tangent[np.clip(nxt, None, n_seg - 1)], tangent)
    start = normalise_directions(tangent + t_prev, what="polyline vertex before segment")
    end = normalise_directions(tangent + t_next, what="polyline vertex after segment")
    w = param[:, None]
    v = (1.0 - w) * start[nearest] + w * end[nearest]
    return normalise_directions(v)


def _plane_frame(c: np.ndarray, normal=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, in-plane axes (2, 3) and unit normal of the best-fit plane of points c.

    The normal is the singular vector of least variance, its sign chosen so that its
    largest component is positive (unless ``normal`` is given)."""
    centre = c.mean(axis=0)
    _, _, vt = np.linalg.svd(c - centre)
    if normal is None:
        n = vt[2]
        n = n * np.sign(n[np.argmax(np.abs(n))])
    else:
        n = normalise_directions(np.asarray(normal, float).reshape(1, 3), what="normal")[0]
    e1 = vt[0] - np.dot(vt[0], n) * n
    if np.linalg.norm(e1) < 1e-8:
        e1 = vt[1] - np.dot(vt[1], n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return centre, np.vstack([e1, e2]), n


def loop_through_centroids(
    md: MeshData,
    cell_set_name: str,
    skip_degenerate: bool = True,
    order: str = "angle",
    normal=None,
) -> np.ndarray:
    """The closed loop (m, 3) through the centroids of a ring of cells.

    ``order="angle"``: sorted by the angle atan2(y', x') around the centroids' mean in
    their best-fit plane (``normal`` overrides that plane's normal), starting after the
    widest angular gap (so an open arc, e.g. one lip, comes out in one piece as an open
    polyline); ``order="nearest"``:
    a nearest-neighbour tour from the first cell. The loop runs counter-clockwise about the
    normal (right-hand rule). ``skip_degenerate`` leaves out degenerate hexahedra (wedges).
    The closing segment (last -> first point) is implied: use ``closed=True``.
    """
    cells = get_cell_set(md, cell_set_name)
    if skip_degenerate and md.cell_type == "hexahedron":
        has_rep = valid_wedge_mask(md.cells[cells])[0]
        cells = cells[~has_rep]
    if len(cells) < 3:
        raise FibreError(
            f"cell set {cell_set_name!r} has {len(cells)} usable cells; a loop needs at least 3"
        )
    c = md.cell_centroids()[cells]
    centre, axes, n = _plane_frame(c, normal)
    uv = (c - centre) @ axes.T
    if order == "angle":
        ang = np.arctan2(uv[:, 1], uv[:, 0])
        perm = np.argsort(ang, kind="stable")
        gaps = np.diff(np.append(ang[perm], ang[perm[0]] + 2.0 * np.pi))
        perm = np.roll(perm, -(int(np.argmax(gaps)) + 1))  # start after the widest gap
    elif order == "nearest":
        left = list(range(1, len(c)))
        perm_l = [0]
        while left:
            d = np.linalg.norm(c[left] - c[perm_l[-1]], axis=1)
            perm_l.append(left.pop(int(np.argmin(d))))
        perm = np.array(perm_l)
        p = uv[perm]
        area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        if area < 0:
            perm = perm[::-1]
    else:
        raise ValueError(f"order must be 'angle' or 'nearest', got {order!r}")
    return c[perm]


def ring_fibres(
    md: MeshData,
    cell_set_name: str,
    points: np.ndarray | None = None,
    skip_degenerate: bool = True,
    order: str = "angle",
    smooth: bool = False,
    closed: bool = True,
) -> np.ndarray:
    """Fibres along the centroid loop of a ring (``loop_through_centroids``); ``closed=False``
    for an open arc (e.g. the cells of one lip).

    At ``points`` if given, else at the centroids of all the set's cells (wedges included:
    they take the direction of their nearest loop segment), in the set's order.
    """
    loop = loop_through_centroids(md, cell_set_name, skip_degenerate, order)
    if points is None:
        points = md.cell_centroids()[get_cell_set(md, cell_set_name)]
    return fibres_from_polyline(loop, points, closed=closed, smooth=smooth)
