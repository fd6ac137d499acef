"""Iterative solves of Newton's linear systems K dw = R, built from PETSc's own pieces.

Two paths (``NewtonOptions.linear_solver = "iterative"``, :func:`iterative_solve`):

- :class:`FieldSplitSolve` (the default for the Q1/P0/P0 hexahedron): GMRES on the whole
  tangent K of (u, p, J), right-preconditioned by a Schur-complement fieldsplit with the
  blocks u and c = the cell-wise (p, J) pairs,

      P^-1 = [A_uu A_uc; 0 S_c]^-1,   S_c ~ A_cc - A_cu diag(A_uu)^-1 A_uc  ("selfp"),

  A_uu^-1 by one V-cycle of smoothed-aggregation AMG (GAMG, 4 Chebyshev / Jacobi steps a
  level), S_c^-1 by its 2 x 2 (p, J) blocks (point-block Jacobi). The penalty kappa lives in
  the (p, J) block (U''(J) in A_JJ), not in A_uu, so GAMG sees the deviatoric + geometric
  stiffness only; the Krylov iterations hardly change with kappa / mu.
- :class:`IterativeSolve` (``petsc_options = {"pc_type": "gamg"}``, and a displacement-only
  space): GMRES + GAMG on the condensed displacement system of
  :class:`~lambdamuscle.solvers.linear.ReducedSolve`,

      S dw_u = R_u - K_uc D^-1 R_c,   S = K_uu - K_uc D^-1 K_cu,   dw_c = D^-1 (R_c - K_cu dw_u).

  Here the condensation puts kappa B^T B (B: the cell's volume change) into S, and GAMG
  degrades as kappa / mu grows: on the cube-10 tangent after one step (mu = 1000 Pa,
  GMRES to 1e-6), 16, 33, 96, 323 iterations for kappa = 1e4, 1e5, 1e6, 1e7 Pa, where the
  fieldsplit takes 29 (kappa = 1e5) and 33 (1e7); 36 on cube-20 at kappa = 1e7.

**Growth with the resolution** (``benchmarks/krylov_study.py``: one tangent of the cube at
its exact homogeneous state, GMRES to 1e-6 from 0 on a random right-hand side on the free
displacement rows; iterations at N = 10 -> 20, t = 0.1 (stretch 1.05) and t = 0.9 (1.45)):

- GAMG on A_uu alone (GMRES, the same V-cycle): 15 -> 18 and 56 -> 70. The displacement
  block is nearly h-robust; the stretched state is harder (the fibre stiffness, ~1e5 Pa
  against g1 = 500 Pa, makes it strongly anisotropic).
- The whole fieldsplit with 2 smoothing steps a level (the earlier default): 81 -> 126 and
  175 -> 219. With 4: 51 -> 66 and 121 -> 156 (the default); 6: 40 -> 53 and 110 -> 143 at
  more work a V-cycle. The one V-cycle on A_uu is the weak piece: its error is what the
  outer GMRES has to make up, and it grows with N when the V-cycle is weak.
- Not better: the pressure mass as the Schur complement (-|Omega_e| / mu_s on the p-p entry
  of the cell's (p, J) block, mu_s = 500 Pa: 176 -> 186 and 229 -> 259); GAMG on the whole
  selfp Schur complement instead of its 2 x 2 blocks (46 -> 66 at t = 0.1, but twice the
  time); the full Schur factorisation (73 -> 117), the lower one (90 -> 160); the GAMG
  threshold 0.05 (81 -> 126, as 0.01). Q1/P0 is not inf-sup stable, so no cell-wise
  (mass-like) Schur approximation is h-uniform; selfp's cell blocks follow the local
  stiffness, which the constant 1 / mu_s does not.
- N = 6 -> 12, t = 0.1: 36 -> 52 (4 steps), 47 -> 93 (2 steps); tests/solvers/test_krylov.py
  bounds the ratio.
- kappa = 1e5, 1e7, 1e9 Pa (kappa / g1 = 2e2 ... 2e6), N = 10, t = 0.1: 32, 51, 56.
- Re-using the GAMG hierarchy across Newton iterations would save its set-up, 4 % of the
  Krylov time on cube-20 (13.5 s of set-up against 309 s in the solves over 11 Newton
  iterations, 1 rank): not done.

Both keep every displacement dof, the Dirichlet ones included (identity rows and columns,
as DOLFINx assembles K; dw_D = R_D is set exactly after the Krylov solve), ordered node by
node (x, y, z of node 0, then node 1, ...) with block size 3, so that GAMG aggregates nodes.

**Symmetric, not definite.** The condensed tangent is symmetric to round-off (|S - S^T| /
|S| ~ 3e-16 on the cube, tests/solvers/test_krylov.py), but not positive definite at
Newton's intermediate iterates: on cube-8 after the first update of the first step its
smallest eigenvalues are -0.04 (largest 4.8e3; at the converged state +1.8e-4), and CG
stops there with DIVERGED_INDEFINITE_MAT. Hence GMRES (restart 100), right-preconditioned,
with the unpreconditioned residual norm: |K dw - R| <= eta_k |R|.

**Near-nullspace.** Smoothed aggregation interpolates the near-kernel of A_uu (or S)
exactly; for elasticity that is the rigid-body modes, from the node coordinates X (3D: 3
translations e_i and 3 rotations e_i x (X - X_c); 2D: 2 and 1), orthonormalised (modified
Gram-Schmidt). They are exact null vectors of S assembled without Dirichlet conditions at
the reference state (S z = 0 to round-off), near-null ones of a deformed, constrained S.

**Inexact Newton.** The KSP's relative tolerance eta_k (the forcing term) follows
Eisenstat and Walker (1996, SIAM J. Sci. Comput. 17, 16-32, choice 2):

    eta_k = gamma (|r_k| / |r_{k-1}|)^alpha,   eta_k <- max(eta_k, gamma eta_{k-1}^alpha)
    if gamma eta_{k-1}^alpha > 0.1,   eta_min <= eta_k <= eta_max,

with r_k the free residual at Newton iteration k (a first solve, or one whose residual
grew, gets eta_max). Newton's own test on |R| is unchanged, so it converges to its own
tolerance. **eta in [1e-10, 1e-6]** (it was [1e-6, 1e-3]).

Why so tight (``benchmarks/krylov_study.py newton``, load-independent counts): on this
tangent a small residual is not a small error. Against the MUMPS solve of the same K dw = R
(cube-10, first step), |K dw - R| = 8e-4 |R| left |e_u| = 0.57 |dw_u| in the displacement
update, then 0.37 and 0.16 (a 2-norm residual over u rows in N and p, J rows in m^3 does not
see the soft shear modes, mu ~ 500 Pa against the fibre's ~1e5 Pa, nor the (p, J) rows,
whose error the next iteration turns into forces of order kappa |r_c| / h), so Newton ran
linearly with factors 0.1-0.5: 8 Newton iterations for the direct path's 3. Newton
iterations / Krylov iterations to t = 0.2 (2 steps, 1 rank; direct: 6 / -):

    forcing            cube-10      cube-20
    [1e-6, 1e-3]       13 / 379     18 / 983
    [1e-8, 1e-4]        9 / 271     30 / 2582 (not looked into)
    [1e-10, 1e-6]       7 / 365      8 / 615   (the default)
    [1e-10, 1e-7]        -           7 / 895
    fixed 1e-8          6 / 383      6 / 720

GMRES converges fast once past its first plateau, so the tighter tolerance costs few Krylov
iterations more per solve and saves whole Newton iterations (a tangent, a residual and a
preconditioner set-up each). Tried and not taken: weighting the (p, J) rows of the GMRES
residual by their condensed effect |K_uc D^-1 e_j| (7 / 698 on cube-10: the same Newton
count, twice the Krylov iterations), and starting GMRES from the Dirichlet values so that
its test is against the free rows' force (the first solve of a step took 182-398 Krylov
iterations instead of 10-49). The right-preconditioned GMRES already tests the true,
unpreconditioned residual (a left-preconditioned norm would mix Pa, m and 1 in P^-1 r). A
``ksp_rtol`` in the PETSc options fixes eta instead.

**max_it.** A solve that reaches max_it is not at once a failed Newton iteration:

- |r| <= max(eta_max, max_it_accept) |r_0| (max_it_accept = 0.5): the update is used as
  an inexact Newton step. It is a descent direction of |R|^2 (R^T K dw = |R|^2 - R^T r
  >= |R| (|R| - |r|) > 0); Newton's line search judges it (from the second iteration of
  a step on; at the first only a non-finite residual backtracks);
- otherwise GMRES goes on from where it stopped with twice the basis (restart) for max_it
  more iterations (:class:`FieldSplitSolve`), and then the same test decides.

The decisions use the KSP's (global) residual norm, so all ranks take the same one.

A KSP that still does not converge (DIVERGED_MAX_IT, DIVERGED_INDEFINITE_PC,
DIVERGED_NANORINF, ...) returns its negative reason: Newton reports it as a failed
iteration with the reason, and :attr:`_Forcing.failure_detail` adds the iterations and the
residual reached.

**Selection** (``NewtonOptions.linear_solver``): "direct" (MUMPS LU on the reduced S),
"iterative", or "auto": iterative from :data:`AUTO_MIN_UNKNOWNS` unknowns of K on (see
:func:`choose_iterative`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx
from lambdamuscle.solvers.linear import ReducedSolve, ksp_reason_name

LINEAR_SOLVERS = ("direct", "iterative", "auto")

#: with linear_solver = "auto", the number of unknowns of K (all fields) from which the
#: iterative path is taken. Measured on the cube to t = 0.1 (one step; benchmarks/scaling.py,
#: 2 ranks, benchmarks/results/scaling_i18n, loaded machine), the Newton loop's process CPU
#: per Newton iteration summed over the ranks: direct 2.6 s (cube-20, 43 783 unknowns) and
#: 20.8 s (cube-30, 143 373: n^1.75), iterative 4.2 s and 20.8 s (n^1.34), with 3 Newton
#: iterations a step on the direct path and 4 and 5 on the iterative one (forcing term in
#: [1e-10, 1e-6]). Per step the direct path is 2.2x (cube-20) and 1.7x (cube-30) the
#: cheaper; the exponents put the crossover near 0.5 million unknowns (extrapolated; peak
#: memory per rank at cube-30: direct 1.1 GiB, iterative 0.7 GiB). Hence 500 000: cube-40
#: (334 763 unknowns) direct, cube-50 (647 953) iterative
AUTO_MIN_UNKNOWNS = 500_000

#: PETSc options of :class:`IterativeSolve` (GAMG on S); the user's petsc_options override
#: them (except the direct solver's defaults ksp_type = preonly, pc_type = lu, a factor
#: package)
ITERATIVE_DEFAULTS = {
    "ksp_type": "gmres",
    "ksp_pc_side": "right",
    "ksp_norm_type": "unpreconditioned",
    "ksp_gmres_restart": 100,
    "ksp_max_it": 400,
    "pc_type": "gamg",
    "pc_gamg_type": "agg",
    "pc_gamg_agg_nsmooths": 1,
    "pc_gamg_threshold": 0.01,
    "pc_gamg_coarse_eq_limit": 1000,
    "mg_levels_ksp_type": "chebyshev",
    "mg_levels_pc_type": "jacobi",
    "mg_levels_ksp_max_it": 2,
}
#: keys of the direct default that the iterative path replaces
_DIRECT_KEYS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": None}


@dataclass
class ForcingTerm:
    """Eisenstat-Walker choice 2 (module docstring); ``fixed``: a constant eta instead."""

    eta_max: float = 1e-6
    eta_min: float = 1e-10
    gamma: float = 0.9
    alpha: float = 2.0
    fixed: float | None = None
    #: a solve that reached max_it with |r| <= max_it_accept |r_0| (at once or after its
    #: retry) is used as an inexact Newton step (module docstring, "max_it")
    max_it_accept: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.max_it_accept < 1.0:
            raise ValueError(f"ForcingTerm.max_it_accept = {self.max_it_accept} must lie in "
                             "(0, 1)")
        if not 0.0 < self.eta_min <= self.eta_max < 1.0:
            raise ValueError(f"ForcingTerm: need 0 < eta_min = {self.eta_min} <= eta_max = "
                             f"{self.eta_max} < 1")
        if self.fixed is not None and not 0.0 < self.fixed < 1.0:
            raise ValueError(f"ForcingTerm.fixed = {self.fixed} must lie in (0, 1)")

    def next(self, rhs_norm: float, last_norm: float | None, last_eta: float | None) -> float:
        """eta_k for a right-hand side of norm ``rhs_norm`` after ``last_norm`` / ``last_eta``
        (None at a first solve)."""
        if self.fixed is not None:
            return self.fixed
        if last_norm is None or last_eta is None or not last_norm > 0.0 \
                or not rhs_norm < last_norm:
            return self.eta_max
        eta = self.gamma * (rhs_norm / last_norm) ** self.alpha
        keep = self.gamma * last_eta ** self.alpha
        if keep > 0.1:
            eta = max(eta, keep)
        return min(max(eta, self.eta_min), self.eta_max)


def iterative_petsc_options(user: dict, defaults: dict | None = None) -> dict:
    """``defaults`` (:data:`ITERATIVE_DEFAULTS`) with the user's options on top, less the
    direct solver's defaults (ksp_type = preonly, pc_type = lu, a factor package)."""
    out = dict(ITERATIVE_DEFAULTS if defaults is None else defaults)
    for key, value in user.items():
        if key in _DIRECT_KEYS and (_DIRECT_KEYS[key] is None or value == _DIRECT_KEYS[key]):
            continue
        out[key] = value
    return out


