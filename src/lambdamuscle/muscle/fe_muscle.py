"""Active muscles in the 3D solver: a law on a cell set, with its per-quadrature-point state
in quadrature-space functions.

The law's fibre traction s (Pa per reference area) adds P += s d(lam_bar)/dF in the
muscle's cells (see :mod:`lambdamuscle.fem.solid`); lam below is the deviatoric fibre
stretch lam_bar. Two cases:

- the muscle is on the cell set of a material region and uses the problem's fibres
  (``fibres=None``): s enters that region's fibre-stress slot;
- otherwise (any cell set or union ``"A+B"`` of them, inside one region or spanning
  several, and/or ``fibres`` of its own: a 3-vector, a function of the points (n, 3) ->
  (n, 3), e.g. :class:`~lambdamuscle.mesh.polyline_cells.PolylineFibres`, sampled at the
  quadrature points): on every region that shares cells with the muscle the stress is
  chi_m s(lam_bar_m) dlam_bar_m/dF, chi_m the muscle's cell indicator (1 in its cells, 0
  elsewhere) and lam_bar_m = J^(-1/3) |F a0_m| the stretch of its fibres a0_m
  (:class:`~lambdamuscle.fem.fibre_field.FibreFieldTerm`). Muscles that share a cell all
  act there: P = P_tissue + sum_m chi_m s_m dlam_bar_m/dF.
 Any law implementing :class:`~lambdamuscle.muscle.active.ActiveLaw` works
here: the DFM (:mod:`.fe_dfm`), the Hill-type law (:mod:`.fe_hill`) or a user's own. A
problem is given its muscles (``SolidProblem(..., muscles=[...])``) and realises them itself;
the stepping calls :meth:`FEMuscle.on_time` before each solve and :meth:`FEMuscle.on_commit`
after each converged step.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, dolfinx
from lambdamuscle.muscle.active import MusclePoints
from lambdamuscle.muscle.protocol import ActiveLaw


class MuscleError(ValueError):
    """A muscle refers to a cell set that carries no material region, or is inconsistent."""


@dataclass
class Muscle:
    """A muscle: a law with its parameters and command on a cell set (or a union
    ``"A+B"``), with the problem's fibres (``fibres=None``) or its own: a 3-vector or a
    function of the points (n, 3) -> (n, 3) (e.g. ``lm.PolylineFibres(polylines)``)."""

    name: str
    cell_set: str
    law: ActiveLaw
    fibres: object = None


def _union_cells(fm, name: str, muscle: str) -> np.ndarray:
    if name in fm.cell_sets:
        return np.asarray(fm.cell_sets[name], dtype=np.int32)
    parts = [p.strip() for p in str(name).split("+")]
    cells = []
    for part in parts:
        if part not in fm.cell_sets and f"oop_{part}" in fm.cell_sets:
            part = f"oop_{part}"  # a Badin ring by its own name: "7M" is "oop_7M"
        if part not in fm.cell_sets:
            close = difflib.get_close_matches(part, list(fm.cell_sets), n=3, cutoff=0.5)
            hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
            raise MuscleError(f"muscle {muscle!r}: unknown cell set {part!r}{hint}; known: "
                              f"{', '.join(sorted(fm.cell_sets))}")
        cells.append(np.asarray(fm.cell_sets[part], dtype=np.int32))
    return np.unique(np.concatenate(cells)).astype(np.int32)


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
        if muscle.fibres is None and problem.a0 is None:
            raise MuscleError(f"muscle {muscle.name!r}: missing fibre directions (give the "
                              "problem fibres, or the muscle its own: Muscle(..., fibres=))")
        self.problem = problem
        self.muscle = muscle
        self.law = muscle.law
        self.dynamic = bool(dynamic)
        fm = problem.fm
        fibre_field = None
        if muscle.fibres is None and muscle.cell_set in regions:
            #: the region whose fibre-stress slot takes the stress (None: see regions)
            self.region = regions.index(muscle.cell_set)
            self.cells = problem.region_cells[self.region]
            #: the regions the muscle's stress is added to, with its own kinematics
            self.regions: list[int] = []
            self.indicator = None
        else:
            from lambdamuscle.fem.fibre_field import muscle_fibre_field

            self.region = None
            self.cells = _union_cells(fm, muscle.cell_set, muscle.name)
            total = fm.comm.allreduce(int(np.sum(self.cells < fm.mesh.topology.index_map(
                3).size_local)), op=MPI.SUM)
            if total == 0:
                raise MuscleError(f"muscle {muscle.name!r}: cell set {muscle.cell_set!r} is "
                                  "empty")
            shared = [fm.comm.allreduce(int(np.isin(self.cells, c).sum()), op=MPI.SUM)
                      for c in problem.region_cells]
            self.regions = [t for t, n in enumerate(shared) if n > 0]
            V0 = dolfinx.fem.functionspace(fm.mesh, ("DG", 0))
            self.indicator = dolfinx.fem.Function(V0, name=f"{muscle.name}_cells")
            self.indicator.x.array[V0.dofmap.list[self.cells, 0]] = 1.0
            if muscle.fibres is not None:
                fibre_field = muscle_fibre_field(fm, muscle.fibres, problem.quadrature_degree,
                                                 muscle.name)
        self.points = MusclePoints(problem, self.cells, muscle.name, self.dynamic,
                                   fibre_field=fibre_field)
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

    @property
    def fibre_field(self):
        """The muscle's own reference fibre field (quadrature space), or None."""
        return self.points.fibre_field

    def fibre_stress(self, kin):
        """s(lam_bar) of the law, in UFL (the muscle's fibres)."""
        return self.stress_law.stress(self.points.kinematics(kin).lam_bar)

    def stress_term(self, kin):
        """chi_m s(lam_bar_m) dlam_bar_m/dF as a term with the muscle's kinematics."""
        from lambdamuscle.fem.fibre_field import FibreFieldTerm

        km = self.points.kinematics(kin)
        return FibreFieldTerm(self.indicator * self.stress_law.stress(km.lam_bar),
                              km.lam_bar, kin=km)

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
