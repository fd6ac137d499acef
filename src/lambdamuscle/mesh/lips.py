"""A parametric lower-face / lips model: a block of soft tissue with a mouth slit and an
orbicularis oris (OO) ring around it, generated in code (no files).

Axes as in the Badin face model: x from the front of the face backwards (the front surface is
x = 0 and faces -x, so protrusion moves the lips towards -x), y lateral with the midsagittal
plane y = 0, z up. Units: metres.

Geometry (``LipsGeometry``): the block ``[0, depth] x [-width/2, width/2] x [-height/2,
height/2]`` minus the mouth slit, a stadium (a rectangle with semicircular ends) of half-width
``slit_half_width`` (y) and height ``slit_height`` (z) centred on y = z = 0, through the whole
depth. Let ``d(y, z)`` be the distance from a point to the slit's core segment
``|y| <= c, z = 0`` (``c = slit_half_width - slit_height / 2``) minus the slit's end radius
``b = slit_height / 2``, i.e. the distance from the slit surface. The OO is the ring
``oo_inner <= d <= oo_outer``, ``oo_front <= x <= oo_back``.

Two meshes of the same geometry:

- ``hexahedron``: a structured O-grid in pure NumPy. Grid lines run along the offset curves
  ``d = const`` (stadia) and along the rays normal to the slit's core segment; beyond the OO
  the rays are cut where they meet the block boundary. The 2D grid is swept through the depth
  with layers at x = ``oo_front`` and ``oo_back``, so the OO is an exact union of cells.
  The slit caps are polygons (the curved surfaces are not reproduced exactly).
- ``tetra10`` (or ``tetra``): gmsh (OpenCASCADE) tetrahedra, second order with the edge nodes
  of curved boundaries on the geometry; the OO is its own volume.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, fields

import numpy as np

from .meshdata import MeshData

__all__ = ["LIPS_CELL_TYPES", "LipsGeometry", "lips_mesh"]

LIPS_CELL_TYPES = ("hexahedron", "tetra10", "tetra")

#: Default fibre direction of the (isotropic) tissue cells.
TISSUE_FIBRE = (0.0, 1.0, 0.0)

_GMSH_LOCK = threading.Lock()


@dataclass(frozen=True)
class LipsGeometry:
    """Dimensions of the lips block, in metres.

    Attributes:
        width: block extent in y (lateral).
        height: block extent in z (vertical).
        depth: block extent in x (front x = 0 to back x = depth, the bone attachment).
        slit_half_width: half-width (y) of the mouth slit, commissure to midline.
        slit_height: height (z) of the slit; its ends are semicircles of radius slit_height/2.
        oo_inner, oo_outer: distances from the slit surface (in the y-z plane) of the inner
            and outer boundaries of the orbicularis oris ring.
        oo_front, oo_back: x-range of the ring (0 < oo_front < oo_back < depth).
        lip_front_halfwidth: the ``upper/lower_lip_front`` node sets take the front nodes with
            ``|y| <= lip_front_halfwidth`` (at least the midsagittal column y = 0).

    The default width (0.09) is larger than a 0.07 block would be, so that the OO ring
    (reaching 0.025 + 0.012 = 0.037 from the midline at the commissures) stays inside the
    block with tissue around it.
    """

    width: float = 0.09
    height: float = 0.06
    depth: float = 0.02
    slit_half_width: float = 0.025
    slit_height: float = 0.002
    oo_inner: float = 0.004
    oo_outer: float = 0.012
    oo_front: float = 0.002
    oo_back: float = 0.012
    lip_front_halfwidth: float = 0.005

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(
                    f"LipsGeometry.{f.name} must be a positive finite length, got {v!r}"
                )
        b = self.slit_height / 2
        checks = [
            (b < self.slit_half_width, "slit_height / 2 < slit_half_width"),
            (self.oo_inner < self.oo_outer, "oo_inner < oo_outer"),
            (self.oo_front < self.oo_back < self.depth, "0 < oo_front < oo_back < depth"),
            (
                self.slit_half_width + self.oo_outer < self.width / 2,
                "slit_half_width + oo_outer < width / 2 (the OO ring must fit laterally)",
            ),
            (
                b + self.oo_outer < self.height / 2,
                "slit_height / 2 + oo_outer < height / 2 (the OO ring must fit vertically)",
            ),
        ]
        for ok, what in checks:
            if not ok:
                raise ValueError(f"invalid LipsGeometry: need {what}; got {self}")

    @property
    def slit_radius(self) -> float:
        """Radius b of the slit's rounded ends (slit_height / 2)."""
        return self.slit_height / 2

    @property
    def slit_core(self) -> float:
        """Half-length c of the slit's core segment (slit_half_width - slit_radius)."""
        return self.slit_half_width - self.slit_radius

    @property
    def slit_area(self) -> float:
        """Area of the slit's cross-section (y-z plane)."""
        b = self.slit_radius
        return 4.0 * self.slit_core * b + math.pi * b * b

    @property
    def volume(self) -> float:
        """Tissue volume: the block minus the slit."""
        return self.depth * (self.width * self.height - self.slit_area)

    @property
    def oo_volume(self) -> float:
        """Volume of the OO ring (exact; the hexahedral mesh approximates the caps)."""

        def stadium(r: float) -> float:
            return 4.0 * self.slit_core * r + math.pi * r * r

        b = self.slit_radius
        area = stadium(b + self.oo_outer) - stadium(b + self.oo_inner)
        return (self.oo_back - self.oo_front) * area

    def distance_to_slit(self, points: np.ndarray) -> np.ndarray:
        """Distance, in the y-z plane, from the slit surface (negative inside the slit)."""
        p = np.asarray(points, dtype=float)
        y, z = p[:, 1], p[:, 2]
        dy = y - np.clip(y, -self.slit_core, self.slit_core)
        return np.hypot(dy, z) - self.slit_radius

    def ring_tangent(self, points: np.ndarray) -> np.ndarray:
        """Unit tangent (n, 3) of the offset curve ``distance_to_slit = const`` through each
        point, counter-clockwise about +x: e_x x n, n the unit normal pointing away from the
        slit (so -y on the upper lip, +y on the lower lip, +z at the commissure y > 0)."""
        p = np.asarray(points, dtype=float)
        dy = p[:, 1] - np.clip(p[:, 1], -self.slit_core, self.slit_core)
        dz = p[:, 2]
        r = np.hypot(dy, dz)
        if np.any(r <= 0):
            raise ValueError("ring_tangent is undefined on the slit's core segment")
        t = np.zeros_like(p)
        t[:, 1] = -dz / r
        t[:, 2] = dy / r
        return t


