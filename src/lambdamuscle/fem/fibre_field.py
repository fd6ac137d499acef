"""The reference fibre field a0 of a problem: one unit vector per cell (DG0) or per
quadrature point (a quadrature-space function), from a constant, a function of x, one
vector per mesh cell, or the mesh's own per-cell fibres.

A muscle may have a fibre field of its own (:func:`muscle_fibre_field`, at the quadrature
points; e.g. :class:`~lambdamuscle.mesh.polyline_cells.PolylineFibres`, the nearest fibre
segment's direction): its fibre stress is then s(lam_bar_m) dlam_bar_m/dF with
lam_bar_m = J^(-1/3) |F a0_m|, a :class:`FibreFieldTerm` that carries its own kinematics
(its invariants I4, I5 are those of a0_m) and is varied in closed form through them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, basix, dolfinx, ufl
from lambdamuscle.fem.fe_mesh import FEMesh
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.fem.regions import MaterialRegion, ModelError
from lambdamuscle.fem.variations import StressTerm
from lambdamuscle.materials.kinematics import Kinematics

#: where the fibre directions are sampled
FIBRE_SAMPLING = ("cell", "quadrature")


def unit_rows(v: np.ndarray, what: str, labels: Callable[[int], str] | None = None
              ) -> np.ndarray:
    """Normalise rows; ``labels(i)`` names row i in errors (e.g. the mesh cell index)."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ModelError(f"{what}: expected 3-vectors, got an array of shape {v.shape}")
    n = np.linalg.norm(v, axis=1)
    bad = np.flatnonzero(~np.isfinite(n) | (n < 1e-12))
    if len(bad):
        where = labels(bad[0]) if labels is not None else f"index {bad[0]}"
        raise ModelError(
            f"{what}: {len(bad)} fibre direction(s) of zero or non-finite length "
            f"(first at {where}: {v[bad[0]].tolist()}); fibre vectors must be nonzero"
        )
    return v / n[:, None]


def build_fibre_field(fm: FEMesh, regions: list[MaterialRegion], fibres, sampling: str,
                      quadrature_degree: int):
    """a0 as a DOLFINx function, or None when no fibres are given and none is needed.

    ``fibres``: None (the mesh's per-cell fibres), a 3-vector, one 3-vector per mesh cell
    (in the input mesh's cell order), or a function of the coordinates (3, n) -> (n, 3)."""
    need = [r for r in regions if r.material.has_fibres]
    if fibres is None and fm.cell_fibres is None:
        if need:
            raise ModelError(
                f"missing fibre directions: material {need[0].material.name!r} on cell set "
                f"{need[0].cell_set!r} needs them (give fibres= or per-cell fibres in the mesh)"
            )
        return None
    if sampling == "cell":
        return _cell_fibres(fm, fibres)
    if sampling == "quadrature":
        return _quadrature_fibres(fm, fibres, quadrature_degree)
    raise ModelError(f"fibre_sampling = {sampling!r}: allowed "
                     f"{', '.join(map(repr, FIBRE_SAMPLING))}")


@dataclass
class FibreFieldTerm(StressTerm):
    """A fibre stress s dphi/dF with phi = lam_bar of another fibre field: ``kin`` is the
    kinematics of that field (same F), through whose invariants s and phi are varied."""

    kin: Kinematics | None = None


class RegionMeasure:
    """The problem's volume measure by region: ``dx(tag)`` integrates over region ``tag``'s
    cells, ``dx.muscles(tag)`` over those of them that hold a muscle on a cell set of its own
    (:class:`FibreFieldTerm`), where alone such muscles' terms are integrated.

    The cell tags are the region tags t when no such muscle exists (the forms are those of a
    problem without them); otherwise a region's cells that hold one are tagged t + n (n the
    number of regions) and ``dx(t)`` is the measure over (t, t + n). Fixed at the first use:
    muscles come before it."""

    def __init__(self, problem, metadata: dict):
        self.problem = problem
        self.metadata = metadata
        self._measure = None
        self._split = False

    @property
    def frozen(self) -> bool:
        return self._measure is not None

    def _freeze(self):
        pr = self.problem
        n = len(pr.regions)
        tags = pr.cell_tags
        held = np.zeros(pr.fm.num_local_cells, dtype=bool)
        for m in pr.muscles:
            if m.region is None:
                held[m.cells] = True
        self._split = bool(pr.fm.comm.allreduce(int(held.any()), op=MPI.MAX))
        if self._split:
            values = np.empty(pr.fm.num_local_cells, dtype=np.int32)
            values[tags.indices] = tags.values
            values[held] += n
            cells = np.arange(len(values), dtype=np.int32)
            tags = dolfinx.mesh.meshtags(pr.mesh, pr.mesh.topology.dim, cells, values)
        self._measure = ufl.Measure("dx", domain=pr.mesh, subdomain_data=tags,
                                    metadata=self.metadata)

    def __call__(self, subdomain_id="everywhere", **kwargs):
        if self._measure is None:
            self._freeze()
        if self._split and isinstance(subdomain_id, int | np.integer):
            t = int(subdomain_id)
            subdomain_id = (t, t + len(self.problem.regions))
        return self._measure(subdomain_id, **kwargs)

    def muscles(self, tag: int):
        """The measure over region ``tag``'s cells that hold a muscle of its own set."""
        if self._measure is None:
            self._freeze()
        return self._measure(int(tag) + len(self.problem.regions) if self._split else tag)


