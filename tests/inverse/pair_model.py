"""The agonist-antagonist pair of ``experiments.antagonist`` (two DFM muscles in series
between walls, homogeneous uniaxial stress) with constant commands, for the inverse tests,
and its 1D twin."""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.experiments.antagonist import AntagonistSettings
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.sets import cell_set_where
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import DFMParams, HillParams
from lambdamuscle.solvers.newton import NewtonOptions


def pair_problem(s: AntagonistSettings, law: str = "dfm", comm=MPI.COMM_WORLD,
                 cells: int = 4, cap: str = "hill"):
    """(problem, {name: FEMuscle}) at r = c = 0 (DFM, ``cap``) or a = 0 (Hill), w = 0."""
    L0, w = s.L0, s.width
    md = box_mesh(2 * L0, w, w, 2 * cells, 1, 1)
    ag_cells = cell_set_where(md, lambda x: x[:, 0] < L0, name="agonist")
    md.cell_sets["antagonist"] = np.setdiff1d(np.arange(md.num_cells), ag_cells)
    md.node_sets["junction"] = np.flatnonzero(np.abs(md.points[:, 0] - L0) < 1e-9 * L0)
    fm = create_fe_mesh(md, comm)
    mat = s.passive_law()
    muscles = []
    for name in ("agonist", "antagonist"):
        sm = s.sigma_max * (s.strength_ratio if name == "agonist" else 1.0)
        if law == "dfm":
            p = DFMParams(sigma_max=sm, k=s.k_value, cap=cap, lambda_star=1.0, name=name)
        else:
            p = HillParams(sigma_max=sm, activation=0.0, force_velocity=False, name=name)
        muscles.append(Muscle(name, name, p))
    pr = SolidProblem(fm, [MaterialRegion("agonist", mat), MaterialRegion("antagonist", mat)],
                      fibres=(1.0, 0.0, 0.0),
                      dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmax", 0),
                                 Dirichlet("ymin", 1), Dirichlet("zmin", 2)],
                      muscles=muscles, newton=NewtonOptions(rtol=1e-11, atol=1e-14))
    fe = {m.name: m for m in pr.muscles}
    pr.build()
    return pr, fe


def twin_equilibrium(s: AntagonistSettings, r: float, c: float) -> tuple[float, float]:
    """(x, k): the 1D twin's junction displacement / L0 and stiffness dF/dx (N/m) at (r, c)."""
    from lambdamuscle.muscle.lumped import (
        LumpedMuscle,
        pair_equilibrium,
        pair_residual,
        passive_from_law,
    )

    lam_ag, lam_an = 1.0 + r - c, 1.0 - r - c
    ag = DFMParams(sigma_max=s.strength_ratio * s.sigma_max, k=s.k_value, cap="hill",
                   lambda_star=lam_ag)
    an = DFMParams(sigma_max=s.sigma_max, k=s.k_value, cap="hill", lambda_star=lam_an)
    law = s.passive_law()
    name = "mooney-rivlin" if s.passive else "neo-hookean"
    prm = {k: v for k, v in law.parameters().items() if k not in ("kappa", "volumetric")}
    passive = passive_from_law(name, prm)
    area = s.width**2
    m_ag, m_an = LumpedMuscle(ag, s.L0, area, passive), LumpedMuscle(an, s.L0, area, passive)
    x = float(pair_equilibrium(m_ag, m_an))
    h = 1e-7
    k = (pair_residual(m_ag, m_an, x + h) - pair_residual(m_ag, m_an, x - h)) / (2 * h) / s.L0
    return x, float(k)
