"""The agonist-antagonist pair: two muscles in series between fixed walls (3D and 1D).

Each muscle has rest length L0 and a square cross-section, fibres along the axis x. The
agonist occupies 0 < x < L0, the antagonist L0 < x < 2 L0; the walls x = 0 and x = 2 L0 hold
u_x = 0 and let the ends slide laterally (symmetry planes y = 0, z = 0 remove rigid motion),
so that each muscle is in homogeneous uniaxial stress and the 3D model can be compared with
its 1D twin exactly. Commands (Feldman's R and C, stretch units):

    lambda*_agonist = 1 + r - c,    lambda*_antagonist = 1 - r - c

ramped from r = c = 0 (no force) over pseudo-time [0, 1], quasi-static. The agonist's
sigma_max is S times the antagonist's. Passive tissue: the face tissue law (Mooney-Rivlin
c10 = 2500 Pa, c20 = 1175 Pa) in parallel in both muscles, or a negligible matrix (off).
Result: x = junction displacement / L0, positive when the agonist lengthens.

Joint stiffness at the equilibrium (N/m): the force per metre of junction displacement,

    3D: K = 1 / (mean u_x of the junction nodes per unit force there), from one solve with
        the FE tangent at the equilibrium (``lambdamuscle.fem.stiffness``);
    1D: K = (F_ag'(1 + x) + F_ant'(1 - x)) / L0 in closed form
        (``lumped.pair_stiffness_closed_form``).

``junction_force`` (N, along +x, split over the junction nodes) loads the junction, so that
a finite difference of two equilibria checks the tangent. Tensions (N, positive pulling):
3D from the wall reactions (agonist at x = 0, antagonist at x = 2 L0), 1D A0 (s + P).
With ``passive`` off the 3D model keeps a negligible matrix (neo-Hookean, mu = 1e-4
sigma_max) for a well-posed FE problem; the 1D twin then has no passive stress at all, so
the equal-strength pair gives x = r there exactly (the matrix moves the 3D x by ~1e-4 of r).

Newton keeps its factorised tangent while |R| at least halves per iteration (``tangent =
"lagged"``, :mod:`lambdamuscle.solvers.newton`): at 236 unknowns a residual costs ~0.1 ms and
a tangent + factorisation ~0.6 ms, so 102 cheap iterations with 3 factorisations beat 31 full
ones (0.020 s against 0.025 s for the default pair; x equal to 1e-11 relative).
``newton={"tangent": "full"}`` restores full Newton.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet, NodalForce
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.fem.stiffness import tangent_stiffness
from lambdamuscle.materials.isotropic import MooneyRivlin, NeoHookean
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.sets import cell_set_where
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import C_LITERATURE, DFMParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

#: Newton settings of the 3D pair (``AntagonistSettings.newton`` overrides them)
ANTAGONIST_NEWTON = {"tangent": "lagged"}


@dataclass
class AntagonistSettings:
    r: float = 0.05
    c: float = 0.05
    k: float | None = None          # default c_lit * L0
    strength_ratio: float = 1.0
    passive: bool = True
    L0: float = 0.03
    width: float = 0.003
    sigma_max: float = 1.0e5        # antagonist's (Pa)
    cells_per_muscle: int = 8
    kappa: float = 1.0e9
    tissue: dict = field(default_factory=lambda: {"c10": 2500.0, "c20": 1175.0})
    steps: int = 10
    #: external force on the junction along +x (N), for finite-difference checks
    junction_force: float = 0.0
    #: NewtonOptions fields over ANTAGONIST_NEWTON
    newton: dict = field(default_factory=dict)

    @property
    def k_value(self) -> float:
        return self.k if self.k is not None else C_LITERATURE * self.L0

    def thresholds(self, t: float = 1.0) -> tuple[float, float]:
        return 1.0 + t * (self.r - self.c), 1.0 - t * (self.r + self.c)

    def passive_law(self):
        if self.passive:
            return MooneyRivlin(kappa=self.kappa, **self.tissue)
        return NeoHookean(mu=1e-4 * self.sigma_max, kappa=self.kappa)

    def laws(self) -> tuple[DFMParams, DFMParams]:
        k = self.k_value
        ag = DFMParams(sigma_max=self.strength_ratio * self.sigma_max, k=k, cap="hill",
                       lambda_star=lambda t: self.thresholds(min(max(t, 0.0), 1.0))[0],
                       name="agonist")
        an = DFMParams(sigma_max=self.sigma_max, k=k, cap="hill",
                       lambda_star=lambda t: self.thresholds(min(max(t, 0.0), 1.0))[1],
                       name="antagonist")
        return ag, an


def run_antagonist_3d(s: AntagonistSettings, comm=MPI.COMM_WORLD) -> dict:
    n = int(s.cells_per_muscle)
    L0, w = s.L0, s.width
    md = box_mesh(2 * L0, w, w, 2 * n, 1, 1)
    ag_cells = cell_set_where(md, lambda x: x[:, 0] < L0, name="agonist")
    md.cell_sets["antagonist"] = np.setdiff1d(np.arange(md.num_cells), ag_cells)
    n_junction = int(np.count_nonzero(np.abs(md.points[:, 0] - L0) < 1e-9 * L0))
    fm = create_fe_mesh(md, comm)
    law = s.passive_law()
    ag, an = s.laws()

    def at_junction(x):
        return np.abs(x[0] - L0) < 1e-9 * L0

    loads = []
    if s.junction_force != 0.0:
        loads.append(NodalForce(at_junction, (float(s.junction_force) / n_junction, 0.0, 0.0),
                                scale=lambda t: min(max(t, 0.0), 1.0)))
    pr = SolidProblem(
        fm, [MaterialRegion("agonist", law), MaterialRegion("antagonist", law)],
        fibres=(1.0, 0.0, 0.0),
        dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmax", 0), Dirichlet("ymin", 1),
                   Dirichlet("zmin", 2)],
        loads=loads,
        muscles=[Muscle("agonist", "agonist", ag), Muscle("antagonist", "antagonist", an)],
        newton=NewtonOptions(**(ANTAGONIST_NEWTON | s.newton)),
    )
    summary = run_steps(pr, StepControl(t_end=1.0, dt=1.0 / s.steps, dt_max=1.0 / s.steps))
    V, mapping = collapse(pr.W.sub(0).sub(0) if pr.mixed else pr.W.sub(0))
    xd = V.tabulate_dof_coordinates()
    owned = V.dofmap.index_map.size_local
    junction = np.flatnonzero(np.abs(xd[:owned, 0] - L0) < 1e-9 * L0)
    total = comm.allreduce(float(pr.w.x.array[mapping[junction]].sum()), op=MPI.SUM)
    count = comm.allreduce(len(junction), op=MPI.SUM)
    force = pr.reaction_force("xmax")[0]
    force_ag = pr.reaction_force("xmin")[0]
    stiffness = tangent_stiffness(pr, at_junction, (1.0, 0.0, 0.0)).stiffness
    return {"x_3d": total / count / L0, "force_N": float(-force),
            "tension_agonist_N": float(-force_ag), "tension_antagonist_N": float(force),
            "stiffness_3d_N_per_m": float(stiffness),
            "newton_iterations": summary.newton_iterations, "steps": len(summary.steps)}


def lumped_pair(s: AntagonistSettings):
    """The 1D twins (agonist, antagonist) of the pair: the same laws, area width^2, the tissue
    in parallel when ``passive`` is on (none when off)."""
    from lambdamuscle.muscle.lumped import LumpedMuscle, passive_from_law

    ag, an = s.laws()
    passive = None
    if s.passive:
        law = s.passive_law()
        prm = {k: v for k, v in law.parameters().items() if k not in ("kappa", "volumetric")}
        passive = passive_from_law("mooney-rivlin", prm)
    area = s.width**2
    return LumpedMuscle(ag, s.L0, area, passive), LumpedMuscle(an, s.L0, area, passive)


def run_antagonist_1d(s: AntagonistSettings) -> dict:
    from lambdamuscle.muscle.lumped import pair_equilibrium, pair_stiffness_closed_form

    m_ag, m_an = lumped_pair(s)
    if s.junction_force != 0.0:
        raise ValueError("run_antagonist_1d: junction_force is a 3D check only (give 0)")
    x = float(pair_equilibrium(m_ag, m_an, t=1.0))
    return {"x_1d": x,
            "stiffness_1d_N_per_m": pair_stiffness_closed_form(m_ag, m_an, x, t=1.0),
            "tension_agonist_1d_N": float(m_ag.static_force(1.0 + x, 1.0)),
            "tension_antagonist_1d_N": float(m_an.static_force(1.0 - x, 1.0))}


def run_antagonist(s: AntagonistSettings) -> dict:
    out = {"r": s.r, "c": s.c, "k": s.k_value, "strength_ratio": s.strength_ratio,
           "passive": s.passive}
    lam_ag, lam_an = s.thresholds()
    out.update({"lambda_star_agonist": lam_ag, "lambda_star_antagonist": lam_an})
    out.update(run_antagonist_3d(s))
    out.update(run_antagonist_1d(s))
    out["difference"] = out["x_3d"] - out["x_1d"]
    out["stiffness_ratio_3d_1d"] = out["stiffness_3d_N_per_m"] / out["stiffness_1d_N_per_m"]
    return out