def _set_options(prefix: str, options: dict) -> None:
    """Write ``options`` under ``prefix``, replacing the direct defaults written there."""
    opts = PETSc.Options()
    for key in _DIRECT_KEYS:
        if opts.hasName(prefix + key):
            opts.delValue(prefix + key)
    for key, value in options.items():
        opts[prefix + key] = value


class _Forcing:
    """The forcing term and the Krylov bookkeeping shared by the iterative solves."""

    ksp: PETSc.KSP

    def __init__(self, options: dict, forcing: ForcingTerm | None) -> None:
        self.petsc_options = options
        if forcing is None:
            rtol = options.get("ksp_rtol")
            forcing = ForcingTerm(fixed=float(rtol)) if rtol is not None else ForcingTerm()
        self.forcing = forcing
        self._last_norm: float | None = None
        self._last_eta: float | None = None
        #: Krylov iterations of every solve so far, and the forcing term each used
        self.iterations: list[int] = []
        self.etas: list[float] = []
        #: seconds in the preconditioner set-up (factorise) and in the Krylov solves
        self.setup_s = 0.0
        self.krylov_s = 0.0
        #: what the last failed solve reached (iterations, residual), '' after a success
        self.failure_detail = ""
        #: solves that reached max_it with the residual under eta_max |r_0| (accepted), and
        #: those accepted under max_it_accept |r_0| as inexact steps
        self.accepted_at_eta_max = 0
        self.accepted_at_max_it = 0
        #: solves that reached max_it and were continued with a doubled GMRES basis
        self.retries = 0

    def _next_eta(self, rhs_norm: float) -> float:
        eta = self.forcing.next(rhs_norm, self._last_norm, self._last_eta)
        self._last_norm, self._last_eta = rhs_norm, eta
        self.ksp.setTolerances(rtol=eta, atol=0.0)
        return eta

    def _acceptable(self, rnorm: float, rhs_norm: float) -> bool:
        """A solve stopped at max_it with residual ``rnorm`` against ``rhs_norm`` = |r_0|
        is usable as an inexact Newton step."""
        return rnorm <= max(self.forcing.eta_max, self.forcing.max_it_accept) * rhs_norm

    def _record(self, reason: int, eta: float, rhs_norm: float, its: int | None = None,
                retried: bool = False) -> int:
        """Book the solve (``rhs_norm``: the norm the KSP's relative test is against, |r_0|;
        ``its``: the Krylov iterations, the KSP's count by default); returns its reason,
        where a solve that ran out of iterations but reduced its residual to
        max(eta_max, max_it_accept) |r_0| counts as converged: an inexact Newton direction
        (a descent direction of |R|^2 when |r| < |R|; the line search judges it)."""
        its = int(self.ksp.getIterationNumber()) if its is None else int(its)
        self.iterations.append(its)
        self.etas.append(eta)
        max_it = PETSc.KSP.ConvergedReason.DIVERGED_MAX_IT
        rnorm = self.ksp.getResidualNorm()
        if reason == max_it and self._acceptable(rnorm, rhs_norm):
            if rnorm <= self.forcing.eta_max * rhs_norm:
                self.accepted_at_eta_max += 1
            else:
                self.accepted_at_max_it += 1
            reason = PETSc.KSP.ConvergedReason.CONVERGED_ITS
        if reason < 0:
            again = " (with its retry)" if retried else ""
            self.failure_detail = (
                f"{ksp_reason_name(reason)} after {its} Krylov iterations{again} (max_it "
                f"{self.ksp.getTolerances()[3]}): residual {rnorm:.3e}, "
                f"required {eta:.1e} x |r_0| = {eta * rhs_norm:.3e}")
            self._last_norm = None  # the next solve starts again from eta_max
        else:
            self.failure_detail = ""
        return reason

    def reference_times(self, b: PETSc.Vec, x: PETSc.Vec) -> dict:
        """The bench's reference (``overhead_ratio``'s denominator): the preconditioner
        set-up on the current K and one solve of K x = b at eta_max, times the maximum over
        ranks, and their CPU time summed over ranks (the bookkeeping of the run is kept as it
        was)."""
        comm = b.getComm().tompi4py()
        kept = (list(self.iterations), list(self.etas), self.setup_s, self.krylov_s,
                self._last_norm, self._last_eta)
        comm.Barrier()
        c0 = time.process_time()
        t0 = time.perf_counter()
        self.factorise()
        t1 = time.perf_counter()
        self._last_norm = None
        self.solve(b, x)
        t2 = time.perf_counter()
        cpu = float(comm.allreduce(time.process_time() - c0, op=MPI.SUM))
        its = self.iterations[-1]
        (self.iterations, self.etas, self.setup_s, self.krylov_s, self._last_norm,
         self._last_eta) = kept
        mx = lambda v: float(comm.allreduce(v, op=MPI.MAX))  # noqa: E731
        return {"matrix": "iterative", "unknowns": b.getSize(), "factor_s": mx(t1 - t0),
                "solve_s": mx(t2 - t1), "factor_numeric_only_s": mx(t1 - t0),
                "krylov_iterations": its, "eta": self.forcing.eta_max,
                "factor_and_solve_cpu_s_all_ranks": cpu}

    def krylov_summary(self) -> dict:
        """Krylov iterations (total, per solve: mean and max) and the set-up / solve time."""
        its = self.iterations
        return {"krylov_iterations": int(sum(its)), "solves": len(its),
                "krylov_per_solve_mean": float(np.mean(its)) if its else 0.0,
                "krylov_per_solve_max": int(max(its)) if its else 0,
                "eta_min_used": float(min(self.etas)) if self.etas else math.nan,
                "accepted_at_eta_max": self.accepted_at_eta_max,
                "accepted_at_max_it": self.accepted_at_max_it, "retries": self.retries,
                "setup_s": self.setup_s, "krylov_s": self.krylov_s}


