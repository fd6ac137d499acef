"""Active muscles in the 3D solver: a law on the cell set of a material region, with its
per-quadrature-point state in quadrature-space functions.

The law's fibre traction s (Pa per reference area) enters the region's fibre-stress slot,
P += s d(lam_bar)/dF (see :mod:`lambdamuscle.fem.solid`); lam below is the deviatoric fibre
stretch lam_bar. Any law implementing :class:`~lambdamuscle.muscle.active.ActiveLaw` works
here: the DFM (:mod:`.fe_dfm`), the Hill-type law (:mod:`.fe_hill`) or a user's own. A
problem is given its muscles (``SolidProblem(..., muscles=[...])``) and realises them itself;
the stepping calls :meth:`FEMuscle.on_time` before each solve and :meth:`FEMuscle.on_commit`
after each converged step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle.muscle.active import MusclePoints
from lambdamuscle.muscle.protocol import ActiveLaw


class MuscleError(ValueError):
    """A muscle refers to a cell set that carries no material region, or is inconsistent."""


@dataclass
class Muscle:
    """A muscle: a law with its parameters and command on a region's cell set."""

    name: str
    cell_set: str
    law: ActiveLaw


class FEMuscle:
    """A :class:`Muscle` realised in a SolidProblem (created by the problem)."""

    def __init__(self, problem, muscle: Muscle, dynamic: bool = False):
        if not getattr(problem, "_realising_muscle", False):
            raise TypeError("FEMuscle is created by its problem: pass the muscle in, "
                            "SolidProblem(..., muscles=[Muscle(name, cell_set, law)])")
        if not isinstance(muscle.law, ActiveLaw):
            raise MuscleError(f"muscle {muscle.name!r}: law {type(muscle.law).__name__} does "
                              "not implement lambdamuscle.ActiveLaw (realise(points))")
        regions = [r.cell_set for r in problem.regions]
        if muscle.cell_set not in regions:
            raise MuscleError(
                f"muscle {muscle.name!r}: cell set {muscle.cell_set!r} carries no material "
                f"region; muscles act on a region's cell set (regions: {', '.join(regions)})")
        if problem.a0 is None:
            raise MuscleError(f"muscle {muscle.name!r}: missing fibre directions (give the "
                              "problem fibres)")
        self.problem = problem
        self.muscle = muscle
        self.law = muscle.law
        self.dynamic = bool(dynamic)
        self.region = regions.index(muscle.cell_set)
        self.cells = problem.region_cells[self.region]
        self.points = MusclePoints(problem, self.cells, muscle.name, self.dynamic)
        self.stress_law = self.law.realise(self.points)
        self.on_time(problem.time)

    @property
    def name(self) -> str:
        return self.muscle.name

    @property
    def command(self):
        """The UFL constant of the law's command (lambda* of the DFM, Hill's activation), or
        None (see :class:`~lambdamuscle.muscle.protocol.ActiveStress`)."""
        return self.stress_law.command_constant

    def fibre_stress(self, kin):
        """s(lam_bar) of the law, in UFL."""
        return self.stress_law.stress(kin.lam_bar)

    # ---------------------------------------------------------------- evaluation
    def current_stretch(self) -> np.ndarray:
        """lam_bar at the quadrature points of the muscle's cells, (n_cells, n_points)."""
        return self.points.current_stretch()

    def current_stress(self) -> np.ndarray:
        """s at the muscle's quadrature points, (n_cells, n_points) (after a solve)."""
        return self.points.current_stress(self.stress_law)

    # ---------------------------------------------------------------- time
    def on_time(self, t: float) -> None:
        dt = t - self.points.t_n
        self.points.dt.value = dt if dt > 0.0 else 1.0
        self.stress_law.on_time(t)

    def on_commit(self, t: float) -> None:
        self.stress_law.on_commit(t)
        pts = self.points
        pts.lam_n.x.array[pts.qdofs] = pts.current_stretch().reshape(-1)
        pts.t_n = t

    # ---------------------------------------------------------------- state
    def save(self):
        return {"lam_n": self.points.lam_n.x.array.copy(), "t_n": self.points.t_n,
                "law": self.stress_law.save()}

    def restore(self, state) -> None:
        self.points.lam_n.x.array[:] = state["lam_n"]
        self.points.t_n = float(state["t_n"])
        self.stress_law.restore(state["law"])
