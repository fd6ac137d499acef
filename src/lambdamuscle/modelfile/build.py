"""The finite element problem of a checked model: DOLFINx mesh, material regions, boundary
conditions and loads, muscles and, for dynamic analyses, inertia and damping."""

from __future__ import annotations

from dataclasses import dataclass, field

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import (
    Dirichlet,
    NodalForce,
    Pressure,
    Traction,
    UnilateralSupport,
)
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import FEMesh, create_fe_mesh
from lambdamuscle.fem.point_mass import PointMass
from lambdamuscle.fem.rigid_motion import RigidMotion
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.modelfile.contact_build import contact_pairs
from lambdamuscle.modelfile.meshbuild import muscle_own_fibres
from lambdamuscle.modelfile.model import Model
from lambdamuscle.muscle.fe_muscle import FEMuscle, Muscle
from lambdamuscle.muscle.params import DFMParams, HillParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl

__all__ = ["Simulation", "build_simulation", "newton_options", "step_control"]


@dataclass
class Simulation:
    model: Model
    mesh: MeshData
    fe_mesh: FEMesh
    problem: SolidProblem
    muscles: list[FEMuscle] = field(default_factory=list)
    dynamics: Dynamics | None = None


def newton_options(model: Model) -> NewtonOptions:
    n = model.spec.analysis.newton
    return NewtonOptions(rtol=n.rtol, atol=n.atol, stol=n.stol,
                         max_iterations=n.max_iterations, line_search=n.line_search,
                         min_alpha=n.min_alpha, divergence_factor=n.divergence_factor,
                         tangent=n.tangent, lag_ratio=n.lag_ratio,
                         max_secant_updates=n.max_secant_updates,
                         linear_system=n.linear_system, symmetric=n.symmetric,
                         factorisation=n.factorisation,
                         linear_solver=n.linear_solver, direct_solver=n.direct_solver,
                         convergence=n.convergence,
                         dtol=n.dtol, etol=n.etol, dtol_abs=n.dtol_abs,
                         etol_abs=n.etol_abs, linearised_step=n.linearised_step,
                         linearised_rtol=n.linearised_rtol,
                         linearised_accept=n.linearised_accept,
                         linearised_refresh=n.linearised_refresh,
                         petsc_options=dict(n.petsc_options))


def step_control(model: Model, t_start: float = 0.0, dt: float | None = None) -> StepControl:
    a = model.spec.analysis
    return StepControl(t_end=a.t_end, dt=a.dt if dt is None else dt, dt_min=a.dt_min_value,
                       dt_max=a.dt_max_value, grow=a.grow, cut=a.cut,
                       easy_iterations=a.easy_iterations, t_start=t_start)


def _law(m):
    extra = dict(m.params)
    if m.law == "dfm":
        return DFMParams(**extra, lambda_star=m.signal, name=m.name)
    return HillParams(**extra, **{m.command_is: m.signal}, name=m.name)


def build_simulation(model: Model, md: MeshData, comm=MPI.COMM_WORLD) -> Simulation:
    """Build (not yet solve) the problem; forms compile at the first solve or ``build()``."""
    a = model.spec.analysis
    fm = create_fe_mesh(md, comm)
    regions = [MaterialRegion(m.cell_set, m.material) for m in model.materials]
    dirichlet, loads, supports = [], [], []
    motion_of = {b.index: RigidMotion(b.node_set, **b.rigid) for b in model.boundary
                 if b.type == "rigid-motion"}
    # a support's moves_with: the node set of exactly one rigid motion (checked on loading)
    motions = {b.node_set: motion_of[b.index] for b in model.boundary
               if b.type == "rigid-motion"}
    for b in model.boundary:
        if b.type == "fixed":
            dirichlet += [Dirichlet(b.node_set, c, 0.0) for c in b.components]
        elif b.type == "displacement":
            dirichlet.append(Dirichlet(b.node_set, b.components[0], b.value))
        elif b.type == "nodal-force":
            loads.append(NodalForce(b.node_set, b.vector, b.scale))
        elif b.type == "traction":
            loads.append(Traction(b.node_set, b.vector, b.scale))
        elif b.type == "rigid-motion":
            dirichlet.append(motion_of[b.index])
        elif b.type == "support":
            supports.append(UnilateralSupport(
                b.node_set, **b.support,
                motion=None if b.moves_with is None else motions[b.moves_with]))
        else:
            loads.append(Pressure(b.node_set, b.pressure, b.scale))
    dynamics = None
    if a.type == "dynamic":
        dynamics = Dynamics(a.density, scheme=a.scheme, rayleigh_alpha=a.rayleigh_alpha,
                            rayleigh_beta=a.rayleigh_beta, rho_inf=a.rho_inf,
                            initial_acceleration=a.initial_acceleration, predictor=a.predictor,
                            point_masses=[PointMass(p.node_set, p.mass,
                                                    f"analysis.point_masses[{i}]")
                                          for i, p in enumerate(a.point_masses)])
    pr = SolidProblem(fm, regions, formulation=a.formulation, dirichlet=dirichlet, loads=loads,
                      supports=supports,
                      muscles=[Muscle(m.name, m.cell_set, _law(m),
                                      fibres=muscle_own_fibres(model, md, m))
                               for m in model.muscles],
                      dynamics=dynamics, quadrature_degree=a.quadrature_degree,
                      newton=newton_options(model), variations=a.variations,
                      contacts=contact_pairs(model, md))
    return Simulation(model, md, fm, pr, pr.muscles, pr.dynamics)
