"""The quasi-static large-deformation solid problem: materials on cell sets, fibres,
boundary conditions and loads, assembled into residual and exact tangent forms.

Total Lagrangian. With the mixed formulation (three-field Hu-Washizu, Simo-Taylor 1991;
FEBio's default for uncoupled laws), the unknowns are (u, p, Jt) and the residuals

    R_u = int (dW_dev/dF + s dlam_bar/dF + p J F^-T) : Grad v dV - f_ext(v)
    R_p = int (J(u) - Jt) q dV
    R_J = int (U'(Jt) - p) r dV

(stationarity of int W_dev + U(Jt) + p (J - Jt) dV). With p, Jt cell-wise constant on
hexahedra this is the mean-dilatation Q1/P0 element. The displacement-only formulation uses
R_u with p = U'(J(u)). The fibre stress s(lam_bar) of the laws (and of the active muscle
laws, through :meth:`SolidProblem.add_fibre_stress`) enters as s dlam_bar/dF.
Tangents are exact. With ``variations="invariant"`` (the default) the material stresses (the
energy, the fibre stresses and the pressure) are varied in closed form through the invariants
(``fem.variations``); everything else (the p and J rows, loads, supports, inertia, and any
stress that depends on the state other than through the invariants) is differentiated by UFL.
``variations="automatic"`` lets UFL differentiate the whole residual (the reference the tests
compare with: the two tangents agree to round-off).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, basix, dolfinx, ufl
from lambdamuscle.fem.boundary import (
    BoundaryError,
    Dirichlet,
    NodalForce,
    Pressure,
    Traction,
    UnilateralSupport,
    point_marker,
    value_at,
)
from lambdamuscle.fem.fe_mesh import FEMesh
from lambdamuscle.fem.jit import compile_expression, compile_form
from lambdamuscle.fem.spaces import create_spaces
from lambdamuscle.fem.variations import (
    StressTerm,
    depends_outside_invariants,
    variation_integrands,
)
from lambdamuscle.materials.base import UncoupledMaterial, volumetric_pressure
from lambdamuscle.materials.kinematics import Kinematics
from lambdamuscle.solvers.newton import NewtonOptions, NewtonResult, NewtonSolver


@dataclass
class MaterialRegion:
    """A law on a named cell set of the mesh."""

    cell_set: str
    material: UncoupledMaterial


#: how the material stresses are differentiated (see the module docstring)
VARIATIONS = ("invariant", "automatic")


class ModelError(ValueError):
    """The model is inconsistent: missing fibres, uncovered cells, unknown sets."""


def collapse(sub):
    """(collapsed space, parent dofs of its dofs) for a subspace (DOLFINx 0.11 returns the
    map as a list of blocks)."""
    V, mapping = sub.collapse()
    if isinstance(mapping, list | tuple):
        if len(mapping) != 1:
            raise RuntimeError("collapse: expected one block")
        mapping = mapping[0]
    return V, np.asarray(mapping, dtype=np.int32)


def _unit_rows(v: np.ndarray, what: str, labels=None) -> np.ndarray:
    """Normalise rows; ``labels[i]`` names row i in errors (e.g. the mesh cell index)."""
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


class SolidProblem:
    """A solid of one or more materials; ``solve()`` finds equilibrium at ``self.time``."""

    def __init__(
        self,
        fm: FEMesh,
        regions: Sequence[MaterialRegion],
        *,
        fibres: np.ndarray | Sequence[float] | Callable[[np.ndarray], np.ndarray] | None = None,
        fibre_sampling: str = "cell",
        formulation: str = "mixed",
        dirichlet: Sequence[Dirichlet] = (),
        loads: Sequence[NodalForce | Traction | Pressure] = (),
        quadrature_degree: int | None = None,
        newton: NewtonOptions | None = None,
        variations: str = "invariant",
    ):
        if variations not in VARIATIONS:
            raise ValueError(f"variations = {variations!r}: allowed are {', '.join(VARIATIONS)}")
        self.variations = variations
        self.fm = fm
        self.mesh = fm.mesh
        self.regions = list(regions)
        self.formulation = formulation
        sc = create_spaces(fm, formulation, quadrature_degree)
        self.W = sc.space
        self.mixed = sc.mixed
        self.quadrature_degree = sc.quadrature_degree
        self.output_degree = sc.output_degree
        self.w = dolfinx.fem.Function(self.W, name="state")
        self.time = 0.0
        self.newton_options = newton or NewtonOptions()
        self._fibre_terms: dict[int, list[Callable]] = {}
        self._build_cell_tags()
        self._dx = ufl.Measure(
            "dx", domain=self.mesh, subdomain_data=self.cell_tags,
            metadata={"quadrature_degree": self.quadrature_degree},
        )
        self.a0 = self._build_fibres(fibres, fibre_sampling)
        self._constants = [self._material_constants(r.material) for r in self.regions]
        if self.mixed:
            Vj, self._j_map = collapse(self.W.sub(2))
            self.w.x.array[self._j_map] = 1.0
        self.dirichlet = list(dirichlet)
        self.loads = list(loads)
        self._solver: NewtonSolver | None = None
        self._schedules: list[tuple[int, str, Callable[[float], float]]] = []
        self._residual_terms: list[Callable] = []
        self._time_hooks: list[Callable[[float], None]] = []
        self._predictor: Callable[[], tuple | None] | None = None
        self._commit_hooks: list[Callable[[float], None]] = []
        self._state_holders: list = []
        self._supports: list[UnilateralSupport] = []
        #: per support (after build): k, h, number of facets, area
        self.support_info: list[dict] = []
        self._support_forms: dict[int, object] = {}  # j -> int k [g]_+ dA (UFL)
        self._support_vertices: dict[int, tuple] = {}  # j -> (facet vertices, normals)

    # ------------------------------------------------------------------ public views
    @property
    def dx(self):
        """The volume measure tagged by region (``problem.dx(tag)``)."""
        return self._dx

    @property
    def constants(self) -> list[dict]:
        """Per region, the UFL constants of the material parameters."""
        return self._constants

    @property
    def solver(self) -> NewtonSolver | None:
        """The Newton solver once built (None before the first solve)."""
        return self._solver

    @property
    def is_built(self) -> bool:
        return self._solver is not None

    # ------------------------------------------------------------------ set-up
    def _build_cell_tags(self) -> None:
        fm = self.fm
        n = fm.num_local_cells
        owner = np.full(n, -1, dtype=np.int32)
        for tag, region in enumerate(self.regions):
            if region.cell_set not in fm.cell_sets:
                import difflib
                close = difflib.get_close_matches(region.cell_set, list(fm.cell_sets), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ModelError(
                    f"material {region.material.name!r} is on unknown cell set "
                    f"{region.cell_set!r}{hint}; known: {', '.join(sorted(fm.cell_sets))}"
                )
            cells = fm.cell_sets[region.cell_set]
            total = fm.comm.allreduce(len(cells), op=MPI.SUM)
            if total == 0:
                raise ModelError(f"material {region.material.name!r}: cell set "
                                 f"{region.cell_set!r} is empty")
            clash = cells[owner[cells] >= 0]
            if len(clash):
                other_tag = owner[clash[0]]
                other = self.regions[other_tag].cell_set
                shared = int(np.sum(owner[clash] == other_tag))
                raise ModelError(
                    f"cell sets {other!r} and {region.cell_set!r} both carry a material "
                    f"({shared} cells in both); each cell takes exactly one material"
                )
            owner[cells] = tag
        missing = int(fm.comm.allreduce(int(np.sum(owner < 0)), op=MPI.SUM))
        if missing:
            raise ModelError(f"{missing} cells have no material; every cell needs one "
                             "(add a region on the remaining cells)")
        cells = np.arange(n, dtype=np.int32)
        self.cell_tags = dolfinx.mesh.meshtags(self.mesh, self.mesh.topology.dim, cells, owner)
        self.region_cells = [np.flatnonzero(owner == t).astype(np.int32)
                             for t in range(len(self.regions))]

    def _build_fibres(self, fibres, sampling: str):
        need = [r for r in self.regions if r.material.has_fibres]
        if fibres is None and self.fm.cell_fibres is None:
            if need:
                raise ModelError(
                    f"missing fibre directions: material {need[0].material.name!r} on cell set "
                    f"{need[0].cell_set!r} needs them (give fibres= or per-cell fibres in the mesh)"
                )
            return None
        mesh = self.mesh
        if sampling == "cell":
            V0 = dolfinx.fem.functionspace(mesh, ("DG", 0, (3,)))
            a0 = dolfinx.fem.Function(V0, name="fibre_reference")
            ncell = self.fm.num_local_cells
            orig = self.fm.original_cell_index

            def cell_label(i):
                return f"mesh cell index {int(orig[i])}"

            if fibres is None:
                vals = _unit_rows(self.fm.cell_fibres, "mesh cell fibres", cell_label)
            elif callable(fibres):
                mid = dolfinx.mesh.compute_midpoints(mesh, 3, np.arange(ncell, dtype=np.int32))
                vals = _unit_rows(np.asarray(fibres(mid), dtype=float).reshape(-1, 3),
                                  "fibres(x) at cell centroids", cell_label)
            else:
                arr = np.asarray(fibres, dtype=float)
                if arr.shape == (3,):
                    vals = np.broadcast_to(_unit_rows(arr[None, :], "fibres"), (ncell, 3))
                else:
                    n_mesh = self.fm.comm.allreduce(
                        int(orig[: self.mesh.topology.index_map(3).size_local].max(initial=-1)),
                        op=MPI.MAX) + 1
                    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < n_mesh:
                        raise ModelError(
                            f"fibres: expected one 3-vector for the whole mesh or one per mesh "
                            f"cell ({n_mesh} x 3), got shape {arr.shape}")
                    unit = _unit_rows(arr, "fibres", lambda i: f"mesh cell index {i}")
                    vals = unit[orig]
            dofs = V0.dofmap.list[:ncell, 0]
            a0.x.array.reshape(-1, 3)[dofs] = vals
            a0.x.scatter_forward()
            return a0
        if sampling == "quadrature":
            if fibres is None:
                raise ModelError("fibre_sampling = 'quadrature' needs fibres as a function "
                                 "of x (the mesh's per-cell fibres are per cell)")
            qe = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3,),
                                              degree=self.quadrature_degree)
            Q = dolfinx.fem.functionspace(mesh, qe)
            a0 = dolfinx.fem.Function(Q, name="fibre_reference")
            pts = qe.custom_quadrature()[0] if hasattr(qe, "custom_quadrature") else None
            if pts is None:
                pts, _ = basix.make_quadrature(mesh.basix_cell(), self.quadrature_degree)
            ncell = self.fm.num_local_cells
            xq = compile_expression(ufl.SpatialCoordinate(mesh), pts).eval(
                mesh, np.arange(ncell, dtype=np.int32)).reshape(-1, 3)
            nq = xq.shape[0] // max(ncell, 1)
            orig = self.fm.original_cell_index

            def point_label(i):
                return f"quadrature point {i % nq} of mesh cell index {int(orig[i // nq])}"

            if callable(fibres):
                vals = _unit_rows(np.asarray(fibres(xq), dtype=float).reshape(-1, 3),
                                  "fibres(x) at quadrature points", point_label)
            else:
                vals = np.broadcast_to(_unit_rows(np.asarray(fibres, float).reshape(1, 3),
                                                  "fibres"), xq.shape)
            dofs = Q.dofmap.list[:ncell].reshape(-1)
            a0.x.array.reshape(-1, 3)[dofs] = vals
            return a0
        raise ModelError(f"fibre_sampling = {sampling!r}: allowed 'cell', 'quadrature'")

    def _material_constants(self, mat: UncoupledMaterial) -> dict:
        c = {}
        for name, value in mat.parameters().items():
            if isinstance(value, float):
                c[name] = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(value))
        for name, value in mat.derived_constants().items():
            c[name] = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(value))
        return c

    def set_material_parameter(self, region: int, name: str, value: float) -> None:
        """Change a parameter between steps without recompiling."""
        mat = self.regions[region].material
        setattr(mat, name, float(value))
        self._constants[region][name].value = float(value)
        for k, v in mat.derived_constants().items():
            self._constants[region][k].value = v

    def schedule_parameter(self, region: int, name: str, value: Callable[[float], float]) -> None:
        """Make a material parameter a function of time (e.g. Blemker's activation)."""
        if name not in self._constants[region]:
            raise ModelError(f"region {region}: material {self.regions[region].material.name!r} "
                             f"has no parameter {name!r}")
        self._schedules.append((region, name, value))

    def add_residual_term(self, builder: Callable) -> None:
        """Add ``builder(problem, u, v)`` (a UFL form, linear in the test function v) to R_u:
        inertia, damping, body forces. Must come before the first solve."""
        if self._solver is not None:
            raise RuntimeError("add_residual_term must come before the first solve")
        self._residual_terms.append(builder)

    def add_time_hook(self, hook: Callable[[float], None]) -> None:
        """``hook(t)`` runs in set_time(t), after the boundary values (e.g. to update
        time-step constants or command signals)."""
        self._time_hooks.append(hook)

    def set_predictor(self, predictor: Callable[[], tuple | None] | None) -> None:
        """``predictor()`` -> (local dofs of w, values) or None: the starting guess of each
        Newton solve (the dynamics' u_n + dt v_n); see :class:`NewtonSolver`."""
        self._predictor = predictor
        if self._solver is not None:
            self._solver.predictor = predictor

    def add_commit_hook(self, hook: Callable[[float], None]) -> None:
        """``hook(t)`` runs when a step to time t has converged (history, velocities)."""
        self._commit_hooks.append(hook)

    def add_state_holder(self, holder) -> None:
        """An object with ``save() -> state`` and ``restore(state)``, saved and restored with
        the solution (checkpoints, step cut-back)."""
        self._state_holders.append(holder)

    def add_support(self, support: UnilateralSupport) -> int:
        """Add a one-sided penalty support (see :class:`UnilateralSupport`); returns its index
        (for :meth:`support_penetration`, :meth:`support_force`). Before the first solve."""
        if self._solver is not None:
            raise RuntimeError("add_support must come before the first solve")
        self._supports.append(support)
        return len(self._supports) - 1

    def add_fibre_stress(self, region: int, term: Callable[[Kinematics], object]) -> None:
        """Add a fibre stress s(kin) (Pa, per reference area along the fibre, in terms of
        lam_bar) on a region: it enters as s dlam_bar/dF (the active-muscle slot)."""
        if self._solver is not None:
            raise RuntimeError("add_fibre_stress must come before the first solve")
        self._fibre_terms.setdefault(region, []).append(term)

    # ------------------------------------------------------------------ forms
    def fields(self):
        if self.mixed:
            u, p, Jt = ufl.split(self.w)
            return u, p, Jt
        return self.w, None, None

    def kinematics(self, u=None):
        if u is None:
            u = self.fields()[0]
        F = ufl.variable(ufl.Identity(3) + ufl.grad(u))
        return Kinematics(F, self.a0)

    def first_piola(self, region: int, kin: Kinematics, p=None):
        """Total first Piola stress of a region (deviatoric + fibre + volumetric),
        P = sum of s dphi/dF over :meth:`material_terms`."""
        P = 0
        for t in self.material_terms(region, kin, p):
            P = P + t.s * ufl.diff(t.phi, kin.F)
        return P

    def material_terms(self, region: int, kin: Kinematics, p=None, dp=None) -> list[StressTerm]:
        """The stresses of a region as terms s dphi/dF: the deviatoric energy (s = 1), the
        fibre stress (phi = lam_bar) and the pressure (phi = J; s = p, or U'(J) when p is
        None). ``dp``: the pressure's trial function (its own derivative)."""
        mat = self.regions[region].material
        c = self._constants[region]
        terms = [StressTerm(1.0, mat.deviatoric_energy(kin, c))]
        s = mat.fibre_stress(kin.lam_bar, c) if mat.has_fibres else None
        for term in self._fibre_terms.get(region, []):
            extra = term(kin)
            s = extra if s is None else s + extra
        if s is not None:
            terms.append(StressTerm(s, kin.lam_bar))
        if p is None:
            terms.append(StressTerm(volumetric_pressure(kin.J, c["kappa"], mat.volumetric), kin.J))
        else:
            terms.append(StressTerm(p, kin.J, s_direction=dp))
        return terms

    def _forms(self):
        """(R, K): the residual form and its exact tangent."""
        u, p, Jt = self.fields()
        tests = ufl.TestFunctions(self.W) if self.mixed else (ufl.TestFunction(self.W),)
        v = tests[0]
        dw = ufl.TrialFunction(self.W)
        du, dp = (ufl.split(dw)[0], ufl.split(dw)[1]) if self.mixed else (dw, None)
        kin = self.kinematics(u)
        closed_R, closed_K, R = 0, 0, 0
        for tag, region in enumerate(self.regions):
            dx = self._dx(tag)
            if self.variations == "automatic":
                P = self.first_piola(tag, kin, p if self.mixed else None)
                R = R + ufl.inner(P, ufl.grad(v)) * dx
            else:
                closed = []
                for t in self.material_terms(tag, kin, p if self.mixed else None, dp):
                    if t.s_direction is None and (
                            depends_outside_invariants(t.s, kin, self.w)
                            or depends_outside_invariants(t.phi, kin, self.w)):
                        P = t.s * ufl.diff(t.phi, kin.F)
                        R = R + ufl.inner(P, ufl.grad(v)) * dx
                    else:
                        closed.append(t)
                rc, kc = variation_integrands(closed, kin, ufl.grad(v), ufl.grad(du))
                closed_R = closed_R + rc * dx
                closed_K = closed_K + kc * dx
            if self.mixed:
                mat = region.material
                q, r = tests[1], tests[2]
                kappa = self._constants[tag]["kappa"]
                R = R + (kin.J - Jt) * q * dx
                R = R + (volumetric_pressure(Jt, kappa, mat.volumetric) - p) * r * dx
        R = R + self._surface_load_forms(kin, v)
        for builder in self._residual_terms:
            R = R + builder(self, u, v)
        if isinstance(R, ufl.Form):
            closed_K = closed_K + ufl.derivative(R, self.w, dw)
        return closed_R + R, closed_K

    def _surface_load_forms(self, kin, v):
        surface = [ld for ld in self.loads if isinstance(ld, Traction | Pressure)]
        self._load_scales = []
        if not surface and not self._supports:
            return 0
        fdim = self.mesh.topology.dim - 1
        facets, tags = [], []
        for i, ld in enumerate(surface):
            f = dolfinx.mesh.locate_entities_boundary(self.mesh, fdim,
                                                      point_marker(self.fm, ld.where))
            if self.mesh.comm.allreduce(len(f), op=MPI.SUM) == 0:
                raise BoundaryError(f"{type(ld).__name__} on {ld.where!r}: no boundary facet "
                                    "has all its nodes there")
            facets.append(f)
            tags.append(np.full(len(f), i + 1, dtype=np.int32))
        # supports: tags 2j + 1 + len(surface) (vertex rule), + 1 (Gauss: facets of
        # collapsed cells)
        support_facets = [self._locate_support_facets(sp) for sp in self._supports]
        for j, data in enumerate(support_facets):
            f, collapsed = data[0], data[3]
            facets.append(f)
            tags.append((len(surface) + 1 + 2 * j + collapsed).astype(np.int32))
        allf = np.concatenate(facets)
        order = np.argsort(allf)
        ft = dolfinx.mesh.meshtags(self.mesh, fdim, allf[order], np.concatenate(tags)[order])
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=ft,
                         metadata={"quadrature_degree": self.quadrature_degree})
        N = ufl.FacetNormal(self.mesh)
        form = 0
        for i, ld in enumerate(surface):
            scale = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
            self._load_scales.append((scale, ld))
            if isinstance(ld, Traction):
                t0 = ufl.as_vector([float(c) for c in ld.traction])
                form = form - scale * ufl.dot(t0, v) * ds(i + 1)
            else:
                traction = -float(ld.pressure) * kin.J * ufl.inv(kin.F).T * N
                form = form - scale * ufl.dot(traction, v) * ds(i + 1)
        for j, (sp, data) in enumerate(zip(self._supports, support_facets, strict=True)):
            form = form + self._support_form(j, sp, data, ds, len(surface) + 1 + 2 * j, v)
        return form

    # ------------------------------------------------------------------ supports
    def _locate_support_facets(self, sp: UnilateralSupport):
        """(local boundary facets of the support, their vertex geometry nodes, their unit
        reference outward normals, whether their cell has repeated nodes (a degenerate
        hexahedron)); facets with fewer than 3 distinct vertices are left out."""
        mesh = self.mesh
        tdim = mesh.topology.dim
        fdim = tdim - 1
        f = dolfinx.mesh.locate_entities_boundary(mesh, fdim, point_marker(self.fm, sp.where))
        f = np.asarray(f, dtype=np.int32)
        mesh.topology.create_connectivity(fdim, tdim)
        geo = dolfinx.mesh.entities_to_geometry(mesh, fdim, f, False).reshape(len(f), -1)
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
        scale = self.fm.bounding_box_diagonal()
        keep = (distinct >= 3) & (length > 1e-12 * scale**2)
        unit = n / np.where(length > 0, length, 1.0)[:, None]
        if sp.facing is not None:
            d = np.asarray(sp.facing[0], dtype=float)
            keep &= unit @ (d / np.linalg.norm(d)) > float(sp.facing[1])
        if self.mesh.comm.allreduce(int(keep.sum()), op=MPI.SUM) == 0:
            raise BoundaryError(f"{sp.name} on {sp.where!r}: no boundary facet has all its "
                                "nodes there" + (" and faces that way" if sp.facing else ""))
        return f[keep], geo[keep], unit[keep], collapsed[keep], cells[keep]

    def _support_form(self, j: int, sp: UnilateralSupport, data, ds, tag: int, v):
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
        u = self.fields()[0]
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
        g = ufl.dot(u, n)
        if sp.origin is not None:
            g = g + ufl.dot(ufl.SpatialCoordinate(mesh) - ufl.as_vector(sp.origin), n)
        # [g]_+; ge: at g = 0 (the reference state) the tangent takes the penalty branch,
        # so a body resting on the support starts with its stiffness
        gp = ufl.conditional(ufl.ge(g, 0), g, 0)
        self._support_forms[j] = kc * gp * (ds_v + ds_g)
        self.support_info.append({"name": sp.name, "penalty": k, "h": h, "facets": nf,
                                  "area": float(area),
                                  "gauss_facets": comm.allreduce(int((collapsed & owned).sum()),
                                                                 op=MPI.SUM)})
        # for the penetration report: the facets' vertices and normals
        self._support_vertices[j] = (geo, unit)
        return kc * gp * ufl.dot(v, n) * (ds_v + ds_g)

    def interpolate_displacement(self, u: Callable[[np.ndarray], np.ndarray]) -> None:
        """Set the displacement of ``w`` to the interpolant of ``u(x)`` (coordinates (3, n) ->
        values (3, n)); the p and J of the mixed formulation are left as they are."""
        if self.mixed:
            V, mapping = collapse(self.W.sub(0))
            f = dolfinx.fem.Function(V)
            f.interpolate(u)
            self.w.x.array[mapping] = f.x.array
        else:
            self.w.interpolate(u)
        self.w.x.scatter_forward()

    def _geometry_displacement(self) -> np.ndarray:
        """u at the geometry nodes (local), (n, 3)."""
        if "_geo_to_u" not in self.__dict__:
            from scipy.spatial import cKDTree
            V, mapping = collapse(self.W.sub(0)) if self.mixed else (self.W, None)
            x = V.tabulate_dof_coordinates()
            d, idx = cKDTree(x).query(self.mesh.geometry.x)
            blocks = np.arange(3 * len(x)).reshape(-1, 3)
            dofs = blocks[idx] if mapping is None else mapping[blocks[idx]]
            self._geo_to_u = (dofs, d < 1e-9 * self.fm.bounding_box_diagonal())
        dofs, matched = self._geo_to_u
        u = self.w.x.array[dofs]
        u[~matched] = np.nan
        return u

    def support_penetration(self, j: int = 0) -> float:
        """Largest penetration g (m) over the vertices of support j's facets (>= 0: 0 when
        nothing presses into it; negative: the largest clearance is -value)."""
        self.build()
        geo, unit = self._support_vertices[j]
        sp = self._supports[j]
        g = np.einsum("fvi,fi->fv", self._geometry_displacement()[geo], unit)
        if sp.origin is not None:
            g = g + np.einsum("fvi,fi->fv", self.mesh.geometry.x[geo] - np.asarray(sp.origin),
                              unit)
        local = float(np.nanmax(g)) if g.size else -np.inf
        return self.mesh.comm.allreduce(local, op=MPI.MAX)

    def support_force(self, j: int = 0) -> float:
        """Total normal force (N) of support j on the body: int k [g]_+ dA."""
        self.build()
        cache = self.__dict__.setdefault("_support_force_forms", {})
        if j not in cache:
            cache[j] = compile_form(self._support_forms[j])
        return self.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(cache[j]), op=MPI.SUM)

    def _collapsed_component(self, i: int):
        sub = self.W.sub(0).sub(i) if self.mixed else self.W.sub(i)
        Vi, mapping = collapse(sub)
        return sub, Vi, mapping

    def locate_component_dofs(self, where, component: int):
        """(dofs in W, dofs in the collapsed component space, that space, subspace)."""
        sub, Vi, mapping = self._collapsed_component(component)
        marker = point_marker(self.fm, where)
        coords = Vi.tabulate_dof_coordinates()
        local = np.flatnonzero(marker(coords.T)).astype(np.int32)
        return mapping[local], local, Vi, sub

    def _build_bcs(self) -> None:
        self._bc_values = []
        bcs = []
        for d in self.dirichlet:
            wd, vd, Vi, sub = self.locate_component_dofs(d.where, d.component)
            if self.mesh.comm.allreduce(len(wd), op=MPI.SUM) == 0:
                raise BoundaryError(f"Dirichlet u{d.component} on {d.where!r}: no node found")
            if d.field is None:
                g = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
                bcs.append(dolfinx.fem.dirichletbc(g, wd, sub))
            else:
                g = dolfinx.fem.Function(Vi)
                bcs.append(dolfinx.fem.dirichletbc(g, [wd, vd], sub))
            self._bc_values.append((g, d))
        self.bcs = bcs
        self._nodal = []
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        for ld in self.loads:
            if isinstance(ld, NodalForce):
                per_comp = []
                for i in range(3):
                    wd, _, _, _ = self.locate_component_dofs(ld.where, i)
                    per_comp.append(wd[wd < n_owned])
                total = self.mesh.comm.allreduce(sum(len(x) for x in per_comp), op=MPI.SUM)
                if total == 0:
                    raise BoundaryError(f"NodalForce on {ld.where!r}: no node found")
                self._nodal.append((per_comp, ld))

    def _add_nodal_forces(self, b: np.ndarray) -> None:
        for per_comp, ld in self._nodal:
            s = value_at(ld.scale, self.time)
            for i in range(3):
                b[per_comp[i]] -= s * ld.force[i]

    def build(self) -> None:
        """Compile forms, boundary conditions and the Newton solver (once)."""
        if self._solver is not None:
            return
        self._build_bcs()
        R, K = self._forms()
        self.residual_form = compile_form(R)
        self.jacobian_form = compile_form(K)
        self._solver = NewtonSolver(self.residual_form, self.jacobian_form, self.w, self.bcs,
                                    self.newton_options,
                                    add_to_residual=self._add_nodal_forces if self._nodal else None,
                                    predictor=self._predictor)
        self.set_time(self.time)

    # ------------------------------------------------------------------ solving
    def set_time(self, t: float) -> None:
        """Set boundary values and loads to their values at time t."""
        self.time = float(t)
        if self._solver is None:
            return
        for g, d in self._bc_values:
            if d.field is None:
                g.value = value_at(d.value, t)
            else:
                g.interpolate(lambda x, d=d: d.field(x, t))
        for scale, ld in self._load_scales:
            scale.value = value_at(ld.scale, t)
        for region, name, f in self._schedules:
            self.set_material_parameter(region, name, float(f(t)))
        for hook in self._time_hooks:
            hook(self.time)

    def solve(self) -> NewtonResult:
        self.build()
        return self._solver.solve()

    def commit_step(self) -> None:
        """The step to self.time converged: advance histories (called by the stepper)."""
        for hook in self._commit_hooks:
            hook(self.time)

    def save_state(self):
        return (self.w.x.array.copy(), [h.save() for h in self._state_holders])

    def restore_state(self, state) -> None:
        w, held = state
        self.w.x.array[:] = w
        for h, s in zip(self._state_holders, held, strict=True):
            h.restore(s)
        if self._solver is not None:
            self._solver.invalidate_tangent()

    # ------------------------------------------------------------------ results
    def internal_force_vector(self) -> PETSc.Vec:
        """R(w) without boundary-condition modification (reaction forces on fixed dofs)."""
        self.build()
        b = dolfinx.fem.petsc.create_vector(self.W)
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.residual_form)
        if self._nodal:
            self._add_nodal_forces(b.array_w)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b

    def reaction_force(self, where) -> np.ndarray:
        """Sum of the residual (= reaction) over the nodes of ``where``, per component (N)."""
        b = self.internal_force_vector()
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        out = np.zeros(3)
        for i in range(3):
            wd, _, _, _ = self.locate_component_dofs(where, i)
            out[i] = b.array_r[wd[wd < n_owned]].sum()
        b.destroy()
        return self.mesh.comm.allreduce(out, op=MPI.SUM)

    def integrate(self, expr_per_region: Callable[[int, Kinematics, object], object]) -> float:
        """sum over regions of int expr dV (reference volume)."""
        u, p, Jt = self.fields()
        kin = self.kinematics(u)
        total = 0
        for tag in range(len(self.regions)):
            total = total + expr_per_region(tag, kin, p) * self._dx(tag)
        val = dolfinx.fem.assemble_scalar(compile_form(total))
        return self.mesh.comm.allreduce(val, op=MPI.SUM)

    def reference_volume(self) -> float:
        return self.integrate(lambda tag, kin, p: 1.0)

    def _average_tensor(self, key: str, builder) -> np.ndarray:
        """Volume average over the reference body of a 3x3 tensor field built per region by
        ``builder(tag, kin, p)`` (one compiled form, tested with DG0 tensors)."""
        cache = self.__dict__.setdefault("_avg_forms", {})
        if key not in cache:
            T0 = dolfinx.fem.functionspace(self.mesh, ("DG", 0, (3, 3)))
            tau = ufl.TestFunction(T0)
            u, p, Jt = self.fields()
            kin = self.kinematics(u)
            form = sum(ufl.inner(builder(t, kin, p if self.mixed else None), tau) * self._dx(t)
                       for t in range(len(self.regions)))
            cache[key] = (compile_form(form), T0.dofmap.index_map.size_local)
        form, n_owned = cache[key]
        vec = dolfinx.fem.assemble_vector(form)
        vec.scatter_reverse(dolfinx.la.InsertMode.add)
        local = vec.array[: n_owned * 9].reshape(-1, 9).sum(axis=0)
        total = self.mesh.comm.allreduce(local, op=MPI.SUM)
        if "_V0" not in self.__dict__:
            self._V0 = self.reference_volume()
        return total.reshape(3, 3) / self._V0

    def average_first_piola(self) -> np.ndarray:
        """Volume average of the first Piola stress P (Pa)."""
        return self._average_tensor("P", self.first_piola)

    def average_cauchy(self) -> np.ndarray:
        """Reference-volume average of the Cauchy stress sigma (Pa); equals sigma for a
        homogeneous state."""
        return self._average_tensor("sigma", self.cauchy)

    def average_deformation_gradient(self) -> np.ndarray:
        return self._average_tensor("F", lambda t, kin, p: kin.F)

    def cauchy(self, tag: int, kin: Kinematics, p=None):
        P = self.first_piola(tag, kin, p)
        return P * kin.F.T / kin.J