# --- structured hexahedral O-grid ----------------------------------------------------------


def _counts(resolution: int) -> dict[str, int]:
    r = resolution
    return {
        "straight": 4 * r,  # along each lip's straight part (even: a node column at y = 0)
        "cap": 6 * r,  # around each rounded end (commissure)
        "inner": r,  # slit surface -> OO inner boundary
        "oo": 2 * r,  # across the OO
        "outer": 2 * r,  # OO outer boundary -> block boundary
        "front": (r + 1) // 2,  # x: front surface -> OO front
        "mid": r + 1,  # x: through the OO depth
        "back": (r + 1) // 2,  # x: OO back -> bone
    }


def _cap_angles(n: int, theta_corner: float) -> np.ndarray:
    """n + 1 angles from -pi/2 to pi/2 that include +-theta_corner (the block corners)."""
    a = math.pi / 2 - theta_corner  # angle between the corner ray and the straight part
    n_side = max(1, round(n * a / math.pi))
    n_mid = n - 2 * n_side
    if n_mid < 2:
        n_side, n_mid = (n - 2) // 2, n - 2 * ((n - 2) // 2)
    lo = np.linspace(-math.pi / 2, -theta_corner, n_side + 1)
    mid = np.linspace(-theta_corner, theta_corner, n_mid + 1)
    hi = np.linspace(theta_corner, math.pi / 2, n_side + 1)
    return np.concatenate([lo, mid[1:], hi[1:]])


def _ogrid_2d(g: LipsGeometry, n: dict[str, int]):
    """Circumferential stations of the O-grid: base point y (on the core segment) and the
    normal angle phi of each station, counter-clockwise about +x, starting at the upper lip."""
    c = g.slit_core
    theta_c = math.atan2(g.height / 2, g.width / 2 - c)
    cap = _cap_angles(n["cap"], theta_c)  # right end, -pi/2 .. pi/2
    ys = np.linspace(c, -c, n["straight"] + 1)
    base = [ys[:-1], np.full(len(cap) - 1, -c), ys[::-1][:-1], np.full(len(cap) - 1, c)]
    phi = [
        np.full(len(ys) - 1, math.pi / 2),
        cap[:-1] + math.pi,  # left end: pi/2 .. 3 pi/2
        np.full(len(ys) - 1, -math.pi / 2),
        cap[:-1],  # right end: -pi/2 .. pi/2
    ]
    return np.concatenate(base), np.concatenate(phi)


