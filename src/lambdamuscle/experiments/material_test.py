"""Homogeneous material tests on a cube with the FE solver.

Fibres along x. Modes (L = cube edge, s = the load parameter):
    uniaxial      u_x = (s - 1) L on x = L; x = 0, y = 0, z = 0 held normally (symmetry);
                  lateral faces traction-free -> sigma_yy = sigma_zz = 0
    equibiaxial   as uniaxial plus u_y = (s - 1) L on y = L; z = L free -> sigma_zz = 0
    simple-shear  every node u = (s Y, 0, 0): F = [[1, s, 0], [0, 1, 0], [0, 0, 1]]
Each load level is reached from the previous one by load stepping (continuation), starting
from the undeformed cube. Reported: s, volume-averaged P11 and sigma11 (Pa), J.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.base import UncoupledMaterial
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

MODES = ("uniaxial", "equibiaxial", "simple-shear")


@dataclass
class MaterialTestRow:
    load: float
    P: np.ndarray
    sigma: np.ndarray
    F: np.ndarray

    @property
    def J(self) -> float:
        return float(np.linalg.det(self.F))


def _path(levels: Sequence[float], rest: float, max_increment: float):
    """Piecewise-linear s(t) through rest, levels[0], levels[1], ... at t = 0, 1, 2, ...,
    and the substep dt so that no increment exceeds max_increment."""
    knots = np.concatenate([[rest], np.asarray(levels, dtype=float)])
    jumps = np.abs(np.diff(knots))
    sub = max(1, math.ceil(float(jumps.max(initial=0.0)) / max_increment - 1e-9))
    t_knots = np.arange(len(knots), dtype=float)

    def s_of_t(t: float) -> float:
        return float(np.interp(t, t_knots, knots))

    return s_of_t, 1.0 / sub


def run_material_test(material: UncoupledMaterial, mode: str, levels: Sequence[float], *,
                      edge: float = 1e-3, cells_per_edge: int = 1, cell_type: str = "hexahedron",
                      formulation: str = "mixed", max_increment: float = 0.05,
                      configure: Callable[[SolidProblem], None] | None = None,
                      newton: NewtonOptions | None = None,
                      active=None,
                      on_row: Callable[[MaterialTestRow], None] | None = None
                      ) -> list[MaterialTestRow]:
    """Run the homogeneous test and return one row per load level. ``active``: a muscle law
    (DFMParams or HillParams) acting on the whole cube, quasi-static (the current stretch).
    ``on_row(row)`` is called as each level is reached (to write results as they come)."""
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: allowed {', '.join(MODES)}")
    levels = [float(v) for v in levels]
    if not levels:
        raise ValueError("levels: give at least one load level")
    if mode != "simple-shear" and min(levels) <= 0.0:
        raise ValueError(f"stretch levels must be > 0, got {min(levels)}")
    n = int(cells_per_edge)
    md = box_mesh(edge, edge, edge, n, n, n, cell_type=cell_type)
    fm = create_fe_mesh(md)
    rest = 0.0 if mode == "simple-shear" else 1.0
    s_of_t, dt = _path(levels, rest, max_increment)
    L = edge
    if mode == "simple-shear":
        def every(x):
            return np.ones(x.shape[1], dtype=bool)
        bcs = [
            Dirichlet(every, 0, field=lambda x, t: s_of_t(t) * x[1]),
            Dirichlet(every, 1, 0.0),
            Dirichlet(every, 2, 0.0),
        ]
    else:
        bcs = [
            Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
            Dirichlet("xmax", 0, lambda t: (s_of_t(t) - 1.0) * L),
        ]
        if mode == "equibiaxial":
            bcs.append(Dirichlet("ymax", 1, lambda t: (s_of_t(t) - 1.0) * L))
    from lambdamuscle.muscle.fe_muscle import Muscle

    problem = SolidProblem(
        fm, [MaterialRegion("all", material)],
        fibres=(1.0, 0.0, 0.0) if (material.has_fibres or active is not None) else None,
        formulation=formulation, dirichlet=bcs, newton=newton,
        muscles=[Muscle("active", "all", active)] if active is not None else (),
    )
    if configure is not None:
        configure(problem)
    rows: list[MaterialTestRow] = []

    def record(rec) -> None:
        if abs(rec.time - round(rec.time)) < 1e-9 and round(rec.time) >= 1:
            k = int(round(rec.time)) - 1
            rows.append(MaterialTestRow(levels[k], problem.average_first_piola(),
                                        problem.average_cauchy(),
                                        problem.average_deformation_gradient()))
            if on_row is not None:
                on_row(rows[-1])

    control = StepControl(t_end=float(len(levels)), dt=dt, dt_max=dt,
                          must_points=list(range(1, len(levels))))
    run_steps(problem, control, on_step=record)
    return rows