def displacement_dofs(W: dolfinx.fem.FunctionSpace) -> tuple[np.ndarray, np.ndarray] | None:
    """The owned displacement dofs of W (local indices), node by node with the components
    consecutive, and their nodes' coordinates (n_nodes, gdim); None when W has no vector
    displacement field (its first sub-space, or W itself) of block size gdim whose owned
    nodes' dofs are all owned."""
    gdim = W.mesh.geometry.dim
    if W.num_sub_spaces and W.dofmap.index_map_bs == 1:
        V, umap = W.sub(0).collapse()
        umap = np.asarray(umap).ravel()
    else:
        V, umap = W, None
    bs = V.dofmap.index_map_bs
    if bs != gdim or V.num_sub_spaces != gdim:
        return None
    n_nodes = V.dofmap.index_map.size_local
    local = np.arange(n_nodes * bs) if umap is None else umap[: n_nodes * bs]
    n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
    if np.any(local >= n_owned):
        return None
    X = V.tabulate_dof_coordinates()[:n_nodes, :gdim]
    return local.astype(np.int64), np.ascontiguousarray(X)


def rigid_body_modes(X: np.ndarray, like: PETSc.Vec) -> list[PETSc.Vec]:
    """The rigid-body modes of node coordinates X (n, dim) as vectors laid out like ``like``
    (node-major, dim components a node), orthonormal over all ranks: the dim translations
    and the dim (dim - 1) / 2 rotations about the centroid."""
    n, dim = X.shape
    comm = like.getComm().tompi4py()
    total = np.array([X.sum(axis=0).tolist() + [n]], dtype=float)
    comm.Allreduce(MPI.IN_PLACE, total, op=MPI.SUM)
    c = total[0, :dim] / max(total[0, dim], 1.0)
    Y = X - c  # about the centroid: better conditioned Gram-Schmidt
    modes = []
    for i in range(dim):
        m = np.zeros((n, dim))
        m[:, i] = 1.0
        modes.append(m)
    if dim == 3:
        for a, b in ((0, 1), (1, 2), (2, 0)):  # rotation in the (a, b) plane
            m = np.zeros((n, 3))
            m[:, a] = -Y[:, b]
            m[:, b] = Y[:, a]
            modes.append(m)
    elif dim == 2:
        modes.append(np.column_stack([-Y[:, 1], Y[:, 0]]))
    vecs = []
    for m in modes:
        v = like.duplicate()
        v.array[:] = m.ravel()
        for u in vecs:  # modified Gram-Schmidt
            v.axpy(-v.dot(u), u)
        v.scale(1.0 / v.norm())
        vecs.append(v)
    return vecs


