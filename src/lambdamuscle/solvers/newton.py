"""Newton-Raphson with backtracking line search on DOLFINx/PETSc forms.

Solves R(w) = 0 with the exact tangent K = dR/dw (UFL). At iteration k

    K(w_k) dw = R(w_k)        (Dirichlet rows: dw = w_k - g)
    w_{k+1} = w_k - alpha dw,  alpha = 1, 1/2, 1/4, ...
    until ||R(w_{k+1})|| < (1 - 1e-4 alpha) ||R(w_k)||

Convergence: ||R_free(w_k)|| <= max(rtol * R_ref, atol) with R_free the residual off the
Dirichlet rows and R_ref the largest such norm met in the step (at k = 0, after lifting the
boundary values, it is the out-of-balance force of the load increment; where the tangent is
soft in the loaded mode, the residual after the first update is larger), once the Dirichlet
values hold. Divergence: a residual ``divergence_factor`` times above that after the first
update. A NaN residual (an inverted element: ln J of J <= 0) is backtracked; a solve that
fails raises nothing but returns ``converged = False`` with the reason, for the stepper to cut.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx

DEFAULT_PETSC_OPTIONS = {
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}


@dataclass
class NewtonOptions:
    rtol: float = 1e-9
    atol: float = 1e-12
    #: an update smaller than stol * |w| ends the iteration (round-off floor reached)
    stol: float = 1e-14
    max_iterations: int = 20
    line_search: bool = True
    min_alpha: float = 1.0 / 64.0
    #: a residual growing above this factor times the reference is a divergence
    divergence_factor: float = 1e6
    petsc_options: dict = field(default_factory=lambda: dict(DEFAULT_PETSC_OPTIONS))
    report: Callable[[str], None] | None = None


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual_norms: list[float]
    alphas: list[float]
    reason: str
    timings: dict[str, float]


class NewtonSolver:
    """Newton solver for a residual form and its tangent on one Function ``w``."""

    _counter = 0

    def __init__(self, residual, jacobian, w: dolfinx.fem.Function,
                 bcs: Sequence[dolfinx.fem.DirichletBC], options: NewtonOptions | None = None,
                 add_to_residual: Callable[[np.ndarray], None] | None = None):
        self.options = options or NewtonOptions()
        self.w = w
        self.bcs = list(bcs)
        self.residual = residual
        self.jacobian = jacobian
        self.add_to_residual = add_to_residual
        self.comm = w.function_space.mesh.comm
        self.A = dolfinx.fem.petsc.create_matrix(jacobian)
        self.b = dolfinx.fem.petsc.create_vector(w.function_space)
        self.dw = dolfinx.fem.petsc.create_vector(w.function_space)
        self.ksp = PETSc.KSP().create(self.comm)
        NewtonSolver._counter += 1
        prefix = f"lm_newton_{NewtonSolver._counter}_"
        self.ksp.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        for key, value in self.options.petsc_options.items():
            opts[prefix + key] = value
        self.ksp.setFromOptions()
        self.ksp.setOperators(self.A)
        self.timings = {"residual": 0.0, "tangent": 0.0, "factor": 0.0, "solve": 0.0}
        self._update_bc_mask()

    def _update_bc_mask(self) -> None:
        V = self.w.function_space
        n_owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        mask = np.zeros(n_owned, dtype=bool)
        for bc in self.bcs:
            dofs, first_ghost = bc.dof_indices()
            mask[dofs[:first_ghost]] = True
        self.bc_mask = mask

    def _norms(self, b) -> tuple[float, float]:
        arr = b.array_r
        xb = self.w.x.array[: len(self.bc_mask)][self.bc_mask]
        sums = np.array([
            np.dot(arr[~self.bc_mask], arr[~self.bc_mask]),
            np.dot(arr[self.bc_mask], arr[self.bc_mask]),
            np.dot(xb, xb),
        ])
        sums = self.comm.allreduce(sums, op=MPI.SUM)
        self._x_bc_norm = math.sqrt(sums[2])
        return math.sqrt(sums[0]), math.sqrt(sums[1])

    def _dirichlet_ok(self, fixed: float) -> bool:
        """The Dirichlet rows hold to round-off."""
        return fixed <= 1e-12 * self._x_bc_norm + 1e-300

    def assemble_residual(self) -> tuple[float, float]:
        """R(w) into self.b with Dirichlet rows w - g; returns (free norm, Dirichlet norm)."""
        t0 = time.perf_counter()
        x = self.w.x.petsc_vec
        b = self.b
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.residual)
        if self.add_to_residual is not None:
            self.add_to_residual(b.array_w)
        dolfinx.fem.petsc.apply_lifting(b, [self.jacobian], bcs=[self.bcs], x0=[x], alpha=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, self.bcs, x0=x, alpha=-1.0)
        self.timings["residual"] += time.perf_counter() - t0
        return self._norms(b)

    def assemble_tangent(self) -> None:
        t0 = time.perf_counter()
        self.A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.A, self.jacobian, bcs=self.bcs, diag=1.0)
        self.A.assemble()
        self.timings["tangent"] += time.perf_counter() - t0

    def _log(self, msg: str) -> None:
        if self.options.report is not None and self.comm.rank == 0:
            self.options.report(msg)

    def solve(self) -> NewtonResult:
        o = self.options
        for key in self.timings:
            self.timings[key] = 0.0
        x = self.w.x.petsc_vec
        norms: list[float] = []
        alphas: list[float] = []
        free, fixed = self.assemble_residual()
        if not (math.isfinite(free) and math.isfinite(fixed)):
            return NewtonResult(False, 0, [free], [], "residual is NaN at the start of the step "
                                "(inverted elements in the initial state?)", dict(self.timings))
        ref = free
        norms.append(free)
        self._log(f"  newton 0: |R| = {free:.3e}  |R_dirichlet| = {fixed:.3e}")
        for it in range(1, o.max_iterations + 1):
            if self._dirichlet_ok(fixed) and free <= max(o.rtol * ref, o.atol):
                return NewtonResult(True, it - 1, norms, alphas, "converged", dict(self.timings))
            self.assemble_tangent()
            t0 = time.perf_counter()
            self.ksp.setUp()
            self.ksp.getPC().setUp()  # the factorisation of a direct solver
            t1 = time.perf_counter()
            self.timings["factor"] += t1 - t0
            t0 = t1
            self.ksp.solve(self.b, self.dw)
            self.dw.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            self.timings["solve"] += time.perf_counter() - t0
            reason = self.ksp.getConvergedReason()
            if reason < 0:
                return NewtonResult(False, it, norms, alphas,
                                    f"linear solver failed (PETSc reason {reason})",
                                    dict(self.timings))
            merit0 = math.hypot(free, fixed)
            alpha = 1.0
            x.axpy(-alpha, self.dw)
            x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            free, fixed = self.assemble_residual()
            merit = math.hypot(free, fixed)
            # backtrack on NaN (inverted elements) or on an increasing residual
            while o.line_search and alpha > o.min_alpha and (
                not math.isfinite(merit) or (it > 1 and merit > (1.0 - 1e-4 * alpha) * merit0)
            ):
                x.axpy(0.5 * alpha, self.dw)  # step back to w_k - alpha/2 dw
                alpha *= 0.5
                x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                free, fixed = self.assemble_residual()
                merit = math.hypot(free, fixed)
            alphas.append(alpha)
            norms.append(free)
            step_norm = alpha * self.dw.norm()
            at_roundoff = step_norm <= o.stol * x.norm() and self._dirichlet_ok(fixed)
            self._log(f"  newton {it}: |R| = {free:.3e}  |R_dirichlet| = {fixed:.3e}"
                      f"  alpha = {alpha:g}")
            if not math.isfinite(merit):
                return NewtonResult(False, it, norms, alphas,
                                    "residual is NaN even after line search (elements invert)",
                                    dict(self.timings))
            if it > 1 and free > o.divergence_factor * max(norms[1], o.atol):
                return NewtonResult(False, it, norms, alphas,
                                    f"residual diverged (|R| = {free:.3e} > {o.divergence_factor:g}"
                                    f" x {norms[1]:.3e} after the first update)",
                                    dict(self.timings))
            ref = max(ref, free)
            if at_roundoff and math.isfinite(free):
                return NewtonResult(True, it, norms, alphas,
                                    "converged (update at round-off level)", dict(self.timings))
        if self._dirichlet_ok(fixed) and free <= max(o.rtol * ref, o.atol):
            return NewtonResult(True, o.max_iterations, norms, alphas, "converged",
                                dict(self.timings))
        return NewtonResult(False, o.max_iterations, norms, alphas,
                            f"no convergence in {o.max_iterations} iterations "
                            f"(|R| = {free:.3e}, target {max(o.rtol * ref, o.atol):.3e})",
                            dict(self.timings))

    def destroy(self) -> None:
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()
        self.dw.destroy()