def muscle_fibre_field(fm: FEMesh, fibres, quadrature_degree: int, name: str):
    """A muscle's own fibre field at the quadrature points: ``fibres`` a 3-vector or a
    function of the points (n, 3) -> (n, 3) (evaluated on every local cell)."""
    if fibres is None:
        raise ModelError(f"muscle {name!r}: no fibres given for its own fibre field")
    a0 = _quadrature_fibres(fm, fibres, quadrature_degree)
    a0.name = f"{name}_fibre_reference"
    return a0


def _cell_fibres(fm: FEMesh, fibres):
    mesh = fm.mesh
    V0 = dolfinx.fem.functionspace(mesh, ("DG", 0, (3,)))
    a0 = dolfinx.fem.Function(V0, name="fibre_reference")
    ncell = fm.num_local_cells
    orig = fm.original_cell_index

    def cell_label(i):
        return f"mesh cell index {int(orig[i])}"

    if fibres is None:
        vals = unit_rows(fm.cell_fibres, "mesh cell fibres", cell_label)
    elif callable(fibres):
        mid = dolfinx.mesh.compute_midpoints(mesh, 3, np.arange(ncell, dtype=np.int32))
        vals = unit_rows(np.asarray(fibres(mid), dtype=float).reshape(-1, 3),
                         "fibres(x) at cell centroids", cell_label)
    else:
        arr = np.asarray(fibres, dtype=float)
        if arr.shape == (3,):
            vals = np.broadcast_to(unit_rows(arr[None, :], "fibres"), (ncell, 3))
        else:
            n_mesh = fm.comm.allreduce(
                int(orig[: mesh.topology.index_map(3).size_local].max(initial=-1)),
                op=MPI.MAX) + 1
            if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < n_mesh:
                raise ModelError(
                    f"fibres: expected one 3-vector for the whole mesh or one per mesh "
                    f"cell ({n_mesh} x 3), got shape {arr.shape}")
            unit = unit_rows(arr, "fibres", lambda i: f"mesh cell index {i}")
            vals = unit[orig]
    dofs = V0.dofmap.list[:ncell, 0]
    a0.x.array.reshape(-1, 3)[dofs] = vals
    a0.x.scatter_forward()
    return a0


def _quadrature_fibres(fm: FEMesh, fibres, degree: int):
    if fibres is None:
        raise ModelError("fibre_sampling = 'quadrature' needs fibres as a function "
                         "of x (the mesh's per-cell fibres are per cell)")
    mesh = fm.mesh
    qe = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3,), degree=degree)
    Q = dolfinx.fem.functionspace(mesh, qe)
    a0 = dolfinx.fem.Function(Q, name="fibre_reference")
    pts = qe.custom_quadrature()[0] if hasattr(qe, "custom_quadrature") else None
    if pts is None:
        pts, _ = basix.make_quadrature(mesh.basix_cell(), degree)
    ncell = fm.num_local_cells
    xq = compile_expression(ufl.SpatialCoordinate(mesh), pts).eval(
        mesh, np.arange(ncell, dtype=np.int32)).reshape(-1, 3)
    nq = xq.shape[0] // max(ncell, 1)
    orig = fm.original_cell_index

    def point_label(i):
        return f"quadrature point {i % nq} of mesh cell index {int(orig[i // nq])}"

    if callable(fibres):
        vals = unit_rows(np.asarray(fibres(xq), dtype=float).reshape(-1, 3),
                         "fibres(x) at quadrature points", point_label)
    else:
        vals = np.broadcast_to(unit_rows(np.asarray(fibres, float).reshape(1, 3), "fibres"),
                               xq.shape)
    dofs = Q.dofmap.list[:ncell].reshape(-1)
    a0.x.array.reshape(-1, 3)[dofs] = vals
    return a0
