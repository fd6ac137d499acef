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

Tangent policy (``NewtonOptions.tangent``):

- ``"full"``: K(w_k) is assembled and factorised at every iteration (quadratic convergence);
- ``"lagged"``: the last factorised tangent K(w_j), j <= k, is kept across iterations and
  steps (modified Newton, linear convergence) as long as each update reduces the residual
  merit m = |R| to at most ``lag_ratio`` m_k; an update that does worse makes the next
  iteration refresh K, an update with a stale K that does not reduce m at all (or gives NaN)
  is taken back and redone with a fresh K, and a failed solve or ``invalidate_tangent()``
  (a new time step size, a restored state) refreshes it too. Where the tangent changes little
  from step to step (implicit dynamics with small dt, where M / (beta dt^2) and the constant
  Rayleigh term dominate), most iterations cost one residual and one back-substitution.
- ``"broyden"``: as ``"lagged"``, with Broyden's ("good") secant updates of the kept
  factorisation K0 within a solve (Kelley 1995, "Iterative methods for linear and nonlinear
  equations", SIAM, sec. 8.4: the inverse update H_{j+1} = (I + s_{j+1} s_j^T / |s_j|^2) H_j
  for full steps s_j). With d = K0^-1 R(w_n) and the steps s_0..s_{n-1} of the solve so far:

      d <- d + s_{j+1} <s_j, d> / <s_j, s_j>,   j = 0 .. n-2
      s_n = d / (1 - <s_{n-1}, d> / <s_{n-1}, s_{n-1}>)

  in the scaled inner product <a, b> = sum_i D_i a_i b_i, D_i = 1 / mean(s_0^2) over the dofs
  of i's field (u, p, J of a mixed space carry different units; with the plain dot product
  the pressure dofs, in Pa, would decide every update),

  superlinear where K0 is close to K(w). The memory restarts at every solve, after a line
  search step (alpha < 1), when the denominator falls below 0.1 in magnitude, after
  ``max_secant_updates`` steps, and with a fresh K0.

Convergence tests (``NewtonOptions.convergence``):

- ``"residual"`` (the default): the residual test above;
- ``"increment"``: the displacement-increment and energy tests (FEBio's, with its default
  tolerances ``dtol`` = 1e-3, ``etol`` = 1e-2), in place of the residual test: after the
  update du_k (x alpha) of iteration k,

      ||du_k|| <= dtol ||u_k - u_n||          (2-norms over the displacement dofs; u_n the
                                               converged state the step started from)
      |du_k . R(w_k)| <= etol |du_1 . R(w_0)| (the work of the update against the
                                               out-of-balance force, J)

  both, once the Dirichlet values hold (``atol`` still accepts a residual that is
  already zero). No residual at the unpredicted start is needed for a reference.
  Absolute floors ``dtol_abs`` (m) and ``etol_abs`` (J), 0 by default: ||du_k|| <=
  max(dtol ||u_k - u_n||, dtol_abs) and |du_k . R(w_k)| <= max(etol |du_1 . R(w_0)|,
  etol_abs). Where nothing moves (a held posture) both references shrink with the step's
  own first update, and the relative tests then ask for updates far below any length that
  matters (the closure gesture's hold: a first work of ~1e-9 J, a residual cycling at
  ~4e-3 N under updates of tens of nm). A documented rule for the floors: dtol_abs = a
  displacement delta well below the tolerance that matters (no node's update exceeds
  delta when ||du|| <= delta), and etol_abs = k delta^2 A, the work of the stiffest
  penalty k (Pa/m) on the area A (m^2) it acts on over that delta.

Linearised step (``NewtonOptions.linearised_step``, opt-in; as ArtiSynth steps the face): a
step is accepted after its first update when |R(w_1)| <= ``linearised_rtol`` |R(w_0)| (w_0
the predicted start: the residual the update was solved for, so no extra assembly), the
error estimate of taking the linear(ised) solution; otherwise Newton goes on to the
convergence test. ``NewtonResult.linearised`` says which steps were taken so. With
``linearised_accept = "any"`` the same test, |R(w_k)| <= ``linearised_rtol`` |R(w_0)|, also
accepts the step after a later update k (a step whose first update missed it by a little is
accepted after its second, instead of going on until the convergence test holds: every
accepted step then meets the one error bound); ``"first"`` (the default) applies it to the
first update only. ``linearised_refresh`` (with a kept tangent, ``"lagged"`` or
``"broyden"``): a first update made with a kept factorisation that fails the test refreshes
the tangent for the second, so that a rejected step goes on with Newton's own update (with
``"any"``, typically accepted after it: a fresh tangent's second update leaves a residual far
below the bound) instead of more updates with the factorisation that just failed. With the
linearised step or the increment tests, no residual is assembled at the unpredicted start
(one residual a step saved); a residual test falling back then is relative to |R(w_0)|.

