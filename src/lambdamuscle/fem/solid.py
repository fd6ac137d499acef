"""The large-deformation solid problem, composed of its parts: material regions on cell
sets, fibres, boundary conditions, loads, supports, muscles and (optionally) dynamics,
assembled into residual and exact tangent forms.

Total Lagrangian. With the mixed formulation (three-field Hu-Washizu, Simo-Taylor 1991;
FEBio's default for uncoupled laws), the unknowns are (u, p, Jt) and the residuals

    R_u = int (dW_dev/dF + s dlam_bar/dF + p J F^-T) : Grad v dV - f_ext(v)
    R_p = int (J(u) - Jt) q dV
    R_J = int (U'(Jt) - p) r dV

(stationarity of int W_dev + U(Jt) + p (J - Jt) dV). With p, Jt cell-wise constant on
hexahedra this is the mean-dilatation Q1/P0 element. The displacement-only formulation uses
R_u with p = U'(J(u)). The fibre stress s(lam_bar) of the laws (and of the active muscle
laws, given as ``muscles``) enters as s dlam_bar/dF.
Tangents are exact. With ``variations="invariant"`` (the default) the material stresses (the
energy, the fibre stresses and the pressure) are varied in closed form through the invariants
(``fem.variations``); everything else (the p and J rows, loads, supports, inertia, and any
stress that depends on the state other than through the invariants) is differentiated by UFL.
``variations="automatic"`` lets UFL differentiate the whole residual (the reference the tests
compare with: the two tangents agree to round-off).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lambdamuscle._dolfinx import PETSc, dolfinx, ufl
from lambdamuscle.fem import forms, probes
from lambdamuscle.fem.boundary import Dirichlet, NodalForce, Pressure, Traction, UnilateralSupport
from lambdamuscle.fem.conditions import Conditions, collapse, locate_component_dofs
from lambdamuscle.fem.fe_mesh import FEMesh
from lambdamuscle.fem.fibre_field import RegionMeasure, build_fibre_field
from lambdamuscle.fem.jit import compile_form
from lambdamuscle.fem.matrix_assembly import attach_split, split_enabled
from lambdamuscle.fem.parameters import Parameters
from lambdamuscle.fem.regions import MaterialRegion, ModelError, tag_cells
from lambdamuscle.fem.spaces import create_spaces
from lambdamuscle.fem.surface_terms import SurfaceTerms
from lambdamuscle.fem.variations import (
    StressTerm,
)
from lambdamuscle.materials.base import UncoupledMaterial
from lambdamuscle.materials.kinematics import Kinematics
from lambdamuscle.solvers.newton import NewtonOptions, NewtonResult, NewtonSolver

__all__ = ["VARIATIONS", "MaterialRegion", "ModelError", "SolidProblem", "collapse"]

#: how the material stresses are differentiated (see the module docstring)
VARIATIONS = ("invariant", "automatic")


class SolidProblem:
    """A solid of one or more materials; ``solve()`` finds equilibrium at ``self.time``.

    Composed of its parts, all passed in: ``regions`` (a law per cell set), ``fibres``,
    ``dirichlet``, ``loads``, ``supports``, ``muscles`` (:class:`~lambdamuscle.Muscle`, any
    law implementing :class:`~lambdamuscle.ActiveLaw`) and ``dynamics``
    (:class:`~lambdamuscle.Dynamics`, or None for a quasi-static problem). The problem
    realises the muscles (``problem.muscles``) and binds the dynamics (``problem.dynamics``);
    a muscle knows it is dynamic from the problem.
    """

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
        supports: Sequence[UnilateralSupport] = (),
        muscles: Sequence = (),
        dynamics=None,
        quadrature_degree: int | None = None,
        newton: NewtonOptions | None = None,
        variations: str = "invariant",
        contacts: Sequence = (),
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
        self.cell_tags, self.region_cells = tag_cells(fm, self.regions)
        # by region; split where muscles on sets of their own act (fem.fibre_field)
        self._dx = RegionMeasure(self, {"quadrature_degree": self.quadrature_degree})
        self.a0 = build_fibre_field(fm, self.regions, fibres, fibre_sampling,
                                    self.quadrature_degree)
        self._constants = [self._material_constants(r.material) for r in self.regions]
        if self.mixed:
            Vj, self._j_map = collapse(self.W.sub(2))
            self.w.x.array[self._j_map] = 1.0
        self.dirichlet = list(dirichlet)
        self.loads = list(loads)
        self.surface = SurfaceTerms(fm, self.quadrature_degree, self.loads, supports)
        #: the contact pairs (:class:`~lambdamuscle.ContactPair`), None without any
        self.contact = None
        if contacts:
            from lambdamuscle.fem.contact import ContactSet
            self.contact = ContactSet(self, contacts)
        self._solver: NewtonSolver | None = None
        self._schedules: list[tuple[int, str, Callable[[float], float]]] = []
        self.residual_terms: list[Callable] = []
        self.fibre_terms: dict[int, list[Callable]] = {}
        #: per region, builders kin -> FibreFieldTerm (muscles on any cell set, own fibres)
        self.fibre_field_terms: dict[int, list[Callable]] = {}
        self._time_hooks: list[Callable[[float], None]] = []
        self._predictor: Callable[[], tuple | None] | None = None
        self._commit_hooks: list[Callable[[float], None]] = []
        self._state_holders: list = []
        if self.contact is not None:  # its multipliers (augmented Lagrangian) are history
            self._state_holders.append(self.contact)
        self._averages = probes.TensorAverages(self)
        self._geo_to_u = None
        self.conditions: Conditions | None = None
        self.bcs: list = []
        self._cell_tree = None
        self._u_space = None
        self.dynamics = None
        self.muscles = []
        for m in muscles:
            self.add_muscle(m, dynamic=dynamics is not None)
        if dynamics is not None:
            dynamics.bind(self)
            self.dynamics = dynamics

    # ------------------------------------------------------------------ public views
    @property
    def dx(self):
        """The volume measure tagged by region (``problem.dx(tag)``)."""
        return self._dx

    @property
    def constants(self) -> list[Parameters]:
        """Per region, the UFL constants of the material parameters."""
        return self._constants

    @property
    def solver(self) -> NewtonSolver | None:
        """The Newton solver once built (None before the first solve)."""
        return self._solver

    @property
    def is_built(self) -> bool:
        return self._solver is not None

    def displacement_space(self):
        """(V, dofs): the displacement's own (collapsed) space and the dofs of w that hold
        its dofs (``w.x.array[dofs]`` is u on V); cached."""
        if self._u_space is None:
            if self.mixed:
                self._u_space = collapse(self.W.sub(0))
            else:
                self._u_space = (self.W, np.arange(self.w.x.array.size, dtype=np.int32))
        return self._u_space

    @property
    def u(self) -> dolfinx.fem.Function:
        """The current displacement (m) on its own space: a copy of w's displacement part,
        named "displacement"."""
        V, dofs = self.displacement_space()
        u = dolfinx.fem.Function(V, name="displacement")
        u.x.array[:] = self.w.x.array[dofs]
        return u

    @property
    def support_info(self) -> list[dict]:
        """Per support (after build): its name, penalty k, facet size h, facets, area."""
        return self.surface.info

    def muscle(self, name: str):
        """The realised muscle of that name."""
        for m in self.muscles:
            if m.name == name:
                return m
        raise KeyError(f"no muscle {name!r} (muscles: {', '.join(m.name for m in self.muscles)})")

    # ------------------------------------------------------------------ parameters
    def _material_constants(self, mat: UncoupledMaterial) -> Parameters:
        values = {k: v for k, v in mat.parameters().items() if isinstance(v, float)}
        values.update(mat.derived_constants())
        return Parameters(self.mesh, values)

    def set_material_parameter(self, region: int, name: str, value: float) -> None:
        """Change a parameter between steps without recompiling."""
        mat = self.regions[region].material
        setattr(mat, name, float(value))
        self._constants[region].set(name, value)
        for k, v in mat.derived_constants().items():
            self._constants[region].set(k, v)

    def schedule_parameter(self, region: int, name: str, value: Callable[[float], float]) -> None:
        """Make a material parameter a function of time (e.g. Blemker's activation)."""
        if name not in self._constants[region]:
            raise ModelError(f"region {region}: material {self.regions[region].material.name!r} "
                             f"has no parameter {name!r}")
        self._schedules.append((region, name, value))

    # ------------------------------------------------------------------ extension points
    def _before_build(self, what: str) -> None:
        if self._solver is not None:
            raise RuntimeError(f"{what} must come before the first solve")

    def add_muscle(self, muscle, dynamic: bool | None = None):
        """Realise a :class:`~lambdamuscle.Muscle` on this problem (before the first solve;
        prefer ``SolidProblem(..., muscles=[...])``)."""
        from lambdamuscle.muscle.fe_muscle import FEMuscle

        self._before_build("add_muscle")
        if self._dx.frozen and (getattr(muscle, "fibres", None) is not None or not any(
                r.cell_set == muscle.cell_set for r in self.regions)):
            raise RuntimeError("add_muscle on a cell set of its own must come before the "
                               "problem's measure is first used (pass muscles=[...])")
        self._realising_muscle = True
        try:
            fe = FEMuscle(self, muscle, dynamic=self.dynamics is not None if dynamic is None
                          else dynamic)
        finally:
            self._realising_muscle = False
        if fe.region is not None:
            self.add_fibre_stress(fe.region, fe.fibre_stress)
        for tag in fe.regions:
            self.fibre_field_terms.setdefault(tag, []).append(fe.stress_term)
        self.add_time_hook(fe.on_time)
        self.add_commit_hook(fe.on_commit)
        self.add_state_holder(fe)
        self.muscles.append(fe)
        return fe

    def add_support(self, support: UnilateralSupport) -> int:
        """Add a one-sided penalty support (see :class:`UnilateralSupport`); returns its index
        (for :meth:`support_penetration`, :meth:`support_force`). Before the first solve;
        prefer ``SolidProblem(..., supports=[...])``."""
        self._before_build("add_support")
        return self.surface.add_support(support)

    def add_residual_term(self, builder: Callable) -> None:
        """Add ``builder(problem, u, v)`` (a UFL form, linear in the test function v) to R_u:
        inertia, damping, body forces. Must come before the first solve."""
        self._before_build("add_residual_term")
        self.residual_terms.append(builder)

    def add_fibre_stress(self, region: int, term: Callable[[Kinematics], object]) -> None:
        """Add a fibre stress s(kin) (Pa, per reference area along the fibre, in terms of
        lam_bar) on a region: it enters as s dlam_bar/dF (the active-muscle slot)."""
        self._before_build("add_fibre_stress")
        self.fibre_terms.setdefault(region, []).append(term)

    def add_time_hook(self, hook: Callable[[float], None]) -> None:
        """``hook(t)`` runs in set_time(t), after the boundary values (e.g. to update
        time-step constants or command signals)."""
        self._time_hooks.append(hook)

    def add_commit_hook(self, hook: Callable[[float], None]) -> None:
        """``hook(t)`` runs when a step to time t has converged (history, velocities)."""
        self._commit_hooks.append(hook)

    def add_state_holder(self, holder) -> None:
        """An object with ``save() -> state`` and ``restore(state)``, saved and restored with
        the solution (checkpoints, step cut-back)."""
        self._state_holders.append(holder)

    def set_predictor(self, predictor: Callable[[], tuple | None] | None) -> None:
        """``predictor()`` -> (local dofs of w, values) or None: the starting guess of each
        Newton solve (the dynamics' u_n + dt v_n); see :class:`NewtonSolver`."""
        self._predictor = predictor
        if self._solver is not None:
            self._solver.predictor = predictor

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

    def cauchy(self, tag: int, kin: Kinematics, p=None):
        """sigma = P F^T / J of a region."""
        return self.first_piola(tag, kin, p) * kin.F.T / kin.J

    def material_terms(self, region: int, kin: Kinematics, p=None, dp=None) -> list[StressTerm]:
        """The stresses of a region as terms s dphi/dF (:func:`.forms.material_terms`)."""
        return forms.material_terms(self, region, kin, p, dp)

    def _forms(self, split: bool = False):
        """(R, K): the residual form and its exact tangent (:func:`.forms.residual_forms`);
        ``split``: (R, K, the tangent's split or None)."""
        return forms.residual_forms(self, split=split)

    # ------------------------------------------------------------------ dofs and values
    def interpolate_displacement(self, u: Callable[[np.ndarray], np.ndarray]) -> None:
        """Set the displacement of ``w`` to the interpolant of ``u(x)`` (coordinates (3, n) ->
        values (3, n)); the p and J of the mixed formulation are left as they are. With
        dynamics, the body starts from there (u_n; velocity and acceleration as they were)."""
        V, mapping = self.displacement_space()
        f = dolfinx.fem.Function(V)
        f.interpolate(u)
        self.w.x.array[mapping] = f.x.array
        self.w.x.scatter_forward()
        if self.dynamics is not None:
            self.dynamics.u_n.x.array[:] = self.w.x.array[self.dynamics.dofs]

    def _geometry_displacement(self) -> np.ndarray:
        """u at the geometry nodes (local), (n, 3)."""
        if self._geo_to_u is None:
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

    def displacement_at(self, points) -> np.ndarray:
        """u (m) at reference points (n, 3) -> (n, 3); NaN outside the mesh (collective)."""
        if self._cell_tree is None:
            self._cell_tree = probes.cell_tree(self.mesh)
        return probes.evaluate_at(self.u, points, self._cell_tree)

    def locate_component_dofs(self, where, component: int):
        """(dofs in W, dofs in the collapsed component space, that space, subspace)."""
        return locate_component_dofs(self.fm, self.W, self.mixed, where, component)

    def add_nodal_forces(self, b: np.ndarray) -> None:
        """Subtract the nodal forces at the current time from a residual array b."""
        if self.conditions is not None:
            self.conditions.add_nodal_forces(b)

    # ------------------------------------------------------------------ solving
    def build(self) -> None:
        """Compile forms, boundary conditions and the Newton solver (once)."""
        if self._solver is not None:
            return
        self.conditions = Conditions(self, self.dirichlet, self.loads)
        self.bcs = self.conditions.bcs
        # built once (builders may keep state); the split only where it may be used
        R, K, split = self._forms(split=True) if split_enabled() else (*self._forms(), None)
        #: the UFL residual and tangent (for derivatives: sensitivities, inverse problems)
        self.residual_ufl, self.jacobian_ufl = R, K
        self.residual_form = compile_form(R)
        self.jacobian_form = compile_form(K)
        attach_split(self.jacobian_form, self, split)  # its material part for the loop
        add = self.add_nodal_forces if self.conditions.nodal else None
        if self.contact is not None:  # contact: non-UFL residual and tangent entries
            self.contact.build()
            add = self._add_contact_and_nodal_forces
        self._solver = NewtonSolver(self.residual_form, self.jacobian_form, self.w, self.bcs,
                                    self.newton_options, add_to_residual=add,
                                    predictor=self._predictor, extra_tangent=self.contact)
        self.set_time(self.time)

    def _add_contact_and_nodal_forces(self, b: np.ndarray) -> None:
        self.contact.add_residual(b)
        self.add_nodal_forces(b)

    def contact_results(self) -> dict[str, dict]:
        """Per contact pair (by name): force_N, max_penetration_m, active_points, ... at the
        current state (:meth:`ContactSet.results <lambdamuscle.fem.contact.ContactSet.results>`;
        collective); {} without contact."""
        if self.contact is None:
            return {}
        self.build()
        return self.contact.results()

    def set_time(self, t: float) -> None:
        """Set boundary values, loads, schedules and commands to their values at time t."""
        self.time = float(t)
        if self._solver is None:
            return
        self.conditions.set_time(t)
        self.surface.set_time(t)
        for region, name, f in self._schedules:
            self.set_material_parameter(region, name, float(f(t)))
        for hook in self._time_hooks:
            hook(self.time)

    def solve(self) -> NewtonResult:
        self.build()
        if self.contact is None:
            return self._solver.solve()
        return self.contact.solve(self._newton_solve)

    def _newton_solve(self, first: bool = True) -> NewtonResult:
        """One Newton solve; ``first = False`` (a re-solve after a contact augmentation)
        starts from the current w, without the predictor, its increment tests relative to
        the step's start (``NewtonSolver.solve(resume=True)``)."""
        if first:
            return self._solver.solve()
        predictor, self._solver.predictor = self._solver.predictor, None
        try:
            return self._solver.solve(resume=True)
        finally:
            self._solver.predictor = predictor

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
    def support_penetration(self, j: int = 0) -> float:
        """Largest penetration g (m) over the vertices of support j's facets (>= 0: 0 when
        nothing presses into it; negative: the largest clearance is -value)."""
        self.build()
        return self.surface.penetration(j, self._geometry_displacement)

    def support_force(self, j: int = 0) -> float:
        """Total normal force (N) of support j on the body: int k [g]_+ dA."""
        self.build()
        return self.surface.force(j)

    def internal_force_vector(self) -> PETSc.Vec:
        """R(w) without boundary-condition modification (reaction forces on fixed dofs)."""
        return probes.internal_force_vector(self)

    def reaction_force(self, where) -> np.ndarray:
        """Sum of the residual (= reaction) over the nodes of ``where``, per component (N)."""
        return probes.reaction_force(self, where)

    def integrate(self, expr_per_region: Callable[[int, Kinematics, object], object]) -> float:
        """sum over regions of int expr(tag, kin, p) dV (reference volume)."""
        return probes.integrate(self, expr_per_region)

    def reference_volume(self) -> float:
        return self.integrate(lambda tag, kin, p: 1.0)

    def average_first_piola(self) -> np.ndarray:
        """Volume average of the first Piola stress P (Pa)."""
        return self._averages("P", self.first_piola)

    def average_cauchy(self) -> np.ndarray:
        """Reference-volume average of the Cauchy stress sigma (Pa); equals sigma for a
        homogeneous state."""
        return self._averages("sigma", self.cauchy)

    def average_deformation_gradient(self) -> np.ndarray:
        return self._averages("F", lambda t, kin, p: kin.F)
