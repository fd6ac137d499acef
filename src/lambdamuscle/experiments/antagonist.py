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
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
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
    fm = create_fe_mesh(md, comm)
    law = s.passive_law()
    ag, an = s.laws()
    pr = SolidProblem(
        fm, [MaterialRegion("agonist", law), MaterialRegion("antagonist", law)],
        fibres=(1.0, 0.0, 0.0),
        dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmax", 0), Dirichlet("ymin", 1),
                   Dirichlet("zmin", 2)],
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
    return {"x_3d": total / count / L0, "force_N": float(-force),
            "newton_iterations": summary.newton_iterations, "steps": len(summary.steps)}


def run_antagonist_1d(s: AntagonistSettings) -> dict:
    from lambdamuscle.muscle.lumped import LumpedMuscle, pair_equilibrium, passive_from_law

    ag, an = s.laws()
    law = s.passive_law()
    name = "mooney-rivlin" if s.passive else "neo-hookean"
    prm = {k: v for k, v in law.parameters().items() if k not in ("kappa", "volumetric")}
    passive = passive_from_law(name, prm)
    area = s.width**2
    m_ag = LumpedMuscle(ag, s.L0, area, passive)
    m_an = LumpedMuscle(an, s.L0, area, passive)
    return {"x_1d": float(pair_equilibrium(m_ag, m_an, t=1.0))}


def run_antagonist(s: AntagonistSettings) -> dict:
    out = {"r": s.r, "c": s.c, "k": s.k_value, "strength_ratio": s.strength_ratio,
           "passive": s.passive}
    lam_ag, lam_an = s.thresholds()
    out.update({"lambda_star_agonist": lam_ag, "lambda_star_antagonist": lam_an})
    out.update(run_antagonist_3d(s))
    out.update(run_antagonist_1d(s))
    out["difference"] = out["x_3d"] - out["x_1d"]
    return out
