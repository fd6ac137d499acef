"""Boundary-facet terms of the residual: dead tractions, follower pressures and one-sided
penalty supports (:class:`~lambdamuscle.fem.boundary.UnilateralSupport`).

All of them share one facet tagging: load i on tag i + 1, support j on tags
n_loads + 1 + 2 j (its ordinary facets, vertex rule) and n_loads + 2 + 2 j (facets of
degenerate hexahedra, Gauss points).

    traction:  - int s(t) t0 . v dA
    pressure:  - int s(t) (-p J F^-T N) . v dA      (follower: p on the current area)
    support:     int k [g]_+ (n . v) dA,  g = u . n (+ (X - origin) . n for a plane)
                 (a moving obstacle: g = (X + u - y) . R n, UnilateralSupport)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx, ufl
from lambdamuscle.fem.boundary import (
    BoundaryError,
    Pressure,
    Traction,
    UnilateralSupport,
    point_marker,
    value_at,
)
from lambdamuscle.fem.fe_mesh import FEMesh
from lambdamuscle.fem.jit import compile_form


class SurfaceTerms:
    """The surface loads and supports of a problem, their forms and their results."""

    def __init__(self, fm: FEMesh, quadrature_degree: int,
                 loads: Sequence = (), supports: Sequence[UnilateralSupport] = ()):
        self.fm = fm
        self.mesh = fm.mesh
        self.quadrature_degree = quadrature_degree
        self.loads = [ld for ld in loads if isinstance(ld, Traction | Pressure)]
        self.supports: list[UnilateralSupport] = list(supports)
        #: per support (after the form is built): k, h, number of facets, area
        self.info: list[dict] = []
        self._scales: list[tuple[object, Traction | Pressure]] = []
        self._penalty_forms: dict[int, object] = {}  # j -> int k [g]_+ dA (UFL)
        self._vertices: dict[int, tuple] = {}  # j -> (facet vertices, normals)
        self._force_forms: dict[int, object] = {}
        #: j -> (R, c constants, the RigidMotion) of a moving obstacle
        self._motions: dict[int, tuple] = {}
        self._time = 0.0

    def add_support(self, support: UnilateralSupport) -> int:
        self.supports.append(support)
        return len(self.supports) - 1

    # ------------------------------------------------------------------ forms
    def form(self, kin, u, v):
        """The residual contribution (0 when there is nothing on the boundary)."""
        self._scales = []
        if not self.loads and not self.supports:
            return 0
        mesh = self.mesh
        fdim = mesh.topology.dim - 1
        facets, tags = [], []
        for i, ld in enumerate(self.loads):
            f = dolfinx.mesh.locate_entities_boundary(mesh, fdim, point_marker(self.fm, ld.where))
            if mesh.comm.allreduce(len(f), op=MPI.SUM) == 0:
                raise BoundaryError(f"{type(ld).__name__} on {ld.where!r}: no boundary facet "
                                    "has all its nodes there")
            facets.append(f)
            tags.append(np.full(len(f), i + 1, dtype=np.int32))
        n_loads = len(self.loads)
        support_facets = [self._locate_support_facets(sp) for sp in self.supports]
        for j, data in enumerate(support_facets):
            f, collapsed = data[0], data[3]
            facets.append(f)
            tags.append((n_loads + 1 + 2 * j + collapsed).astype(np.int32))
        allf = np.concatenate(facets)
        order = np.argsort(allf)
        ft = dolfinx.mesh.meshtags(mesh, fdim, allf[order], np.concatenate(tags)[order])
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft,
                         metadata={"quadrature_degree": self.quadrature_degree})
        N = ufl.FacetNormal(mesh)
        form = 0
        for i, ld in enumerate(self.loads):
            scale = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
            self._scales.append((scale, ld))
            if isinstance(ld, Traction):
                t0 = ufl.as_vector([float(c) for c in ld.traction])
                form = form - scale * ufl.dot(t0, v) * ds(i + 1)
            else:
                traction = -float(ld.pressure) * kin.J * ufl.inv(kin.F).T * N
                form = form - scale * ufl.dot(traction, v) * ds(i + 1)
        for j, (sp, data) in enumerate(zip(self.supports, support_facets, strict=True)):
            form = form + self._support_form(j, sp, data, ds, n_loads + 1 + 2 * j, u, v)
        return form

    def set_time(self, t: float) -> None:
        self._time = float(t)
        for scale, ld in self._scales:
            scale.value = value_at(ld.scale, t)
        for j in self._motions:
            self._set_motion(j, t)

    def _set_motion(self, j: int, t: float) -> None:
        R, c, motion = self._motions[j]
        R.value[:] = motion.rotation(t)
        c.value[:] = motion.shift(t)

    # ------------------------------------------------------------------ supports
    def _locate_support_facets(self, sp: UnilateralSupport):
        return locate_facets(self.fm, sp)

    def _support_form(self, j: int, sp: UnilateralSupport, data, ds, tag: int, u, v):
        """The penalty term of support j on facet tags ``tag`` (quadrilaterals: the vertex
        rule, weights A/4, so the penalty acts on the facet vertices, where the bilinear gap
        takes its extremes, i.e. node-to-surface contact; with Gauss points the vertices of
        a tilting facet could sink in unchecked) and ``tag + 1`` (facets of degenerate
        hexahedra, whose Jacobian is singular at the repeated vertices: Gauss points)."""
        f, geo, unit, collapsed, cells = data
        mesh = self.mesh
        comm = mesh.comm
        owned = f < mesh.topology.index_map(mesh.topology.dim - 1).size_local
        nf = comm.allreduce(int(owned.sum()), op=MPI.SUM)
        quad = geo.shape[1] == 4
        ds_v = ds(tag, metadata={"quadrature_rule": "GLL", "quadrature_degree": 1}
                  if quad else {"quadrature_degree": self.quadrature_degree})
        ds_g = ds(tag + 1, metadata={"quadrature_degree": self.quadrature_degree})
        ones = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
        area = comm.allreduce(dolfinx.fem.assemble_scalar(compile_form(ones * (ds_v + ds_g))),
                              op=MPI.SUM)
        h = float(np.sqrt(area / nf))
        k = float(sp.penalty) if sp.penalty is not None else sp.factor * sp.modulus / h
        kc = dolfinx.fem.Constant(mesh, PETSc.ScalarType(k))
        if sp.normal == "facet":
            # each facet's own reference outward normal, constant over the facet, held
            # cell-wise (a cell with several support facets: their normalised sum)
            V0 = dolfinx.fem.functionspace(mesh, ("DG", 0, (3,)))
            nfun = dolfinx.fem.Function(V0, name=f"{sp.name}_normal")
            vals = nfun.x.array.reshape(-1, 3)
            dofs = V0.dofmap.list[cells, 0]
            np.add.at(vals, dofs, unit)
            vals[dofs] /= np.linalg.norm(vals[dofs], axis=1)[:, None]
            nfun.x.scatter_forward()
            unit = vals[dofs].copy()
            n = nfun
        else:
            n = ufl.as_vector(sp.normal)
            unit = np.broadcast_to(np.asarray(sp.normal), unit.shape)
        if sp.motion is None:
            g = ufl.dot(u, n)
            if sp.origin is not None:
                g = g + ufl.dot(ufl.SpatialCoordinate(mesh) - ufl.as_vector(sp.origin), n)
        else:
            # the obstacle carried by the rigid motion: g = (X + u - y(P)) . R n,
            # y(P) = R (P - X0) + X0 + c, P = X (the surface) or the plane's origin
            R = dolfinx.fem.Constant(mesh, np.eye(3, dtype=PETSc.ScalarType))
            c = dolfinx.fem.Constant(mesh, np.zeros(3, dtype=PETSc.ScalarType))
            X0 = ufl.as_vector([float(v) for v in sp.motion.point])
            X = ufl.SpatialCoordinate(mesh)
            P = X if sp.origin is None else ufl.as_vector(sp.origin)
            y = ufl.dot(R, P - X0) + X0 + c
            n = ufl.dot(R, n)
            g = ufl.dot(X + u - y, n)
            self._motions[j] = (R, c, sp.motion)
            self._set_motion(j, self._time)
        # [g]_+; ge: at g = 0 (the reference state) the tangent takes the penalty branch,
        # so a body resting on the support starts with its stiffness
        gp = ufl.conditional(ufl.ge(g, 0), g, 0)
        if sp.smoothing > 0.0:
            # the C1 ramp (UnilateralSupport): k g^2 / (2 delta) below delta
            d = float(sp.smoothing)
            gp = ufl.conditional(ufl.le(g, 0), 0,
                                 ufl.conditional(ufl.lt(g, d), g * g / (2 * d), g - d / 2))
        self._penalty_forms[j] = kc * gp * (ds_v + ds_g)
        self.info.append({"name": sp.name, "penalty": k, "h": h, "facets": nf,
                          "area": float(area),
                          "gauss_facets": comm.allreduce(int((collapsed & owned).sum()),
                                                         op=MPI.SUM)})
        # for the penetration report: the facets' vertices and normals
        self._vertices[j] = (geo, unit)
        return kc * gp * ufl.dot(v, n) * (ds_v + ds_g)

    def penetration(self, j: int, geometry_displacement: Callable[[], np.ndarray]) -> float:
        """Largest penetration g (m) over the vertices of support j's facets (>= 0: 0 when
        nothing presses into it; negative: the largest clearance is -value)."""
        geo, unit = self._vertices[j]
        sp = self.supports[j]
        u = geometry_displacement()[geo]
        X = self.mesh.geometry.x[geo]
        if sp.motion is None:
            g = np.einsum("fvi,fi->fv", u, unit)
            if sp.origin is not None:
                g = g + np.einsum("fvi,fi->fv", X - np.asarray(sp.origin), unit)
        else:
            R = sp.motion.rotation(self._time)
            X0 = np.asarray(sp.motion.point)
            P = X if sp.origin is None else np.broadcast_to(np.asarray(sp.origin), X.shape)
            y = (P - X0) @ R.T + X0 + sp.motion.shift(self._time)
            g = np.einsum("fvi,fi->fv", X + u - y, unit @ R.T)
        local = float(np.nanmax(g)) if g.size else -np.inf
        return self.mesh.comm.allreduce(local, op=MPI.MAX)

    def force(self, j: int) -> float:
        """Total normal force (N) of support j on the body: int k [g]_+ dA."""
        if j not in self._force_forms:
            self._force_forms[j] = compile_form(self._penalty_forms[j])
        return self.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(self._force_forms[j]),
                                        op=MPI.SUM)


def locate_facets(fm: FEMesh, sp):
    """(local boundary facets of ``sp`` (a support or contact side: ``where``, ``facing``,
    ``name``), their vertex geometry nodes, their unit
    reference outward normals, whether their cell has repeated nodes (a degenerate
    hexahedron), their cells); facets with fewer than 3 distinct vertices are left out."""
    mesh = fm.mesh
    tdim = mesh.topology.dim
    fdim = tdim - 1
    f = dolfinx.mesh.locate_entities_boundary(mesh, fdim, point_marker(fm, sp.where))
    f = np.asarray(f, dtype=np.int32)
    mesh.topology.create_connectivity(fdim, tdim)
    if len(f):
        geo = dolfinx.mesh.entities_to_geometry(mesh, fdim, f, False).reshape(len(f), -1)
    else:  # a rank with none of the facets: the shape of a facet's geometry nodes
        quad = mesh.topology.cell_type == dolfinx.mesh.CellType.hexahedron
        geo = np.zeros((0, 4 if quad else (3 if fm.geometry_degree == 1 else 6)),
                       dtype=np.int32)
    X = mesh.geometry.x[geo]
    nv = geo.shape[1]
    if len(f) == 0 or nv < 3:
        n = np.zeros((len(f), 3))
    elif nv == 4:  # quadrilateral (tensor-product vertex order): the diagonals
        n = np.cross(X[:, 3] - X[:, 0], X[:, 2] - X[:, 1])
    else:
        n = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    f2c = mesh.topology.connectivity(fdim, tdim)
    cells = np.array([f2c.links(k)[0] for k in f], dtype=np.int32)
    cgeo = mesh.geometry.dofmaps[0][cells] if len(f) else np.zeros((0, 1), dtype=np.int32)
    if len(f):
        out = X.mean(axis=1) - dolfinx.mesh.compute_midpoints(mesh, tdim, cells)
        n *= np.sign(np.einsum("ij,ij->i", n, out))[:, None]
    length = np.linalg.norm(n, axis=1)
    distinct = np.array([len(np.unique(g)) for g in geo], dtype=int)
    collapsed = np.array([len(np.unique(g)) < len(g) for g in cgeo], dtype=bool)
    scale = fm.bounding_box_diagonal()
    keep = (distinct >= 3) & (length > 1e-12 * scale**2)
    unit = n / np.where(length > 0, length, 1.0)[:, None]
    if sp.facing is not None:
        d = np.asarray(sp.facing[0], dtype=float)
        keep &= unit @ (d / np.linalg.norm(d)) > float(sp.facing[1])
    if mesh.comm.allreduce(int(keep.sum()), op=MPI.SUM) == 0:
        raise BoundaryError(f"{sp.name} on {sp.where!r}: no boundary facet has all its "
                            "nodes there" + (" and faces that way" if sp.facing else ""))
    return f[keep], geo[keep], unit[keep], collapsed[keep], cells[keep]