Lifting: the Dirichlet values g enter the free rows as -K_fD (g - w_D) (``apply_lifting``,
which runs the tangent kernel on every cell with a Dirichlet dof). Once w_D = g to round-off
(max |w_D - g| <= 16 eps max |w_D|: after any full update of the Dirichlet rows) that term is
zero and is skipped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx
from lambdamuscle.fem.matrix_assembly import CSRMatrixAssembler
from lambdamuscle.solvers.collective import any_rank, min_over_ranks
from lambdamuscle.solvers.krylov import (
    LINEAR_SOLVERS,
    choose_iterative,
    iterative_possible,
    iterative_solve,
)
from lambdamuscle.solvers.linear import (
    FACTORISATIONS,
    LINEAR_SYSTEMS,
    SYMMETRIC_MODES,
    FullSolve,
    ReducedSolve,
    cellwise_pairs,
    diagnose_failure,
    ksp_reason_name,
    null_pivots,
)
from lambdamuscle.solvers.pardiso import DIRECT_SOLVERS
from lambdamuscle.solvers.petsc_options import clear_prefix_on_release

#: the reason _linear_solve returns when PETSc raised an error in the solve, or the update
#: it gave is not finite
SOLVE_RAISED = -1000

TANGENT_POLICIES = ("full", "lagged", "broyden")
CONVERGENCE_TESTS = ("residual", "increment")
LINEARISED_ACCEPT = ("first", "any")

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
    #: "full" (a fresh tangent every iteration) or "lagged" (keep it while it converges)
    tangent: str = "full"
    #: with "lagged": an update must reduce |R| to this fraction, else K is refreshed
    lag_ratio: float = 0.5
    #: with "broyden": secant steps kept before the memory restarts
    max_secant_updates: int = 20
    #: "condensed": the linear solves drop the Dirichlet dofs and condense out the cell-wise
    #: p, J of a Q1/P0/P0 space (solvers/linear.py; the same updates to round-off); "free":
    #: only drop the Dirichlet dofs; "full": factorise the whole tangent
    linear_system: str = "condensed"
    #: "auto": a MUMPS LU becomes LDL^T where the matrix factorised is symmetric (checked at
    #: each factorisation; solvers/linear.py); "off": the PETSc options as given
    symmetric: str = "auto"
    #: with symmetric = "auto", a symmetric matrix's factorisation: "auto" (Cholesky, SYM = 1,
    #: falling back to LDL^T with pivoting where it meets a non-positive pivot), "ldlt",
    #: "cholesky" or "lu" (solvers/linear.py FactorChoice)
    factorisation: str = "auto"
    #: "residual" (|R| <= max(rtol R_ref, atol)) or "increment" (the displacement-increment
    #: and energy tests, dtol and etol; module docstring)
    convergence: str = "residual"
    #: with "increment": ||du_k|| <= dtol ||u_k - u_n|| over the displacement dofs
    dtol: float = 1e-3
    #: with "increment": |du_k . R(w_k)| <= etol |du_1 . R(w_0)|
    etol: float = 1e-2
    #: with "increment": absolute floors of the two tests (m, 2-norm of the update over the
    #: displacement dofs; J): ||du_k|| <= max(dtol ||u_k - u_n||, dtol_abs) and
    #: |du_k . R(w_k)| <= max(etol |du_1 . R(w_0)|, etol_abs); 0: none (module docstring)
    dtol_abs: float = 0.0
    etol_abs: float = 0.0
    #: accept a step after one update when |R(w_1)| <= linearised_rtol |R(w_0)|
    linearised_step: bool = False
    linearised_rtol: float = 1e-2
    #: "first": the linearised-step test after the first update only; "any": after any update
    linearised_accept: str = "first"
    #: with a kept tangent: a first update that fails the linearised test refreshes it
    linearised_refresh: bool = False
    #: "direct" (the KSP of petsc_options, MUMPS LU by default), "iterative" (CG + GAMG on
    #: the condensed displacement system, solvers/krylov.py) or "auto" (iterative from
    #: krylov.AUTO_MIN_UNKNOWNS unknowns on, where the space allows it)
    linear_solver: str = "direct"
    #: the direct solves' factorisation: "mumps" (PETSc's KSP) or "pardiso" (MKL PARDISO,
    #: one rank only: MUMPS on several, with the reason said; solvers/pardiso.py)
    direct_solver: str = "mumps"

    def __post_init__(self) -> None:
        for name, allowed in (("tangent", TANGENT_POLICIES), ("symmetric", SYMMETRIC_MODES),
                              ("factorisation", FACTORISATIONS),
                              ("convergence", CONVERGENCE_TESTS),
                              ("linearised_accept", LINEARISED_ACCEPT),
                              ("linear_system", LINEAR_SYSTEMS),
                              ("linear_solver", LINEAR_SOLVERS),
                              ("direct_solver", DIRECT_SOLVERS)):
            v = getattr(self, name)
            if v not in allowed:
                raise ValueError(f"NewtonOptions.{name} = {v!r}: allowed {', '.join(allowed)}")
        if not 0.0 < self.lag_ratio < 1.0:
            raise ValueError(f"NewtonOptions.lag_ratio = {self.lag_ratio} must lie in (0, 1)")
        for name in ("dtol", "etol", "linearised_rtol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"NewtonOptions.{name} = {v} must be finite and > 0")
        for name in ("rtol", "atol", "stol", "dtol_abs", "etol_abs"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"NewtonOptions.{name} = {v} must be finite and >= 0")
        if int(self.max_secant_updates) < 1:
            raise ValueError(f"NewtonOptions.max_secant_updates = {self.max_secant_updates} "
                             "must be >= 1")
        if int(self.max_iterations) < 1:
            raise ValueError(f"NewtonOptions.max_iterations = {self.max_iterations} must be "
                             ">= 1")


class _Prediction(NamedTuple):
    """A starting guess applied to w: the values it replaced, and |R| before it."""

    dofs: np.ndarray
    old_values: np.ndarray
    reference: float


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual_norms: list[float]
    alphas: list[float]
    reason: str
    timings: dict[str, float]
    #: tangents assembled and factorised in this solve (= iterations with "full")
    factorisations: int = 0
    #: per iteration: max |du| of the update over the displacement dofs (m) and the energy
    #: norm |alpha dw . R(w_k)| (J: force times displacement, pressure times volume)
    update_norms: list[float] = field(default_factory=list)
    energy_norms: list[float] = field(default_factory=list)
    #: the step was accepted after one update by the linearised-step test
    linearised: bool = False
    #: earlier solves (steps, attempts) the factorisation used last had served before this
    #: one: 0 when this solve factorised its own tangent
    tangent_age: int = 0
    #: factorisations of this solve where Cholesky met a non-positive pivot and LDL^T with
    #: pivoting was used instead (factorisation = "auto")
    spd_fallbacks: int = 0


class NewtonSolver:
    """Newton solver for a residual form and its tangent on one Function ``w``."""

    _counter = 0

    def __init__(self, residual, jacobian, w: dolfinx.fem.Function,
                 bcs: Sequence[dolfinx.fem.DirichletBC], options: NewtonOptions | None = None,
                 add_to_residual: Callable[[np.ndarray], None] | None = None,
                 predictor: Callable[[], tuple[np.ndarray, np.ndarray] | None] | None = None,
                 extra_tangent=None):
        self.options = options or NewtonOptions()
        #: ``predictor()`` -> (local dofs of w, their predicted values) or None: the starting
        #: guess of a step. The step's tolerance stays relative to |R| at the unpredicted start
        self.predictor = predictor
        self.w = w
        self.bcs = list(bcs)
        self.residual = residual
        self.jacobian = jacobian
        self.add_to_residual = add_to_residual
        self.comm = w.function_space.mesh.comm
        #: ``extra_tangent``: tangent entries that are not the form's (contact couplings;
        #: ``CSRMatrixAssembler(extra=...)``), with ``add_to_residual`` their residual
        self._tangent = CSRMatrixAssembler(jacobian, extra=extra_tangent)
        self.A = self._tangent.A
        self.b = dolfinx.fem.petsc.create_vector(w.function_space)
        self.dw = dolfinx.fem.petsc.create_vector(w.function_space)
        NewtonSolver._counter += 1
        prefix = f"lm_newton_{NewtonSolver._counter}_"
        opts = PETSc.Options()
        for key, value in self.options.petsc_options.items():
            opts[prefix + key] = value
        #: removes this solver's options from PETSc's table when it is destroyed or freed
        self._clear_options = clear_prefix_on_release(self, prefix)
        self.timings = {"residual": 0.0, "tangent": 0.0, "factor": 0.0, "solve": 0.0}
        self._gap = dolfinx.fem.petsc.create_vector(w.function_space)
        self._have_factor = False   # self.A holds a factorised tangent
        self._factor_fresh = False  # ... assembled at the current w
        self._refresh_next = True
        self.lifting_skipped = 0
        self._secant: list[tuple[PETSc.Vec, float]] = []  # Broyden steps of this solve
        self._raw = None  # K0^-1 R before the secant corrections
        self._weights: np.ndarray | None = None  # D of the secant inner product
        V = w.function_space
        self._n_owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        self._fields = self._field_dofs()
        self.factorisations = 0
        self._factor_solves = 0  # solves the kept factorisation has served (tangent age)
        self._linear_error = ""  # what PETSc raised in the last factorisation or solve
        #: (u_n, |du_1 . R(w_0)|) of the last solve's step, for a resumed solve
        self._step_start: tuple[np.ndarray, float] | None = None
        self._update_bc_mask()
        pairs = self._condensable_pairs() if self.options.linear_system == "condensed" else None
        n_fixed = len(self._bc_dofs)
        if self.comm.size > 1:
            n_fixed = self.comm.allreduce(n_fixed, op=MPI.SUM)
        if choose_iterative(self.options.linear_solver, self.A.getSize()[0],
                            iterative_possible(V, pairs, self.options.linear_system)):
            self.linear = iterative_solve(self.A, V, pairs, self._bc_dofs, prefix,
                                          self.options.petsc_options)
        elif self.options.linear_system == "full" or (pairs is None and n_fixed == 0):
            self.linear = FullSolve(self.A, prefix, self.options.symmetric,
                                    self.options.factorisation, self.options.direct_solver,
                                    self.options.report)
        else:
            self.linear = ReducedSolve(self.A, self._n_owned, pairs, self._bc_dofs, prefix,
                                       self.options.symmetric, self.options.factorisation,
                                       self.options.direct_solver, self.options.report)

    def _spd_fallbacks(self) -> int:
        choice = getattr(self.linear, "factor_choice", None)
        return 0 if choice is None else choice.fallbacks

    @property
    def ksp(self) -> PETSc.KSP:
        """The KSP of the linear solves (on K, or on the reduced S once it is formed)."""
        return self.linear.ksp

    def _condensable_pairs(self) -> np.ndarray | None:
        """The cell-wise (p, J) dof pairs to condense, or None (the same on all ranks)."""
        pairs = cellwise_pairs(self.w.function_space)
        ok = pairs is not None and not self.bc_mask[pairs.ravel()].any()
        if self.comm.size > 1:
            ok = bool(self.comm.allreduce(int(ok), op=MPI.MIN))
        return pairs if ok else None

    def invalidate_tangent(self) -> None:
        """The kept tangent no longer fits (new step size, restored state): refresh it."""
        self._refresh_next = True

    def _update_bc_mask(self) -> None:
        mask = np.zeros(self._n_owned, dtype=bool)
        for bc in self.bcs:
            dofs, first_ghost = bc.dof_indices()
            mask[dofs[:first_ghost]] = True
        self.bc_mask = mask
        self._bc_dofs = np.flatnonzero(mask)
        self._free_dofs = np.flatnonzero(~mask)

    def _norms(self, b) -> tuple[float, float]:
        arr = b.array_r
        rb = arr[self._bc_dofs]
        xb = self.w.x.array[self._bc_dofs]
        rf = arr[self._free_dofs]
        # plain sums, not BLAS dot: a multi-threaded BLAS on a busy machine turns a 40k-entry
        # dot into milliseconds
        sums = np.array([np.square(rf).sum(), np.square(rb).sum(), np.square(xb).sum()])
        if self.comm.size > 1:  # the buffer Allreduce; the pickling allreduce costs ~20 us
            self.comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
        self._x_bc_norm = math.sqrt(sums[2])
        return math.sqrt(sums[0]), math.sqrt(sums[1])

    def _dirichlet_ok(self, fixed: float) -> bool:
        """The Dirichlet rows hold to round-off."""
        return fixed <= 1e-12 * self._x_bc_norm + 1e-300

    def dirichlet_values_hold(self) -> bool:
        """max |w_D - g| <= 16 eps max |w_D| over the Dirichlet dofs (all ranks)."""
        if not self.bcs:
            return True
        x = self.w.x.petsc_vec
        gap = self._gap
        # set_bc writes the Dirichlet entries only, and only those are read: no zeroing
        dolfinx.fem.petsc.set_bc(gap, self.bcs, x0=x, alpha=-1.0)  # rows: w_D - g
        g = np.abs(gap.array_r[self._bc_dofs])
        xd = np.abs(self.w.x.array[self._bc_dofs])
        local = np.array([g.max() if len(g) else 0.0, -(xd.max() if len(xd) else 0.0)])
        if self.comm.size > 1:
            self.comm.Allreduce(MPI.IN_PLACE, local, op=MPI.MAX)
        return bool(local[0] <= 16.0 * np.finfo(float).eps * (-local[1]))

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
        if self.dirichlet_values_hold():
            self.lifting_skipped += 1
        else:
            dolfinx.fem.petsc.apply_lifting(b, [self.jacobian], bcs=[self.bcs], x0=[x],
                                            alpha=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, self.bcs, x0=x, alpha=-1.0)
        self.timings["residual"] += time.perf_counter() - t0
        return self._norms(b)

    def assemble_tangent(self) -> None:
        t0 = time.perf_counter()
        self._tangent.assemble(self.bcs, diag=1.0)
        self.timings["tangent"] += time.perf_counter() - t0

    def _refresh_tangent(self) -> bool:
        """Assemble and factorise K(w); False when the factorisation fails."""
        self.assemble_tangent()
        t0 = time.perf_counter()
        error = ""
        try:
            self.linear.factorise()  # a direct solver's factorisation
        except PETSc.Error as exc:
            stage = getattr(self.linear, "failure_stage", "")
            error = f"PETSc error {exc.ierr} in the factorisation" + (
                f", {stage}" if stage else "")
        finally:
            self.timings["factor"] += time.perf_counter() - t0
        if any_rank(self.comm, error):  # one rank's error fails the iteration on all
            self._have_factor = False
            self._linear_error = error or "PETSc error in the factorisation on another rank"
            return False
        self._have_factor = True
        self._factor_fresh = True
        self._reset_secant()
        self._refresh_next = False
        self.factorisations += 1
        self._factor_solves = 0
        return True

    def _field_dofs(self) -> list[np.ndarray]:
        """Owned local dof indices of each field (sub-space) of w; one block when w is not
        mixed."""
        V = self.w.function_space
        if V.num_sub_spaces == 0 or V.dofmap.index_map_bs > 1:
            return [np.arange(self._n_owned)]
        blocks = []
        for i in range(V.num_sub_spaces):
            _, dofs = V.sub(i).collapse()
            dofs = np.asarray(dofs)
            blocks.append(dofs[dofs < self._n_owned])
        return blocks

    def _set_weights(self, s0: np.ndarray) -> None:
        """D_i = 1 / mean(s0^2) over the field of dof i (global means)."""
        sums = np.array([[np.square(s0[b]).sum(), len(b)] for b in self._fields], dtype=float)
        sums = self.comm.allreduce(sums, op=MPI.SUM)
        total = max(sums[:, 0].sum() / max(sums[:, 1].sum(), 1.0), 1e-300)
        w = np.empty(len(s0))
        for b, (sq, n) in zip(self._fields, sums, strict=True):
            ms = sq / n if n else 0.0
            w[b] = 1.0 / (ms if ms > 1e-30 * total else total)
        self._weights = w

    def _dot(self, a, b) -> float:
        """<a, b> = sum D_i a_i b_i over the owned dofs of all ranks."""
        n = len(self._weights)
        local = float(np.sum(self._weights * a.array_r[:n] * b.array_r[:n]))
        return self.comm.allreduce(local, op=MPI.SUM)

    def _new_direction(self, refresh: bool) -> str | None:
        """Refresh K first if asked, then self.dw; the failure's reason, or None."""
        self._linear_error = ""
        if refresh and not self._refresh_tangent():
            return self._failure_text("the tangent could not be factorised")
        reason = self._direction()
        if reason >= 0:
            return None
        what = self._linear_error if reason == SOLVE_RAISED else \
            f"KSP reason {reason}, {ksp_reason_name(reason)}"
        if getattr(self.linear, "failure_detail", ""):  # an iterative solve: how far it got
            what += f": {self.linear.failure_detail}"
        return self._failure_text(f"linear solver failed ({what})")

    def _failure_text(self, head: str) -> str:
        """``head`` with what PETSc / MUMPS saw (error code, rank deficiency)."""
        seen = [t for t in (self._linear_error if "factorised" in head else "",
                            diagnose_failure(self.ksp, rank="not finite" in
                                             self._linear_error)) if t]
        return head + (f" ({'; '.join(seen)})" if seen else "")

    def _reset_secant(self) -> None:
        for v, _ in self._secant:
            v.destroy()
        self._secant = []

    def _direction(self) -> int:
        """self.dw = the update direction (x <- x - alpha dw); returns the KSP reason."""
        reason = self._linear_solve()
        if reason < 0 or self.options.tangent != "broyden" or not self._secant:
            return reason
        t0 = time.perf_counter()
        d = self.dw
        if self._raw is None:
            self._raw = d.duplicate()
        d.copy(self._raw)
        S = self._secant
        for (sj, nj), (sj1, _) in zip(S[:-1], S[1:], strict=True):
            d.axpy(self._dot(sj, d) / nj, sj1)
        sn, nn = S[-1]
        denom = 1.0 - self._dot(sn, d) / nn
        if abs(denom) < 0.1 or not math.isfinite(denom):
            self._raw.copy(d)  # breakdown: restart from the plain K0 step
            self._reset_secant()
        else:
            d.scale(1.0 / denom)
        d.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.timings["solve"] += time.perf_counter() - t0
        return reason

    def _remember_step(self) -> None:
        """Keep the full step just taken for the secant updates."""
        if len(self._secant) >= self.options.max_secant_updates:
            self._reset_secant()
        v = self.dw.copy()
        if not self._secant:
            self._set_weights(v.array_r[: self._n_owned])
        self._secant.append((v, self._dot(v, v)))

    def displacement_update_norm(self) -> float:
        """max |dw| over the owned displacement dofs of all ranks (m)."""
        d = self.dw.array_r[self._fields[0]]
        local = float(np.abs(d).max()) if len(d) else 0.0
        return self.comm.allreduce(local, op=MPI.MAX) if self.comm.size > 1 else local

    def _linear_solve(self) -> int:
        """self.dw = K^-1 R; the KSP reason (SOLVE_RAISED when PETSc raised an error, e.g.
        MUMPS failing in the back-substitution: a failed iteration like any other)."""
        t0 = time.perf_counter()
        try:
            reason = self.linear.solve(self.b, self.dw)
        except PETSc.Error as exc:
            self._linear_error = f"PETSc error {exc.ierr} in the solve"
            reason = SOLVE_RAISED
        # one rank's error (or reason) is every rank's: the failure decision is collective
        reason = min_over_ranks(self.comm, reason)
        if reason == SOLVE_RAISED:
            self._linear_error = self._linear_error or "PETSc error in the solve on another rank"
            self._have_factor = False
            self.timings["solve"] += time.perf_counter() - t0
            return SOLVE_RAISED
        if reason >= 0 and not math.isfinite(self.dw.norm()):
            # a factorisation that 'succeeded' on a singular matrix gives inf / NaN
            self._linear_error = "the update is not finite"
            self._have_factor = False
            self.timings["solve"] += time.perf_counter() - t0
            return SOLVE_RAISED
        self.dw.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.timings["solve"] += time.perf_counter() - t0
        return reason

    def _predict(self, reference: bool = True) -> _Prediction | None:
        """Apply the predictor; returns what undoes it, or None. With ``reference``, |R|
        before the prediction is the step's reference: the same tolerance as without a
        predictor, so a better guess saves iterations instead of tightening the tolerance
        (without, the reference is 0 and no residual is assembled for it)."""
        guess = self.predictor() if self.predictor is not None else None
        if guess is None:
            return None
        dofs, values = guess
        before = self.assemble_residual()[0] if reference else 0.0
        if not math.isfinite(before):
            return None
        x = self.w.x
        old = x.array[dofs].copy()
        x.array[dofs] = values
        x.scatter_forward()
        return _Prediction(dofs, old, before)

    def _undo_prediction(self, prediction: _Prediction) -> None:
        self.w.x.array[prediction.dofs] = prediction.old_values
        self.w.x.scatter_forward()

    def _log(self, msg: str) -> None:
        if self.options.report is not None and self.comm.rank == 0:
            self.options.report(msg)

    def _displacement_norm(self, values: np.ndarray) -> float:
        """2-norm of ``values`` (owned displacement dofs of w) over all ranks."""
        local = float(np.square(values).sum())
        return math.sqrt(self.comm.allreduce(local, op=MPI.SUM) if self.comm.size > 1
                         else local)

    def solve(self, resume: bool = False) -> NewtonResult:
        """One Newton solve from the current w. ``resume``: a re-solve of the same step
        (after a contact augmentation): the increment tests keep the step's start u_n and
        its first work |du_1 . R(w_0)| as references, instead of this solve's start, which
        would ask the small correction to be converged relative to itself."""
        o = self.options
        for key in self.timings:
            self.timings[key] = 0.0
        factorisations0 = self.factorisations
        fallbacks0 = self._spd_fallbacks()
        if self._have_factor:
            self._factor_solves += 1
        lagged = o.tangent in ("lagged", "broyden")
        broyden = o.tangent == "broyden"
        increment = o.convergence == "increment"
        self._reset_secant()
        x = self.w.x.petsc_vec
        norms: list[float] = []
        alphas: list[float] = []

        updates: list[float] = []
        energies: list[float] = []
        u_dofs = self._fields[0]
        resumed = resume and increment and self._step_start is not None
        if resumed:  # u_n and |du_1 . R(w_0)| of the step's first solve
            u_start, energy0 = self._step_start
        else:
            u_start = self.w.x.array[u_dofs].copy() if increment else None  # u_n, unpredicted
            energy0 = 0.0
        # the increment test's figures after the last update: ||du||, ||u - u_n||,
        # |du . R(w_k)| and the first update's work |du_1 . R(w_0)|
        inc = {"du": math.inf, "total": 0.0, "energy": math.inf, "energy0": energy0}
        self._step_start = (u_start, energy0) if increment else None

        def result(converged: bool, it: int, reason: str,
                   linearised: bool = False) -> NewtonResult:
            if not converged:
                self._refresh_next = True  # the stepper restores another state
            return NewtonResult(converged, it, norms, alphas, reason, dict(self.timings),
                                self.factorisations - factorisations0, updates, energies,
                                linearised, self._factor_solves,
                                self._spd_fallbacks() - fallbacks0)

        def converged_now(free: float, fixed: float, ref: float) -> bool:
            if not self._dirichlet_ok(fixed):
                return False
            if free <= o.atol:
                return True
            if not increment:
                return free <= o.rtol * ref
            return (inc["du"] <= max(o.dtol * inc["total"], o.dtol_abs)
                    and inc["energy"] <= max(o.etol * inc["energy0"], o.etol_abs))

        prediction = self._predict(reference=not increment and not o.linearised_step)
        free, fixed = self.assemble_residual()
        if prediction is not None and not (math.isfinite(free) and math.isfinite(fixed)):
            self._undo_prediction(prediction)  # the guess inverts elements: start from w_n
            prediction = None
            free, fixed = self.assemble_residual()
        if not (math.isfinite(free) and math.isfinite(fixed)):
            norms.append(free)
            return result(False, 0, f"residual is not finite at the start of the step "
                          f"(|R| = {free:g})")
        ref = free if prediction is None else max(free, prediction.reference)
        norms.append(free)
        self._factor_fresh = False  # w (or the time) changed since the last factorisation
        self._log(f"  newton 0: |R| = {free:.3e}  |R_dirichlet| = {fixed:.3e}")
        for it in range(1, o.max_iterations + 1):
            if converged_now(free, fixed, ref):
                return result(True, it - 1, "converged")
            failed = self._new_direction(
                not lagged or self._refresh_next or not self._have_factor)
            if failed:
                return result(False, it, failed)
            merit0 = math.hypot(free, fixed)
            work = self.dw.dot(self.b)  # dw . R(w_k)
            alpha = 1.0
            x.axpy(-alpha, self.dw)
            x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            free, fixed = self.assemble_residual()
            merit = math.hypot(free, fixed)
            if lagged and not self._factor_fresh and not (math.isfinite(merit)
                                                          and merit < merit0):
                # the kept tangent does not give a descent: take the step back, refresh K
                x.axpy(alpha, self.dw)
                x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                free, fixed = self.assemble_residual()
                failed = self._new_direction(True)
                if failed:
                    return result(False, it, failed)
                work = self.dw.dot(self.b)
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
            if lagged and not (alpha == 1.0 and merit <= o.lag_ratio * merit0):
                self._refresh_next = True
            elif lagged and merit > 0.0 and not self._factor_fresh and not increment:
                # at this rate, would the kept tangent reach the tolerance in the iterations
                # left? If not, refresh it now rather than fail the step
                rate = merit / merit0
                target = max(o.rtol * max(ref, free), o.atol)
                if free > target and rate > 0.0:
                    needed = math.log(target / free) / math.log(rate)
                    if it + needed > o.max_iterations - 1:
                        self._refresh_next = True
            if broyden:
                if alpha == 1.0 and math.isfinite(merit):
                    self._remember_step()
                else:
                    self._reset_secant()
            stale = lagged and not self._factor_fresh  # this update used a kept tangent
            self._factor_fresh = False
            alphas.append(alpha)
            norms.append(free)
            updates.append(alpha * self.displacement_update_norm())
            energies.append(abs(alpha * work))
            if increment and math.isfinite(merit):
                inc["du"] = alpha * self._displacement_norm(self.dw.array_r[u_dofs])
                inc["total"] = self._displacement_norm(self.w.x.array[u_dofs] - u_start)
                inc["energy"] = abs(alpha * self.dw.dot(self.b))
                if it == 1 and not resumed:
                    inc["energy0"] = abs(alpha * work)
                    self._step_start = (u_start, inc["energy0"])
            step_norm = alpha * self.dw.norm()
            at_roundoff = step_norm <= o.stol * x.norm() and self._dirichlet_ok(fixed)
            self._log(f"  newton {it}: |R| = {free:.3e}  |R_dirichlet| = {fixed:.3e}"
                      f"  alpha = {alpha:g}")
            if not math.isfinite(merit):
                return result(False, it, f"residual is not finite even after line search "
                              f"(|R| = {free:g}, alpha = {alpha:g})")
            if it > 1 and free > o.divergence_factor * max(norms[1], o.atol):
                return result(False, it, f"residual diverged (|R| = {free:.3e} > "
                              f"{o.divergence_factor:g} x {norms[1]:.3e} after the first "
                              "update)")
            if (o.linearised_step and ((it == 1 and alpha == 1.0)
                                       or o.linearised_accept == "any")
                    and self._dirichlet_ok(fixed) and free <= o.linearised_rtol * norms[0]):
                if it == 1:
                    return result(True, 1, "converged (linearised step)", linearised=True)
                return result(True, it, f"converged (|R| <= linearised_rtol |R_0| after {it} "
                              "updates)")
            if o.linearised_step and o.linearised_refresh and it == 1 and stale:
                self._refresh_next = True  # the kept tangent failed the linearised test
            ref = max(ref, free)
            if at_roundoff and math.isfinite(free):
                return result(True, it, "converged (update at round-off level)")
        if converged_now(free, fixed, ref):
            return result(True, o.max_iterations, "converged")
        target = (f"target {max(o.rtol * ref, o.atol):.3e}" if not increment else
                  f"||du|| = {inc['du']:.3e} against {o.dtol:g} x {inc['total']:.3e}, "
                  f"energy {inc['energy']:.3e} against {o.etol:g} x {inc['energy0']:.3e}")
        return result(False, o.max_iterations,
                      f"no convergence in {o.max_iterations} iterations "
                      f"(|R| = {free:.3e}, {target})")

    def rank_deficiency(self) -> int | None:
        """Null pivots of the tangent at the current w (the matrix the linear solves
        factorise: K, or the reduced S), from a MUMPS LU with null-pivot detection; None
        when that cannot tell. Collective; costs an assembly and a factorisation (used to
        explain a failure). The kept factorisation is refreshed at the next iteration."""
        self.assemble_residual()
        self.assemble_tangent()
        self._refresh_next = True
        self._have_factor = False
        try:
            if isinstance(self.linear, ReducedSolve):
                self.linear.factorise()
                return null_pivots(self.linear.S)
            return null_pivots(self.A)
        except PETSc.Error:
            return None

    def destroy(self) -> None:
        self.linear.destroy()
        self._tangent.destroy()
        self.b.destroy()
        self.dw.destroy()
        self._gap.destroy()
        self._reset_secant()
        if self._raw is not None:
            self._raw.destroy()
        self._clear_options()
