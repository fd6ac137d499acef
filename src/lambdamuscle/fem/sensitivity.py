"""Sensitivities of a quasi-static equilibrium to parameters held in UFL constants (the
muscle commands lambda*, a), from the FE tangent at the equilibrium.

At equilibrium R(w(theta), theta) = 0 (Dirichlet values fixed), so

    K dw/dtheta = -dR/dtheta          K = dR/dw (the exact tangent, Dirichlet rows = I)

one solve with the factorised K per parameter (``state_derivative``); for a functional
J(w, theta) the adjoint y = K^-T dJ/dw gives dJ/dtheta = dJ/dtheta|_w - y^T dR/dtheta, one
solve per functional (``adjoint``). dR/dtheta is the derivative of the residual form with
respect to the constant (the constant is replaced by a UFL variable and the integrands are
differentiated, so every term that holds it is included).

Compliance of a load pattern e (a force distribution, zero on Dirichlet dofs):

    C = e^T K^-1 e                     (displacement e^T dw under the load e dF)
    dC/dtheta = -y^T (dK/dtheta) z,    z = K^-1 e, y = K^-T e,
    dK/dtheta = dK/dtheta|_w + dK/dw[dw/dtheta]

the last from the UFL tangent form in the direction dw/dtheta (``compliance_derivative``).
With e the mean over a node set's dofs of one component, 1/C is the stiffness dF/dx of
that point set (a joint's stiffness: Feldman's pair, with F spread evenly on the junction).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx, ufl
from lambdamuscle.fem.jit import compile_form

__all__ = ["EquilibriumSensitivity", "constant_derivative", "ufl_forms"]


def ufl_forms(problem):
    """(R, K): the problem's residual and tangent as UFL forms (kept by the problem when it
    is built; they share its constants)."""
    problem.build()
    return problem.residual_ufl, problem.jacobian_ufl


def constant_derivative(form: ufl.Form, constant) -> ufl.Form:
    """d form / d constant: the constant becomes a UFL variable in each integrand, which is
    differentiated (UFL's ``derivative`` takes coefficients, not constants)."""
    var = ufl.variable(constant)
    out = []
    for itg in form.integrals():
        e = ufl.replace(itg.integrand(), {constant: var})
        out.append(itg.reconstruct(integrand=ufl.diff(e, var)))
    return ufl.Form(out)


class EquilibriumSensitivity:
    """The factorised tangent of a :class:`~lambdamuscle.fem.solid.SolidProblem` at its
    current state and the derivatives it gives for the ``constants`` (UFL Constants of the
    forms). Call :meth:`update` after each new equilibrium."""

    _counter = 0

    def __init__(self, problem, constants: Sequence, petsc_options: dict | None = None):
        problem.build()
        self.problem = problem
        self.constants = list(constants)
        self.W = problem.W
        self.comm = problem.mesh.comm
        R, self._K_ufl = ufl_forms(problem)
        self._dR_forms = [compile_form(constant_derivative(R, c)) for c in self.constants]
        self.A = dolfinx.fem.petsc.create_matrix(problem.jacobian_form)
        EquilibriumSensitivity._counter += 1
        prefix = f"lm_sensitivity_{EquilibriumSensitivity._counter}_"
        opts = PETSc.Options()
        for k, v in (petsc_options or {"ksp_type": "preonly", "pc_type": "lu",
                                       "pc_factor_mat_solver_type": "mumps"}).items():
            opts[prefix + k] = v
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setFromOptions()
        self.ksp.setOperators(self.A)
        im = self.W.dofmap.index_map
        self.n_owned = im.size_local * self.W.dofmap.index_map_bs
        fixed = [bc.dof_indices()[0][: bc.dof_indices()[1]] for bc in problem.bcs]
        fixed = np.unique(np.concatenate(fixed)) if fixed else np.zeros(0, np.int32)
        self.fixed_owned = fixed[fixed < self.n_owned]
        self.factorisations = 0
        self.solves = 0
        self._fresh = False
        self._compliance_forms: dict = {}
        self._action_form = None

    # ---------------------------------------------------------------- vectors
    def new_vector(self) -> PETSc.Vec:
        v = dolfinx.fem.petsc.create_vector(self.W)
        v.set(0.0)
        return v

    def _assemble(self, form) -> PETSc.Vec:
        b = self.new_vector()
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b

    def _to_function(self, vec: PETSc.Vec, f: dolfinx.fem.Function | None = None):
        if f is None:
            f = dolfinx.fem.Function(self.W)
        f.x.array[: self.n_owned] = vec.array_r[: self.n_owned]
        f.x.scatter_forward()
        return f

    def dot(self, a: PETSc.Vec, b: PETSc.Vec) -> float:
        return float(a.dot(b))

    # ---------------------------------------------------------------- tangent
    def update(self) -> None:
        """Assemble and factorise K at the current state (Dirichlet rows and columns = I)."""
        self.A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.A, self.problem.jacobian_form,
                                          bcs=self.problem.bcs)
        self.A.assemble()
        self.ksp.setOperators(self.A)
        self.ksp.setUp()
        self.factorisations += 1
        self._fresh = True

    def _need(self) -> None:
        if not self._fresh:
            self.update()

    def invalidate(self) -> None:
        """The state changed: the next derivative refactorises."""
        self._fresh = False

    def solve(self, b: PETSc.Vec, transpose: bool = False) -> PETSc.Vec:
        """K^-1 b (K^-T b) with the Dirichlet rows of b taken as zero."""
        self._need()
        rhs = b.copy()
        rhs.array_w[self.fixed_owned] = 0.0
        x = self.new_vector()
        (self.ksp.solveTranspose if transpose else self.ksp.solve)(rhs, x)
        reason = self.ksp.getConvergedReason()
        rhs.destroy()
        if reason < 0 or not np.all(np.isfinite(x.array_r)):
            raise FloatingPointError(f"sensitivity: the linear solve with the tangent failed "
                                     f"(KSP reason {reason})")
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.solves += 1
        return x

    # ---------------------------------------------------------------- derivatives
    def residual_derivative(self, k: int) -> PETSc.Vec:
        """dR/dtheta_k at the current state (unmodified, Dirichlet rows included)."""
        return self._assemble(self._dR_forms[k])

    def state_derivative(self, k: int) -> PETSc.Vec:
        """dw/dtheta_k = -K^-1 dR/dtheta_k (zero on the Dirichlet dofs)."""
        b = self.residual_derivative(k)
        x = self.solve(b)
        x.scale(-1.0)
        b.destroy()
        return x

    def state_derivatives(self) -> list[PETSc.Vec]:
        return [self.state_derivative(k) for k in range(len(self.constants))]

    def adjoint(self, g: PETSc.Vec) -> np.ndarray:
        """d(g^T w)/dtheta_k for all k by one adjoint solve: -y^T dR/dtheta_k, y = K^-T g
        (g zero on the Dirichlet dofs: a functional of the free displacements)."""
        y = self.solve(g, transpose=True)
        out = np.empty(len(self.constants))
        for k in range(len(self.constants)):
            b = self.residual_derivative(k)
            out[k] = -self.dot(y, b)
            b.destroy()
        y.destroy()
        return out

    def tangent_action(self, dw: PETSc.Vec) -> PETSc.Vec:
        """K dw with the unmodified tangent (Dirichlet rows included: reaction changes)."""
        if self._action_form is None:
            self._dw_fun = dolfinx.fem.Function(self.W)
            self._action_form = compile_form(ufl.action(self._K_ufl, self._dw_fun))
        self._to_function(dw, self._dw_fun)
        return self._assemble(self._action_form)

    def compliance(self, e: PETSc.Vec) -> tuple[float, PETSc.Vec, PETSc.Vec]:
        """(C = e^T K^-1 e, z = K^-1 e, y = K^-T e)."""
        z = self.solve(e)
        y = self.solve(e, transpose=True)
        return self.dot(e, z), z, y

    def compliance_derivative(self, z: PETSc.Vec, y: PETSc.Vec,
                              dws: Sequence[PETSc.Vec]) -> np.ndarray:
        """dC/dtheta_k = -(y^T dK/dtheta|_w z + y^T dK/dw[dw_k] z) for C = e^T K^-1 e (z, y
        from :meth:`compliance`, dw_k from :meth:`state_derivative`)."""
        if not self._compliance_forms:
            zf, yf, dwf = (dolfinx.fem.Function(self.W) for _ in range(3))
            G = ufl.action(ufl.action(self._K_ufl, zf), yf)
            forms = [compile_form(constant_derivative(G, c) + ufl.derivative(G, self.problem.w,
                                                                              dwf))
                     for c in self.constants]
            self._compliance_forms = {"z": zf, "y": yf, "dw": dwf, "forms": forms}
        cf = self._compliance_forms
        self._to_function(z, cf["z"])
        self._to_function(y, cf["y"])
        out = np.empty(len(self.constants))
        for k, dw in enumerate(dws):
            self._to_function(dw, cf["dw"])
            val = dolfinx.fem.assemble_scalar(cf["forms"][k])
            out[k] = -self.comm.allreduce(val, op=MPI.SUM)
        return out

    def destroy(self) -> None:
        self.ksp.destroy()
        self.A.destroy()