def choose_iterative(linear_solver: str, unknowns: int, possible: bool) -> bool:
    """Whether Newton takes the iterative path: "iterative" always (``possible`` must hold),
    "direct" never, "auto" from :data:`AUTO_MIN_UNKNOWNS` unknowns of K on, when possible.
    ``possible``: the space has a condensable Q1/P0/P0 or displacement-only form (an
    :class:`IterativeSolve` can be made)."""
    if linear_solver not in LINEAR_SOLVERS:
        raise ValueError(f"NewtonOptions.linear_solver = {linear_solver!r}: allowed "
                         f"{', '.join(LINEAR_SOLVERS)}")
    if linear_solver == "iterative" and not possible:
        raise ValueError("NewtonOptions.linear_solver = 'iterative' needs a displacement "
                         "field of block size = the mesh dimension and, for a mixed space, "
                         "cell-wise (DG0) p and J to condense (the Q1/P0/P0 hexahedron) with "
                         "linear_system = 'condensed'; use 'direct' or 'auto'")
    if linear_solver == "auto":
        return possible and unknowns >= AUTO_MIN_UNKNOWNS
    return linear_solver == "iterative"


class IterativeSolve(_Forcing, ReducedSolve):
    """K dw = R by GMRES + GAMG on the condensed displacement system S (module docstring),
    with the factorise / solve / destroy interface of :class:`ReducedSolve`: ``factorise``
    forms S and sets GAMG up on it, ``solve`` runs the Krylov method to the forcing term's
    tolerance.

    ``W``: the space of K; ``pairs``: its owned cell-wise (p, J) dof pairs (None for a
    displacement-only space); ``dirichlet``: the owned Dirichlet dofs (local indices: in S
    as identity rows, and dw_D = R_D exactly after the Krylov solve); ``petsc_options``:
    the Newton solver's, merged into :data:`ITERATIVE_DEFAULTS` under ``prefix``."""

    iterative = True

    def __init__(self, A: PETSc.Mat, W: dolfinx.fem.FunctionSpace, pairs: np.ndarray | None,
                 dirichlet: np.ndarray, prefix: str, petsc_options: dict | None = None,
                 forcing: ForcingTerm | None = None):
        found = displacement_dofs(W)
        if found is None:
            raise ValueError("IterativeSolve: the space has no displacement field of block "
                             "size = the mesh dimension with owned nodes")
        u_dofs, X = found
        n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
        options = iterative_petsc_options(dict(petsc_options or {}))
        _set_options(prefix, options)
        _Forcing.__init__(self, options, forcing)
        ReducedSolve.__init__(self, A, n_owned, pairs, dirichlet, prefix)
        if len(u_dofs) + (0 if pairs is None else pairs.size) != n_owned:
            raise ValueError("IterativeSolve: the space holds fields besides u and the "
                             "cell-wise p, J")
        comm = A.getComm()
        start = A.getOwnershipRange()[0]
        # S on every u dof, the Dirichlet ones included (ReducedSolve's is_r leaves them out);
        # the solve sets dw_D = R_D exactly afterwards, as ReducedSolve does
        self.is_r.destroy()
        self.is_r = PETSc.IS().createGeneral((u_dofs + start).astype(PETSc.IntType), comm=comm)
        self.is_r.setBlockSize(X.shape[1])  # S inherits it: GAMG aggregates nodes
        self._coords = X
        self._near_null: PETSc.NullSpace | None = None
        self._modes: list[PETSc.Vec] = []

    def _attach_near_nullspace(self) -> None:
        like = self.S.createVecRight()
        self._modes = rigid_body_modes(self._coords, like)
        like.destroy()
        self._near_null = PETSc.NullSpace().create(vectors=self._modes, comm=self.S.getComm())
        self.S.setNearNullSpace(self._near_null)

    def _direct_s(self):
        """None: S is always formed from K's blocks here. The assembly-formed S
        (ReducedSolve._direct_s) is built on ReducedSolve's is_r, which leaves the Dirichlet
        dofs out; this S keeps every u dof, and comparing the two failed (PETSc: a new
        nonzero in the formed S's pattern) on the unconstrained cube."""
        return None

    def _take_blocks(self) -> None:
        super()._take_blocks()
        if self._near_null is None:  # S is made: the modes before the KSP first sees it
            self._attach_near_nullspace()

    def factorise(self) -> None:
        """Form S from the current K and set the preconditioner up on it; PETSc.Error when
        that fails."""
        t0 = time.perf_counter()
        try:
            super().factorise()
        finally:
            self.setup_s += time.perf_counter() - t0

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        if self._r is None:
            self._scatters(b)
        vr, sr = self._r
        sr.scatter(b, vr, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        eta = self._next_eta(vr.norm())  # |R_u| for the condensed right-hand side's norm
        t0 = time.perf_counter()
        reason = super().solve(b, x)
        self.krylov_s += time.perf_counter() - t0
        return self._record(reason, eta, self._r[0].norm())  # the KSP's right-hand side

    def destroy(self) -> None:
        super().destroy()
        for v in self._modes:
            v.destroy()
        if self._near_null is not None:
            self._near_null.destroy()


#: PETSc options of the fieldsplit path (FieldSplitSolve): GMRES on the whole K, preconditioned
#: by the upper block factorisation [A_uu A_uc; 0 S_c]^-1 with GAMG (one V-cycle) for A_uu and
#: point-block Jacobi (the 2 x 2 (p, J) blocks) on S_c ~ A_cc - A_cu diag(A_uu)^-1 A_uc
FIELDSPLIT_DEFAULTS = {
    "ksp_type": "gmres",
    "ksp_pc_side": "right",
    "ksp_norm_type": "unpreconditioned",
    "ksp_gmres_restart": 100,
    "ksp_max_it": 400,
    "pc_type": "fieldsplit",
    "pc_fieldsplit_type": "schur",
    "pc_fieldsplit_schur_fact_type": "upper",
    "pc_fieldsplit_schur_precondition": "selfp",
    "fieldsplit_u_ksp_type": "preonly",
    "fieldsplit_u_pc_type": "gamg",
    "fieldsplit_u_pc_gamg_threshold": 0.01,
    "fieldsplit_u_pc_gamg_coarse_eq_limit": 1000,
    "fieldsplit_u_mg_levels_ksp_type": "chebyshev",
    "fieldsplit_u_mg_levels_pc_type": "jacobi",
    "fieldsplit_u_mg_levels_ksp_max_it": 4,
    "fieldsplit_c_ksp_type": "preonly",
    "fieldsplit_c_pc_type": "pbjacobi",
}


class FieldSplitSolve(_Forcing):
    """K dw = R by GMRES on the whole K (u, p, J) with a Schur-complement fieldsplit
    preconditioner (:data:`FIELDSPLIT_DEFAULTS`): the displacement block by GAMG with the
    rigid-body modes as its near-nullspace (composed on the u index set, node by node,
    block size 3), the cell-wise (p, J) block by the 2 x 2 blocks of the selfp Schur
    approximation. Robust in kappa / mu where GAMG on the condensed S is not (module
    docstring). Dirichlet rows of K are identity rows: dw_D = R_D is set exactly after the
    Krylov solve. A solve that reaches max_it is continued once from where it stopped with
    twice the GMRES basis (module docstring, "max_it"). The factorise / solve / destroy
    interface of :class:`~lambdamuscle.solvers.linear.FullSolve`."""

    iterative = True
    condensed = False

    def __init__(self, A: PETSc.Mat, W: dolfinx.fem.FunctionSpace, pairs: np.ndarray,
                 dirichlet: np.ndarray, prefix: str, petsc_options: dict | None = None,
                 forcing: ForcingTerm | None = None):
        found = displacement_dofs(W)
        if found is None or pairs is None:
            raise ValueError("FieldSplitSolve: needs a displacement field of block size = "
                             "the mesh dimension and cell-wise (p, J) pairs")
        u_dofs, X = found
        options = iterative_petsc_options(dict(petsc_options or {}), FIELDSPLIT_DEFAULTS)
        _set_options(prefix, options)
        super().__init__(options, forcing)
        comm = A.getComm()
        start = A.getOwnershipRange()[0]
        self.A = A
        self.is_u = PETSc.IS().createGeneral((u_dofs + start).astype(PETSc.IntType),
                                             comm=comm)
        self.is_u.setBlockSize(X.shape[1])
        self.is_c = PETSc.IS().createGeneral((pairs.ravel() + start).astype(PETSc.IntType),
                                             comm=comm)
        self.is_c.setBlockSize(2)
        like = PETSc.Vec().createMPI((len(u_dofs), PETSc.DECIDE), bsize=X.shape[1], comm=comm)
        self._modes = rigid_body_modes(X, like)
        like.destroy()
        self._near_null = PETSc.NullSpace().create(vectors=self._modes, comm=comm)
        self.is_u.compose("nearnullspace", self._near_null)
        self._dirichlet = np.asarray(dirichlet, dtype=np.int64)
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setOperators(A)
        pc = self.ksp.getPC()
        pc.setType("fieldsplit")
        pc.setFieldSplitIS(("u", self.is_u), ("c", self.is_c))
        self.ksp.setFromOptions()

    def factorise(self) -> None:
        """Set the preconditioner up on the current K; PETSc.Error when that fails."""
        t0 = time.perf_counter()
        try:
            self.ksp.setUp()
            self.ksp.getPC().setUp()
        finally:
            self.setup_s += time.perf_counter() - t0

    def _continue(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        """Go on from x (a solve that reached max_it) with twice the GMRES basis, for
        max_it more iterations; PETSc's relative test stays against |b| (a nonzero initial
        guess: the reference is |b|, not |b - K x|). Returns the iterations."""
        self.retries += 1
        gmres = self.ksp.getType() in ("gmres", "fgmres", "lgmres")
        restart = int(self.petsc_options.get("ksp_gmres_restart", 30)) if gmres else None
        if restart is not None:
            self.ksp.setGMRESRestart(2 * restart)
        self.ksp.setInitialGuessNonzero(True)
        try:
            self.ksp.solve(b, x)
        finally:
            if restart is not None:
                self.ksp.setGMRESRestart(restart)
            self.ksp.setInitialGuessNonzero(False)
        return int(self.ksp.getIterationNumber())

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        free = np.ones(len(b.array_r), dtype=bool)
        free[self._dirichlet] = False
        local = np.array([np.square(b.array_r[free]).sum()])
        b.getComm().tompi4py().Allreduce(MPI.IN_PLACE, local, op=MPI.SUM)
        eta = self._next_eta(math.sqrt(local[0]))
        t0 = time.perf_counter()
        self.ksp.solve(b, x)
        reason = self.ksp.getConvergedReason()
        its = int(self.ksp.getIterationNumber())
        b_norm = b.norm()
        retried = reason == PETSc.KSP.ConvergedReason.DIVERGED_MAX_IT and not \
            self._acceptable(self.ksp.getResidualNorm(), b_norm)
        if retried:  # the KSP's decision: the same on every rank
            its += self._continue(b, x)
            reason = self.ksp.getConvergedReason()
        self.krylov_s += time.perf_counter() - t0
        x.array[self._dirichlet] = b.array_r[self._dirichlet]  # identity rows: dw_D = R_D
        return self._record(reason, eta, b_norm, its, retried)

    def destroy(self) -> None:
        for obj in (self.ksp, self.is_u, self.is_c, self._near_null, *self._modes):
            obj.destroy()


def iterative_solve(A: PETSc.Mat, W: dolfinx.fem.FunctionSpace, pairs: np.ndarray | None,
                    dirichlet: np.ndarray, prefix: str, petsc_options: dict | None = None):
    """The iterative linear solve of Newton (``linear_solver = "iterative"``): a
    :class:`FieldSplitSolve` for a mixed space with cell-wise (p, J) (Q1/P0/P0), unless the
    PETSc options ask ``pc_type = "gamg"`` (then an :class:`IterativeSolve`: GAMG on the
    condensed S), and an :class:`IterativeSolve` for a displacement-only space."""
    options = dict(petsc_options or {})
    if pairs is None or options.get("pc_type") == "gamg":
        return IterativeSolve(A, W, pairs, dirichlet, prefix, options)
    return FieldSplitSolve(A, W, pairs, dirichlet, prefix, options)


def iterative_possible(W: dolfinx.fem.FunctionSpace, pairs: np.ndarray | None,
                       linear_system: str) -> bool:
    """An :class:`IterativeSolve` can be made for W (the same answer on every rank): the
    condensed linear system, and a displacement-only space or a mixed one whose cell-wise
    (p, J) pairs are condensed (``pairs``)."""
    ok = linear_system == "condensed" and displacement_dofs(W) is not None and (
        pairs is not None or W.num_sub_spaces == 0 or W.dofmap.index_map_bs > 1)
    comm = W.mesh.comm
    if comm.size > 1:
        ok = bool(comm.allreduce(int(ok), op=MPI.MIN))
    return ok