def _ray_length(g: LipsGeometry, y0: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Distance from (y0, 0) along (cos phi, sin phi) to the block boundary."""
    cy, sz = np.cos(phi), np.sin(phi)
    big = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        ly = np.where(cy > 1e-12, (g.width / 2 - y0) / cy, big)
        ly = np.where(cy < -1e-12, (-g.width / 2 - y0) / cy, ly)
        lz = np.where(np.abs(sz) > 1e-12, (g.height / 2) / np.abs(sz), big)
    return np.minimum(ly, lz)


def _hex_mesh(g: LipsGeometry, resolution: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = _counts(resolution)
    b = g.slit_radius
    y0, phi = _ogrid_2d(g, n)
    n_c = len(y0)
    rho_max = _ray_length(g, y0, phi)
    r_in, r_out = b + g.oo_inner, b + g.oo_outer
    t_in = np.linspace(0.0, 1.0, n["inner"] + 1)
    t_oo = np.linspace(0.0, 1.0, n["oo"] + 1)
    t_out = np.linspace(0.0, 1.0, n["outer"] + 1)
    fixed = np.concatenate([b + (r_in - b) * t_in, r_in + (r_out - r_in) * t_oo[1:]])
    rho = np.empty((len(fixed) + n["outer"], n_c))  # (radial level, station)
    rho[: len(fixed)] = fixed[:, None]
    rho[len(fixed) :] = r_out + t_out[1:, None] * (rho_max - r_out)[None, :]
    n_r = rho.shape[0]  # radial node levels
    yy = y0[None, :] + rho * np.cos(phi)[None, :]
    zz = rho * np.sin(phi)[None, :]
    # snap the outer boundary exactly onto the block faces
    snap = 1e-9 * max(g.width, g.height)
    for v, half in ((yy[-1], g.width / 2), (zz[-1], g.height / 2)):
        near = np.abs(np.abs(v) - half) < snap
        v[near] = np.sign(v[near]) * half
    xs = np.concatenate(
        [
            np.linspace(0.0, g.oo_front, n["front"] + 1),
            np.linspace(g.oo_front, g.oo_back, n["mid"] + 1)[1:],
            np.linspace(g.oo_back, g.depth, n["back"] + 1)[1:],
        ]
    )
    n_x = len(xs)
    # node (k, j, i): x level k, radial level j, station i -> index i + n_c (j + n_r k)
    points = np.empty((n_x, n_r, n_c, 3))
    points[..., 0] = xs[:, None, None]
    points[..., 1] = yy[None]
    points[..., 2] = zz[None]
    points = points.reshape(-1, 3)

    k, j, i = np.meshgrid(np.arange(n_x - 1), np.arange(n_r - 1), np.arange(n_c), indexing="ij")
    k, j, i = k.ravel(), j.ravel(), i.ravel()
    i1 = (i + 1) % n_c

    def node(kk, jj, ii):
        return ii + n_c * (jj + n_r * kk)

    # the quad (i, j) -> (i, j+1) -> (i+1, j+1) -> (i+1, j) turns counter-clockwise about +x
    # for our station order, and the sweep goes along +x: positive VTK hexahedra
    cells = np.column_stack(
        [
            node(k, j, i),
            node(k, j + 1, i),
            node(k, j + 1, i1),
            node(k, j, i1),
            node(k + 1, j, i),
            node(k + 1, j + 1, i),
            node(k + 1, j + 1, i1),
            node(k + 1, j, i1),
        ]
    )
    j_oo = (j >= n["inner"]) & (j < n["inner"] + n["oo"])
    k_oo = (k >= n["front"]) & (k < n["front"] + n["mid"])
    return points, cells, j_oo & k_oo


# --- gmsh tetrahedra ----------------------------------------------------------------------


def _tet_size(resolution: int) -> float:
    """Largest tetrahedron edge (m); features (the 2 mm front layer, the slit) refine it."""
    return 0.016 / resolution


def _straighten_distorted(points: np.ndarray, cells: np.ndarray, ratio: float = 0.05) -> int:
    """Move the edge nodes of too-curved tetra10 cells back to their edges' midpoints.

    A cell is too curved when det J at a Gauss point or corner is below ``ratio`` x the
    det J of its straight-sided version (6 V). Straightening is repeated (a shared edge node
    also changes the neighbours) and, as a last resort, applied to every cell, so the result
    is always valid when the linear tetrahedra are. Returns the number of cells straightened.
    """
    from .quality import TET10_EDGES, jacobian_determinants

    def distorted() -> np.ndarray:
        det = np.hstack(
            [
                jacobian_determinants(points, cells, "tetra10", "gauss"),
                jacobian_determinants(points, cells, "tetra10", "nodes"),
            ]
        )
        lin = jacobian_determinants(points, cells[:, :4], "tetra", "nodes")[:, 0]
        return np.flatnonzero(det.min(axis=1) < ratio * lin)

    done = np.zeros(len(cells), dtype=bool)
    for attempt in range(6):
        bad = distorted() if attempt < 5 else np.flatnonzero(~done)
        if len(bad) == 0:
            break
        c = cells[bad]
        mid = 0.5 * (points[c[:, TET10_EDGES[:, 0]]] + points[c[:, TET10_EDGES[:, 1]]])
        points[c[:, 4:].ravel()] = mid.reshape(-1, 3)
        done[bad] = True
    return int(done.sum())


class _GmshSession:
    """Initialise gmsh if needed (finalise it afterwards), else work in a fresh model and
    restore the caller's current model and the options we change."""

    def __init__(self, options: dict[str, float]):
        self.options = options

    def __enter__(self):
        import gmsh

        self.gmsh = gmsh
        self.owner = not gmsh.isInitialized()
        if self.owner:
            gmsh.initialize(readConfigFiles=False, interruptible=False)
            self.saved = {}
            self.previous = None
        else:
            self.saved = {k: gmsh.option.getNumber(k) for k in self.options}
            try:
                self.previous = gmsh.model.getCurrent()
            except Exception:  # no current model
                self.previous = None
        gmsh.option.setNumber("General.Terminal", 0)
        for k, v in self.options.items():
            gmsh.option.setNumber(k, v)
        gmsh.model.add("lambdamuscle_lips")
        return gmsh

    def __exit__(self, *exc):
        gmsh = self.gmsh
        if self.owner:
            gmsh.finalize()
            return False
        try:
            gmsh.model.remove()
            if self.previous:
                gmsh.model.setCurrent(self.previous)
        finally:
            for k, v in self.saved.items():
                gmsh.option.setNumber(k, v)
        return False


def _stadium_prism(occ, g: LipsGeometry, radius: float, x0: float, x1: float) -> int:
    """An OCC volume: the stadium {distance to the core segment <= radius} in the plane
    x = x0, extruded to x1. Its outline has vertices at the midline (y = 0) and the tips."""
    c = g.slit_core
    pts = {
        "top_r": occ.addPoint(x0, c, radius),
        "top_m": occ.addPoint(x0, 0.0, radius),
        "top_l": occ.addPoint(x0, -c, radius),
        "tip_l": occ.addPoint(x0, -c - radius, 0.0),
        "bot_l": occ.addPoint(x0, -c, -radius),
        "bot_m": occ.addPoint(x0, 0.0, -radius),
        "bot_r": occ.addPoint(x0, c, -radius),
        "tip_r": occ.addPoint(x0, c + radius, 0.0),
        "cen_l": occ.addPoint(x0, -c, 0.0),
        "cen_r": occ.addPoint(x0, c, 0.0),
    }
    p = pts
    curves = [
        occ.addLine(p["top_r"], p["top_m"]),
        occ.addLine(p["top_m"], p["top_l"]),
        occ.addCircleArc(p["top_l"], p["cen_l"], p["tip_l"]),
        occ.addCircleArc(p["tip_l"], p["cen_l"], p["bot_l"]),
        occ.addLine(p["bot_l"], p["bot_m"]),
        occ.addLine(p["bot_m"], p["bot_r"]),
        occ.addCircleArc(p["bot_r"], p["cen_r"], p["tip_r"]),
        occ.addCircleArc(p["tip_r"], p["cen_r"], p["top_r"]),
    ]
    loop = occ.addCurveLoop(curves)
    surf = occ.addPlaneSurface([loop])
    out = occ.extrude([(2, surf)], x1 - x0, 0.0, 0.0)
    vols = [t for d, t in out if d == 3]
    occ.remove([(0, p["cen_l"]), (0, p["cen_r"])])
    return vols[0]


# gmsh -> VTK node order: gmsh's tet10 edge nodes 8 and 9 are on edges 2-3 and 1-3, VTK's on
# 1-3 and 2-3
_GMSH_TET10_TO_VTK = np.array([0, 1, 2, 3, 4, 5, 6, 7, 9, 8])


def _tet_mesh(
    g: LipsGeometry, resolution: int, order: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h = _tet_size(resolution)
    options = {
        "General.NumThreads": 1,
        "Mesh.MaxNumThreads1D": 1,
        "Mesh.MaxNumThreads2D": 1,
        "Mesh.MaxNumThreads3D": 1,
        "Mesh.Algorithm": 6,  # Frontal-Delaunay
        "Mesh.Algorithm3D": 1,  # Delaunay
        "Mesh.MeshSizeMin": 0.0,
        "Mesh.MeshSizeMax": h,
        "Mesh.MeshSizeFactor": 1.0,
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeExtendFromBoundary": 1,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.Optimize": 1,
        "Mesh.OptimizeNetgen": 1,
        "Mesh.ElementOrder": 1,
        "Mesh.SecondOrderLinear": 0,
        "Mesh.HighOrderOptimize": 0,
        "Mesh.RandomSeed": 1,
        "Geometry.Tolerance": 1e-12,
        "Geometry.OCCFixDegenerated": 0,
        "Geometry.OCCFixSmallEdges": 0,
        "Geometry.OCCFixSmallFaces": 0,
        "Geometry.OCCSewFaces": 0,
    }
    b = g.slit_radius
    with _GMSH_LOCK, _GmshSession(options) as gmsh:
        occ = gmsh.model.occ
        box = occ.addBox(0.0, -g.width / 2, -g.height / 2, g.depth, g.width, g.height)
        slit = _stadium_prism(occ, g, b, 0.0, g.depth)
        outer = _stadium_prism(occ, g, b + g.oo_outer, g.oo_front, g.oo_back)
        inner = _stadium_prism(occ, g, b + g.oo_inner, g.oo_front, g.oo_back)
        ring, _ = occ.cut([(3, outer)], [(3, inner)])
        tissue, _ = occ.cut([(3, box)], [(3, slit)])
        _, pieces = occ.fragment(tissue, ring)
        occ.synchronize()
        oo_vols = sorted({t for d, t in pieces[1] if d == 3})
        all_vols = sorted({t for d, t in pieces[0] + pieces[1] if d == 3})
        gmsh.model.mesh.generate(3)
        if order == 2:
            gmsh.model.mesh.setOrder(2)
        etype = 11 if order == 2 else 4
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        blocks, is_oo = [], []
        for v in all_vols:
            _, conn = gmsh.model.mesh.getElementsByType(etype, v)
            conn = np.asarray(conn, dtype=np.int64).reshape(-1, 10 if order == 2 else 4)
            blocks.append(conn)
            is_oo.append(np.full(len(conn), v in oo_vols))
    node_tags = np.asarray(node_tags, dtype=np.int64)
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)
    conn = np.concatenate(blocks)
    oo = np.concatenate(is_oo)
    if order == 2:
        conn = conn[:, _GMSH_TET10_TO_VTK]
    # keep the nodes of the volume cells, numbered in increasing tag order
    used = np.unique(conn)
    order_by_tag = np.argsort(node_tags)
    pos = order_by_tag[np.searchsorted(node_tags, used, sorter=order_by_tag)]
    points = coords[pos]
    cells = np.searchsorted(used, conn)
    if order == 2:
        _straighten_distorted(points, cells)
    # gmsh's tetrahedra are positively oriented; make sure (corner volume sign)
    a, b1, c1, d1 = (points[cells[:, m]] for m in range(4))
    neg = np.einsum("ij,ij->i", np.cross(b1 - a, c1 - a), d1 - a) < 0
    if neg.any():
        from .quality import FLIP_PERMUTATION

        ct = "tetra10" if order == 2 else "tetra"
        cells[neg] = cells[neg][:, FLIP_PERMUTATION[ct]]
    return points, cells, oo


# --- sets, fibres --------------------------------------------------------------------------


def _finish(g: LipsGeometry, points, cells, cell_type: str, oo: np.ndarray) -> MeshData:
    md = MeshData(points=points, cells=cells, cell_type=cell_type)
    scale = max(g.width, g.height, g.depth)
    tol = 1e-9 * scale
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    b = g.slit_radius
    front = np.abs(x) < tol
    on_slit = np.abs(g.distance_to_slit(points)) < 1e-6 * b
    mid = np.abs(y) <= g.lip_front_halfwidth + tol
    lip_top = b + g.oo_outer + tol  # the lip front sets reach the OO's outer boundary
    node_sets = {
        "bone": np.flatnonzero(np.abs(x - g.depth) < tol),
        "outer_edge": np.flatnonzero(
            (np.abs(np.abs(y) - g.width / 2) < tol) | (np.abs(np.abs(z) - g.height / 2) < tol)
        ),
        "front": np.flatnonzero(front),
        "upper_lip_front": np.flatnonzero(front & mid & (z > 0) & (z <= lip_top)),
        "lower_lip_front": np.flatnonzero(front & mid & (z < 0) & (z >= -lip_top)),
        "slit_upper": np.flatnonzero(on_slit & (z > tol)),
        "slit_lower": np.flatnonzero(on_slit & (z < -tol)),
    }
    for name, sign in (("upper_lip_point", 1.0), ("lower_lip_point", -1.0)):
        target = np.array([0.0, 0.0, sign * b])
        i = int(np.argmin(np.linalg.norm(points - target, axis=1)))
        node_sets[name] = np.array([i], dtype=np.int64)
    oo_cells = np.flatnonzero(oo)
    fibres = np.tile(np.asarray(TISSUE_FIBRE, dtype=float), (md.num_cells, 1))
    fibres[oo_cells] = g.ring_tangent(md.cell_centroids()[oo_cells])
    md.cell_sets = {
        "all": np.arange(md.num_cells, dtype=np.int64),
        "tissue": np.flatnonzero(~oo),
        "orbicularis_oris": oo_cells,
    }
    md.node_sets = {k: v.astype(np.int64) for k, v in node_sets.items()}
    md.cell_fibres = fibres
    return md


def lips_mesh(
    resolution: int = 2, cell_type: str = "hexahedron", params: LipsGeometry | None = None
) -> MeshData:
    """The lips block (see the module docstring) as a ``MeshData``.

    Args:
        resolution: 1 (a few hundred cells), 2 (default, ~2000), 3, 4, ...: the number of
            cells grows like resolution**3.
        cell_type: ``"hexahedron"`` (structured O-grid, pure NumPy), ``"tetra10"`` (gmsh,
            second order) or ``"tetra"`` (gmsh, first order).
        params: the geometry (``LipsGeometry()`` if None).

    Cell sets: ``all``, ``orbicularis_oris`` (the OO ring), ``tissue`` (the rest).
    Node sets: ``bone`` (back face x = depth; fix), ``outer_edge`` (the cut boundary
    |y| = width/2 or |z| = height/2; fix), ``front`` (x = 0), ``upper_lip_front`` /
    ``lower_lip_front`` (front nodes with |y| <= lip_front_halfwidth, from the slit to the
    OO's outer boundary), ``upper_lip_point`` / ``lower_lip_point`` (one node each: the
    midsagittal front node on the slit edge, (0, 0, +-slit_height/2)), ``slit_upper`` /
    ``slit_lower`` (the nodes of the slit surface with z > 0 / z < 0, e.g. for lip contact).
    ``cell_fibres``: on the OO, the unit tangent of the ring (``LipsGeometry.ring_tangent``,
    counter-clockwise about +x); elsewhere (0, 1, 0), unused by the isotropic tissue.

    The output is deterministic. Cells are positively oriented.
    """
    if isinstance(resolution, bool) or int(resolution) != resolution or resolution < 1:
        raise ValueError(f"resolution must be a positive integer, got {resolution!r}")
    resolution = int(resolution)
    if cell_type not in LIPS_CELL_TYPES:
        raise ValueError(f"cell_type must be one of {LIPS_CELL_TYPES}, got {cell_type!r}")
    g = LipsGeometry() if params is None else params
    if not isinstance(g, LipsGeometry):
        raise TypeError(f"params must be a LipsGeometry, got {type(g).__name__}")
    if cell_type == "hexahedron":
        points, cells, oo = _hex_mesh(g, resolution)
    else:
        points, cells, oo = _tet_mesh(g, resolution, 2 if cell_type == "tetra10" else 1)
    return _finish(g, points, cells, cell_type, oo)
