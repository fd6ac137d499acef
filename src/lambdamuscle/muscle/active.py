"""The quadrature points an active muscle law lives on in the FE solver.

A law (:mod:`.protocol`) is a parameter dataclass implementing :class:`ActiveLaw`:
``realise(points)`` returns its :class:`ActiveStress`, the object that gives the fibre
traction s(lam) (Pa per reference area along the fibre, lam the deviatoric fibre stretch
lam_bar) as a UFL expression and keeps the law's own state across steps. The problem adds
s dlam_bar/dF to the region's stress.

:class:`MusclePoints` is what every law gets: the quadrature space of the muscle's cells,
the stretch lam_n at the last converged time t_n, the step dt = t - t_n, whether the run is
dynamic, and :meth:`MusclePoints.parameters`, which turns the law's numbers into UFL
constants (so that a number never compiles into a form as a fixed value).

The stretch is that of the muscle's fibres: the problem's fibre field, or the muscle's own
(``fibre_field``, a quadrature-space a0_m; lam_bar = J^(-1/3) |F a0_m|).
"""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import PETSc, basix, dolfinx
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.fem.parameters import Parameters, numeric_fields, symbolic_copy
from lambdamuscle.materials.kinematics import Kinematics
from lambdamuscle.muscle.protocol import ActiveLaw, ActiveStress

__all__ = ["ActiveLaw", "ActiveStress", "MusclePoints", "Parameters", "numeric_fields",
           "symbolic_copy"]


class MusclePoints:
    """The quadrature points of a muscle's cells and the state every law shares."""

    def __init__(self, problem, cells: np.ndarray, name: str, dynamic: bool,
                 fibre_field=None):
        self.problem = problem
        #: the muscle's own reference fibre field (None: the problem's)
        self.fibre_field = fibre_field
        self.mesh = problem.mesh
        self.cells = cells
        self.name = name
        self.dynamic = bool(dynamic)
        degree = problem.quadrature_degree
        qe = basix.ufl.quadrature_element(self.mesh.basix_cell(), value_shape=(),
                                          degree=degree)
        self.Q = dolfinx.fem.functionspace(self.mesh, qe)
        self.qdofs = self.Q.dofmap.list[cells].ravel()
        self.qpoints, _ = basix.make_quadrature(self.mesh.basix_cell(), degree)
        self.lam_n = self.function("lam_n", 1.0)  # stretch at t_n
        self.dt = self.constant(1.0)               # t - t_n (1 at t = t_n)
        self.t_n = 0.0
        self._lam_expr = compile_expression(self.kinematics().lam_bar, self.qpoints)
        self._stress_expr = None

    def kinematics(self, kin: Kinematics | None = None) -> Kinematics:
        """The kinematics of the muscle's fibres for the problem's kinematics ``kin`` (by
        default the problem's own): ``kin`` itself, or the same F with the muscle's fibre
        field."""
        if kin is None:
            kin = self.problem.kinematics()
        if self.fibre_field is None:
            return kin
        return Kinematics(kin.F, self.fibre_field)

    def function(self, name: str, value: float = 0.0) -> dolfinx.fem.Function:
        """A quadrature-space function (one value per point), named after the muscle."""
        f = dolfinx.fem.Function(self.Q, name=f"{self.name}_{name}")
        f.x.array[:] = value
        return f

    def constant(self, value: float = 0.0) -> dolfinx.fem.Constant:
        return dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(value))

    def parameters(self, law) -> Parameters:
        """The law's numeric fields as constants (see :class:`Parameters`)."""
        return Parameters(self.mesh, numeric_fields(law))

    def compile(self, expr):
        """A UFL expression compiled for evaluation at the points."""
        return compile_expression(expr, self.qpoints)

    def evaluate(self, compiled) -> np.ndarray:
        """A compiled expression at the muscle's points, (n_cells, n_points)."""
        n_points = len(self.qpoints)
        if len(self.cells) == 0:  # a rank that holds none of the muscle's cells
            return np.zeros((0, n_points))
        return np.asarray(compiled.eval(self.mesh, self.cells)).reshape(len(self.cells),
                                                                       n_points)

    def current_stretch(self) -> np.ndarray:
        """lam_bar at the points, (n_cells, n_points)."""
        return self.evaluate(self._lam_expr)

    def current_stress(self, law: ActiveStress) -> np.ndarray:
        """The law's s(lam_bar) at the points, (n_cells, n_points); its expression is compiled
        once, on the first call (a law that needs it in the time loop calls it at set-up)."""
        if self._stress_expr is None:
            self._stress_expr = self.compile(law.stress(self.kinematics().lam_bar))
        return self.evaluate(self._stress_expr)
