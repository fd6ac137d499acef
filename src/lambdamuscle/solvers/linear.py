"""The linear solves of Newton's method, K dw = R, with a PETSc KSP (the user's options;
by default a MUMPS LU).

:class:`FullSolve`: the KSP on K itself.

:class:`ReducedSolve` (``NewtonOptions.linear_system = "free"`` or ``"condensed"``): the KSP on a
smaller matrix S, with the same dw to round-off. ``linear_system = "condensed"`` (the
default) drops the Dirichlet dofs and condenses the cell-wise fields out; ``"free"`` only
drops the Dirichlet dofs.

- **Dirichlet dofs** are dropped. Their rows of K are identity rows and their columns are
  zero (DOLFINx's assembly with boundary conditions), so dw_D = R_D, and the free rows do not
  involve dw_D. Kept in K, their structurally nonzero couplings still cost fill: MUMPS orders
  and factorises the pattern, zeros included.
- **Cell-wise fields are condensed out** (static condensation) where the space has them: the
  pressure and dilatation of the Q1/P0/P0 hexahedron, both DG0, one (p_e, J_e) pair a cell.
  With r the remaining free dofs and c the pairs,

      [K_rr K_rc] [dw_r]   [R_r]       S dw_r = R_r - K_rc D^-1 R_c,  S = K_rr - K_rc D^-1 K_cr,
      [K_cr K_cc] [dw_c] = [R_c]  <=>  dw_c = D^-1 (R_c - K_cr dw_r),  D = K_cc.

  D is block diagonal, one 2 x 2 block a cell (the p and J of a cell couple only with each
  other), so D^-1 is exact and cheap. This is block Gaussian elimination in an order a direct
  solver could have chosen too.

**Symmetric factorisation** (``symmetric = "auto"``, the default): where the KSP is a MUMPS
LU (the default options) and the matrix M to factorise (K or S) is symmetric, it is
factorised symmetrically instead, as ``factorisation`` says (:class:`FactorChoice`):

- ``"auto"`` (the default): as symmetric positive definite, MUMPS's SYM = 1 (M flagged SPD,
  ``pc_type = cholesky``: LDL^T without pivoting, no pivot search, no delayed pivots). Where
  that fails (INFOG(1) < 0: a null pivot), the same M is factorised again as symmetric
  indefinite, SYM = 2 (LDL^T with 1 x 1 and 2 x 2 pivots), and that factor is used. Where
  it completes with negative pivots (INFOG(12) > 0: M is not SPD, e.g. at a Newton iterate
  far from equilibrium, past a limit point, a muscle instability), the factor is kept (an
  LDL^T without pivoting is exact while its pivots stay away from zero), and each solve
  with it is checked: ||M x - b|| <= ``SOLVE_RTOL`` ||b||, else M is factorised as SYM = 2
  and the solve redone. The decisions use MUMPS's global figures and collective norms, the
  same on all ranks; ``FactorChoice.fallbacks`` counts the SYM = 2 factorisations (Newton's
  ``NewtonResult.spd_fallbacks``). The condensed S of a stable hyperelastic problem, and
  of a dynamic one (the mass term adds M / (beta dt^2)), is SPD. On the cube the first
  iterate of a step (the boundary displacement applied to the last state) has an
  indefinite S (1-9 negative pivots on cube-10), whose unpivoted solves have the pivoted
  ones' residual (2e-12 against 3e-12) and agree with them to 2e-11;
- ``"ldlt"``: SYM = 2 always (symmetric indefinite);
- ``"cholesky"``: SYM = 1 always; a non-positive pivot fails the factorisation (a failed
  Newton iteration);
- ``"lu"``: LU whatever M is.

LDL^T has about half the factor's entries, memory and flops of LU. The symmetry test, at
every factorisation: ||M x - M^T x|| <= 1e-10 ||M x|| for a fixed x with entries sin(1 +
0.7 i) (two products; a non-symmetric M passes with probability zero). The tangents of the
hyperelastic laws, inertia and Rayleigh damping, and of the DFM and Hill laws (their stress
depends on the fibre stretch and its rate, both functions of u: the second variation of
a function stays symmetric) are symmetric to round-off (4e-16 on the cube and the face); a
tangent that is not (a follower load, a force-velocity term of another form) falls back to
LU at that factorisation. ``symmetric = "off"`` keeps the user's preconditioner as given
(``factorisation`` is then not used).

**The symbolic factorisation is done once.** PETSc redoes MUMPS's analysis (ordering,
symbolic factorisation) only when the operator's nonzero state changes (a new Mat, or new
nonzeros inserted); Newton's S keeps its Mat and its pattern across iterations and steps
(the kept sub-matrices, or the assembly-formed S filled by value), so every factorisation
after the first is numeric only (PETSc's log: MatCholFctrSym once, MatCholFctrNum at each;
``tests/solvers/test_factorisation.py``). The SYM = 1 and SYM = 2 factors are two KSPs on
the same M with their own analyses, each made once.

**PARDISO** (``direct_solver = "pardiso"``, one rank): the factorisation is MKL PARDISO's
instead of MUMPS's (:class:`~lambdamuscle.solvers.pardiso.PardisoFactor`, chosen by
:func:`factor_choice`), with the same ``factorisation`` choices mapped to its matrix types
and the same S (or K); the PETSc options must be a direct factorisation (``ksp_type =
"preonly"``, ``pc_type`` lu or cholesky), which PARDISO replaces. On several ranks MUMPS
factorises, and the reason is reported (``report``, else a warning on rank 0).

``benchmarks/linear_system.py`` compares the three on the same tangent (figures in
benchmarks/README.md).

Per factorisation, the blocks are copied out of K into matrices kept from the last time
(``MatCreateSubMatrix`` with reuse), D^-1 is computed from K_cc's blocks, and S = K_rr -
K_rc D^-1 K_cr is formed in K_rr's storage with a kept triple product (its pattern lies inside
K_rr's: both couple the dofs of a cell; when they are equal, as on the cube, the subtraction is
one pass over the values). Per solve there are two products with the thin blocks and the
scatters, besides the back-substitution with S.

Where the tangent is assembled by the compiled cell loop (``fem.matrix_assembly``: one cell
integral, the cell-wise pairs at the same element positions in every cell), S comes formed
instead, in the same pass as K: each cell's element matrix less A_uc D_e^-1 A_cu, added at
S's rows and columns (``CondensedS``; on several ranks through the COO interface). Then only
the thin blocks K_rc, K_cr, K_cc are copied out (the solves need them) and there is no K_rr
copy, triple product or T. The first factorisation forms S both ways and keeps the formed one
only when they agree (1e-10 in the max-row-sum norm).
"""

from __future__ import annotations

import time

import numpy as np

from lambdamuscle._dolfinx import PETSc, dolfinx
from lambdamuscle.solvers.collective import any_rank, min_over_ranks
from lambdamuscle.solvers.pardiso import (
    DIRECT_SOLVERS,
    PardisoError,
    PardisoFactor,
    choose_direct_solver,
)
from lambdamuscle.solvers.solve_check import (  # noqa: F401 (SOLVE_RTOL: this module's API too)
    SOLVE_RTOL,
    residual_norms,
    solve_accepted,
)

LINEAR_SYSTEMS = ("condensed", "free", "full")

#: MUMPS's INFOG(1) error codes (MUMPS 5 user's guide, sec. 8)
MUMPS_ERRORS = {
    -5: "out of memory in the analysis", -6: "the matrix is structurally singular",
    -7: "out of memory", -8: "the work array is too small (raise mat_mumps_icntl_14)",
    -9: "the work array is too small (raise mat_mumps_icntl_14)",
    -10: "the matrix is numerically singular", -13: "a memory allocation failed",
    -14: "the work array is too small (raise mat_mumps_icntl_14)",
    -16: "the order N is out of range", -17: "the send buffer is too small (raise "
    "mat_mumps_icntl_14)", -20: "the receive buffer is too small (raise mat_mumps_icntl_14)",
    -40: "the matrix is not positive definite (a Cholesky factorisation)",
}


def ksp_reason_name(reason: int) -> str:
    """KSP converged reason as PETSc names it (e.g. -11: DIVERGED_PC_FAILED)."""
    names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items()
             if not k.startswith("_") and isinstance(v, int)}
    return names.get(int(reason), str(reason))


def null_pivots(A: PETSc.Mat) -> int | None:
    """The rank deficiency of A as MUMPS sees it: the null pivots of an LU factorisation
    with null-pivot detection (ICNTL(24) = 1; INFOG(28)). None when MUMPS cannot tell.
    Collective; costs one factorisation (run only to explain a failure)."""
    ksp = PETSc.KSP().create(A.getComm())
    try:
        ksp.setOperators(A)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        pc.setFactorSetUpSolverType()
        F = pc.getFactorMatrix()
        F.setMumpsIcntl(24, 1)
        ksp.setUp()
        pc.setUp()
        if F.getMumpsInfog(1) < 0:
            return None
        return int(F.getMumpsInfog(28))
    except PETSc.Error:
        return None
    finally:
        ksp.destroy()


def diagnose_failure(ksp: PETSc.KSP, rank: bool = False) -> str:
    """What the factorisation of ``ksp``'s operator reports (MUMPS's error code and, for a
    numerically singular matrix, its rank deficiency), or '' when it reports nothing.
    ``rank``: count the null pivots even when MUMPS reported no error (a solve that gave a
    non-finite update)."""
    if isinstance(ksp, PardisoFactor):  # (no PETSc factor: PARDISO's own account)
        return ksp.diagnosis()
    raised = False
    try:
        pc = ksp.getPC()
        if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
            failed = pc.getFailedReason()
            return f"preconditioner failure reason {failed}" if failed else ""
        F = pc.getFactorMatrix()
        info = int(F.getMumpsInfog(1))
        info2 = int(F.getMumpsInfog(2))
        A = ksp.getOperators()[0]
    except PETSc.Error:
        raised = True
    # null_pivots below is a collective factorisation: all ranks go there, or none
    if any_rank(ksp.getComm(), raised):
        return ""
    if info >= 0:
        n = null_pivots(A) if rank else None
        return f"rank deficiency {n} of {A.getSize()[0]} (null pivots)" if n else ""
    text = f"MUMPS INFOG(1) = {info}, INFOG(2) = {info2}: " + \
        MUMPS_ERRORS.get(info, "see the MUMPS user's guide")
    if info in (-6, -10):
        n = null_pivots(A)
        if n is not None:
            text += f"; rank deficiency {n} of {A.getSize()[0]} (null pivots)"
    return text


SYMMETRIC_MODES = ("auto", "off")
#: NewtonOptions.factorisation: what a symmetric matrix is factorised with (module docstring)
FACTORISATIONS = ("auto", "cholesky", "ldlt", "lu")
#: ||M x - M^T x|| <= SYMMETRY_RTOL ||M x||: symmetric for the factorisation
SYMMETRY_RTOL = 1e-10


def asymmetry(M: PETSc.Mat) -> float:
    """||M x - M^T x|| / ||M x|| for x_i = sin(1 + 0.7 i) (global index i): 0 for a
    symmetric M, round-off (~1e-16) for one assembled symmetric; collective."""
    x = M.createVecRight()
    r0, r1 = x.getOwnershipRange()
    x.array[:] = np.sin(1.0 + 0.7 * np.arange(r0, r1))
    y, z = M.createVecLeft(), M.createVecLeft()
    try:
        M.mult(x, y)
        M.multTranspose(x, z)
        ny = y.norm()
        z.axpy(-1.0, y)
        return z.norm() / ny if ny > 0.0 else 0.0
    finally:
        for v in (x, y, z):
            v.destroy()


def _mumps_factor(ksp: PETSc.KSP) -> PETSc.Mat | None:
    pc = ksp.getPC()
    if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
        return None
    return pc.getFactorMatrix()


def _set_up(ksp: PETSc.KSP) -> tuple[int, int]:
    """Factorise (``ksp.setUp``) and return MUMPS's (INFOG(1), INFOG(12)): the error code
    and the number of negative pivots, the same on every rank (MUMPS's global figures);
    (0, 0) for another preconditioner. PETSc.Error when PETSc raises."""
    ksp.setUp()
    ksp.getPC().setUp()
    F = _mumps_factor(ksp)
    if F is None:
        return 0, 0
    return int(F.getMumpsInfog(1)), int(F.getMumpsInfog(12))


class FactorChoice:
    """The factorisation of a direct solve (MUMPS), chosen at each one from the symmetry of
    the matrix M and ``factorisation`` (module docstring):

    - M not symmetric: LU;
    - ``"auto"``: SYM = 1 (LDL^T without pivoting); a failed one (INFOG(1) < 0) is
      replaced by LDL^T with pivoting (SYM = 2); one with negative pivots is kept and its
      solves are checked (:meth:`solve`), SYM = 2 where a check fails (``fallbacks``
      counts the SYM = 2 factorisations);
    - ``"cholesky"``: SYM = 1 only; a non-positive pivot fails the factorisation
      (PETSc.Error, which Newton handles as a failed iteration);
    - ``"ldlt"``: SYM = 2 (symmetric indefinite, 2 x 2 pivots);
    - ``"lu"``: LU whatever M is.

    The SYM = 1 and SYM = 2 factors are two KSPs on the same M, made once, each with its
    own symbolic analysis, which PETSc keeps while M's nonzero pattern stays the same: a
    fallback, and the return to Cholesky at the next factorisation, cost no new analysis.
    ``ksp`` is the KSP of the last factorisation (the one to solve with); ``used`` names
    its kind ("lu", "ldlt", "cholesky"), ``negative_pivots`` its INFOG(12) (for LDL^T with
    pivoting: the number of negative eigenvalues of M, its inertia)."""

    def __init__(self, ksp: PETSc.KSP, mode: str = "auto", factorisation: str = "auto",
                 prefix: str | None = None):
        if mode not in SYMMETRIC_MODES:
            raise ValueError(f"symmetric = {mode!r}: allowed {', '.join(SYMMETRIC_MODES)}")
        if factorisation not in FACTORISATIONS:
            raise ValueError(f"factorisation = {factorisation!r}: allowed "
                             f"{', '.join(FACTORISATIONS)}")
        pc = ksp.getPC()
        kind = pc.getType()
        solver = pc.getFactorSolverType() if kind in ("lu", "cholesky") else None
        self.ksp = ksp
        self._primary = ksp
        self._prefix = prefix
        self.factorisation = factorisation
        #: the KSP is a MUMPS LU the choice may turn into a symmetric factorisation
        self.active = mode == "auto" and kind == "lu" and solver == "mumps" \
            and factorisation != "lu"
        self.used = "ldlt" if kind == "cholesky" else ("lu" if solver else "")
        self.asymmetry: float | None = None
        self.negative_pivots: int | None = None
        #: factorisations where Cholesky met a non-positive pivot and LDL^T was used
        self.fallbacks = 0
        #: factorisations whose (unpivoted) factor had negative pivots: M not SPD
        self.indefinite = 0
        self._ldlt: PETSc.KSP | None = None
        self._operators: dict[int, int] = {}  # id(KSP) -> the handle of the M it was given
        self._M: PETSc.Mat | None = None
        self._verify = False  # the solves check their residual (solve)
        self._root_set = 0  # the handle of the SYM = 1 factor given ICNTL(13) = 1

    @property
    def symmetric(self) -> bool:
        """The last factorisation was a symmetric one (Cholesky or LDL^T)."""
        return self.used in ("cholesky", "ldlt")

    def _prepare(self, ksp: PETSc.KSP, M: PETSc.Mat, kind: str, spd: bool) -> None:
        """``ksp`` set to factorise M as ``kind``; the factor's SYM is fixed when PETSc makes
        it (MatGetFactor reads M's SPD flag), so the flag is set before each setUp."""
        pc = ksp.getPC()
        if pc.getType() != kind:
            pc.setType(kind)
            pc.setFactorSolverType("mumps")
        if self._operators.get(id(ksp)) != M.handle:
            ksp.setOperators(M)
            self._operators[id(ksp)] = M.handle
        M.setOption(PETSc.Mat.Option.SYMMETRIC, kind == "cholesky")
        if kind == "cholesky":
            M.setOption(PETSc.Mat.Option.SPD, spd)
        if spd and M.getComm().getSize() > 1:
            self._sequential_root(ksp)

    def _sequential_root(self, ksp: PETSc.KSP) -> None:
        """ICNTL(13) = 1 for a SYM = 1 factor on several ranks (unless the options set it):
        there MUMPS factorises the root front by ScaLAPACK's Cholesky, which stops at the
        first negative pivot (INFOG(1) = -40), where its own LDL^T (one rank, or the root on
        one process) completes and counts them. Set on the factor before its analysis."""
        pc = ksp.getPC()
        key = (self._prefix or "") + "mat_mumps_icntl_13"
        if PETSc.Options().hasName(key):
            return
        pc.setFactorSetUpSolverType()  # makes the factor (with M's SPD flag) if not yet
        F = pc.getFactorMatrix()
        if self._root_set != F.handle:
            F.setMumpsIcntl(13, 1)
            self._root_set = F.handle

    def _ldlt_ksp(self, M: PETSc.Mat) -> PETSc.KSP:
        """The second KSP (LDL^T with pivoting), with the user's MUMPS options."""
        if self._ldlt is None:
            self._ldlt = _new_ksp(M.getComm(), self._prefix or "")
            self._ldlt.getPC().setType("cholesky")
            self._ldlt.getPC().setFactorSolverType("mumps")
        return self._ldlt

    def factorise(self, M: PETSc.Mat) -> None:
        """Factorise M (the operator of ``ksp``) as chosen; PETSc.Error on every rank when
        the factorisation fails."""
        self._verify = False
        if not self.active:
            _set_up(self.ksp)
            return
        self.asymmetry = asymmetry(M)
        if self.asymmetry > SYMMETRY_RTOL:
            self._prepare(self._primary, M, "lu", False)
            self.ksp, self.used = self._primary, "lu"
            info, self.negative_pivots = _set_up(self._primary)
            if info < 0:
                self._discard(self._primary)
            return
        spd = self.factorisation in ("auto", "cholesky")
        self._prepare(self._primary, M, "cholesky", spd)
        self.ksp = self._primary
        self.used = "cholesky" if spd else "ldlt"
        if self.factorisation != "auto":
            info, self.negative_pivots = _set_up(self._primary)
            if info < 0:
                self._discard(self._primary)
            if spd and (info < 0 or self.negative_pivots > 0):
                raise PETSc.Error(71)  # (MUMPS's global figures: the same on every rank)
            return
        info, self.negative_pivots = self._attempt(self._primary)
        self._M = M
        # an SPD factor is backward stable; one with negative pivots (no pivoting) has its
        # solves checked (solve); a failed one is replaced now
        self._verify = info >= 0 and self.negative_pivots > 0
        self.indefinite += int(self._verify)
        if info < 0:
            self._discard(self._primary)
            self._fall_back()

    def _discard(self, ksp: PETSc.KSP) -> None:
        """Drop ``ksp``'s failed factor: PETSc skips every later numeric factorisation of a
        MUMPS factor whose INFOG(1) < 0 (seen: one failure made all later ones fail), so
        the next factorisation makes a fresh one, with its analysis."""
        ksp.reset()
        self._operators.pop(id(ksp), None)
        ksp.getPC().setFactorSolverType("mumps")

    def _fall_back(self) -> None:
        """M factorised again as LDL^T with pivoting (SYM = 2), which is used from now on
        until the next factorisation."""
        M = self._M
        ldlt = self._ldlt_ksp(M)
        self._prepare(ldlt, M, "cholesky", False)
        self.fallbacks += 1
        self._verify = False
        self.ksp, self.used = ldlt, "ldlt"
        info, self.negative_pivots = _set_up(ldlt)
        if info < 0:
            self._discard(ldlt)

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        """x = M^-1 b with the last factorisation; the KSP's converged reason. A solve with
        an SPD factor that met negative pivots is checked: ||M x - b|| <= SOLVE_RTOL ||b||
        (MUMPS's unpivoted LDL^T of an indefinite M is exact where its pivots stay away from
        zero, else the growth of its entries shows as a large residual); where that fails,
        M is factorised as LDL^T with pivoting and the solve is redone (a fallback)."""
        self.ksp.solve(b, x)
        reason = self.ksp.getConvergedReason()
        if not self._verify:
            return reason
        nr, nb = residual_norms(self._M, x, b)
        if reason >= 0 and solve_accepted(nr, nb):
            return reason
        self._fall_back()
        self.ksp.solve(b, x)
        return self.ksp.getConvergedReason()

    def _attempt(self, ksp: PETSc.KSP) -> tuple[int, int]:
        """_set_up with PETSc's errors decided on every rank together: (INFOG(1), INFOG(12)),
        or (-1, 0) when PETSc raised on some rank."""
        try:
            out, raised = _set_up(ksp), False
        except PETSc.Error:
            out, raised = (-1, 0), True
        if any_rank(ksp.getComm(), raised):
            return -1, 0
        return out

    def destroy(self) -> None:
        """Both KSPs (the primary one too)."""
        for ksp in (self._primary, self._ldlt):
            if ksp is not None:
                ksp.destroy()
        self._ldlt = None


#: the PETSc options of a direct solve that PARDISO can stand in for (a factorisation
#: applied once)
PARDISO_PC_TYPES = ("lu", "cholesky")


def _pardiso_options_ok(prefix: str) -> None:
    """``direct_solver = "pardiso"`` replaces the KSP's factorisation: the options under
    ``prefix`` must describe one (ksp_type preonly, pc_type lu or cholesky); ValueError
    naming the option otherwise. (Reading them marks them used.)"""
    opts = PETSc.Options()
    ksp_type = opts.getString(prefix + "ksp_type", "preonly")
    pc_type = opts.getString(prefix + "pc_type", "lu")
    opts.getString(prefix + "pc_factor_mat_solver_type", "")
    if ksp_type != "preonly" or pc_type not in PARDISO_PC_TYPES:
        raise ValueError(
            f"direct_solver = 'pardiso' replaces a direct factorisation (petsc_options "
            f"ksp_type = 'preonly', pc_type = 'lu' or 'cholesky'); these petsc_options give "
            f"ksp_type = {ksp_type!r}, pc_type = {pc_type!r}: use direct_solver = 'mumps' "
            "with them")


def factor_choice(comm, prefix: str, symmetric: str, factorisation: str,
                  direct_solver: str = "mumps", operator: PETSc.Mat | None = None,
                  report=None) -> FactorChoice | PardisoFactor:
    """The factorisation of a direct solve: :class:`FactorChoice` (MUMPS through a KSP with
    the options under ``prefix``) or, with ``direct_solver = "pardiso"`` on one rank,
    :class:`~lambdamuscle.solvers.pardiso.PardisoFactor` (on several ranks MUMPS, the reason
    said through ``report``, else as a warning on rank 0)."""
    if direct_solver not in DIRECT_SOLVERS:
        raise ValueError(f"direct_solver = {direct_solver!r}: allowed "
                         f"{', '.join(DIRECT_SOLVERS)}")
    if direct_solver == "pardiso":
        _pardiso_options_ok(prefix)

        def say(text: str) -> None:
            if comm.getRank() != 0:
                return
            if report is not None:
                report(text)
            else:
                import warnings

                warnings.warn(text, RuntimeWarning, stacklevel=4)

        if choose_direct_solver(direct_solver, comm.getSize(), say) == "pardiso":
            return PardisoFactor(comm, factorisation, symmetric)
    return FactorChoice(_new_ksp(comm, prefix, operator), symmetric, factorisation, prefix)


def _new_ksp(comm, prefix: str, operator: PETSc.Mat | None = None) -> PETSc.KSP:
    """A KSP with the options under ``prefix`` (read now, so none is left unused)."""
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setFromOptions()
    if operator is not None:
        ksp.setOperators(operator)
    return ksp


class FullSolve:
    """K dw = R with one KSP on K (``prefix`` carries the PETSc options)."""

    condensed = False

    def __init__(self, A: PETSc.Mat, prefix: str, symmetric: str = "auto",
                 factorisation: str = "auto", direct_solver: str = "mumps", report=None):
        self.A = A
        #: what failed in the last factorise() (PARDISO's error), '' when nothing
        self.failure_stage = ""
        self.factor_choice = factor_choice(A.getComm(), prefix, symmetric, factorisation,
                                           direct_solver, A, report)

    @property
    def ksp(self) -> PETSc.KSP:
        """The KSP of the last factorisation (FactorChoice.ksp)."""
        return self.factor_choice.ksp

    @property
    def operator(self) -> PETSc.Mat:
        return self.A

    def factorise(self) -> None:
        """Set the KSP up on the current K (a direct solver factorises it); PETSc.Error
        when that fails."""
        self.failure_stage = ""
        try:
            self.factor_choice.factorise(self.A)
        except PardisoError as exc:
            self.failure_stage = str(exc)
            raise

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        return self.factor_choice.solve(b, x)

    def destroy(self) -> None:
        self.factor_choice.destroy()


def cellwise_pairs(W: dolfinx.fem.FunctionSpace) -> np.ndarray | None:
    """Owned local dofs (n_cells, 2) of the p, J fields of a mixed (u, p, J) space whose p and
    J are one dof a cell (DG0), cell by cell; None for any other space."""
    if W.num_sub_spaces != 3 or W.dofmap.index_map_bs != 1:
        return None
    mesh = W.mesh
    n_cells = mesh.topology.index_map(mesh.topology.dim).size_local
    n_owned = W.dofmap.index_map.size_local
    cols = []
    for i in (1, 2):
        sub = W.sub(i)
        el = sub.element.basix_element
        if sub.num_sub_spaces or not el.discontinuous or el.degree != 0 or el.dim != 1:
            return None
        dofs = np.asarray(sub.dofmap.list)[:n_cells, 0]
        cols.append(dofs)
    pairs = np.column_stack(cols).astype(np.int64)
    u_dofs = np.asarray(W.sub(0).collapse()[1]).ravel()
    n_u_owned = int(np.count_nonzero(u_dofs < n_owned))
    # the pairs are all of the owned cell-wise dofs, each once: they make up the whole of K_cc
    if np.any(pairs >= n_owned) or len(np.unique(pairs)) != pairs.size \
            or pairs.size != n_owned - n_u_owned:
        return None
    return pairs


class ReducedSolve:
    """K dw = R on the free dofs, with the cell-wise fields condensed out (module
    docstring). ``pairs``: the owned cell-wise (p, J) dof pairs, or None to keep every field
    in S; ``dirichlet``: the owned Dirichlet dofs (local indices)."""

    def __init__(self, A: PETSc.Mat, n_owned: int, pairs: np.ndarray | None,
                 dirichlet: np.ndarray, prefix: str, symmetric: str = "auto",
                 factorisation: str = "auto", direct_solver: str = "mumps", report=None):
        comm = A.getComm()
        self.A = A
        start = A.getOwnershipRange()[0]
        kind = np.zeros(n_owned, dtype=np.int8)  # 0: kept in S, 1: cell-wise, 2: Dirichlet
        if pairs is not None:
            kind[pairs.ravel()] = 1
        kind[dirichlet] = 2

        def index_set(local):
            return PETSc.IS().createGeneral((np.asarray(local) + start).astype(PETSc.IntType),
                                            comm=comm)

        self.condensed = pairs is not None
        self.is_r = index_set(np.flatnonzero(kind == 0))
        self.is_d = index_set(np.asarray(dirichlet))
        self.is_c = index_set(pairs.ravel()) if self.condensed else None
        self._n_pairs = 0 if pairs is None else len(pairs)
        self.S = self.Krc = self.Kcr = self.Kcc = None
        self.Dinv = self.T = None
        #: where the last factorise() failed, when it failed before the factorisation
        self.failure_stage = ""
        # its operator S is set at the first factorisation
        self.factor_choice = factor_choice(comm, prefix, symmetric, factorisation,
                                           direct_solver, report=report)
        self._operator_set = False  # (not S is None: a first factorise may fail after S is made)
        self._axpy_structure = None
        #: seconds the last factorise() took to form S (blocks, D^-1, the triple product)
        self.last_reduction_s = 0.0
        # sub-vectors and scatters (_r, _c, _d: (vector, scatter) or None), made at the first
        # solve; _work: vectors for the intermediate results
        self._r = self._c = self._d = None
        self._work: list[PETSc.Vec] = []

    @property
    def ksp(self) -> PETSc.KSP:
        """The KSP of the last factorisation (FactorChoice.ksp)."""
        return self.factor_choice.ksp

    @property
    def operator(self) -> PETSc.Mat | None:
        """The matrix the KSP factorises (S; None before the first factorisation)."""
        return self.S

    def _take_blocks(self) -> None:
        """The blocks out of K: K_rr (made S by _subtract_product), K_rc, K_cr, K_cc; all
        but K_rr while ``_s_formed`` (S formed in the assembly, _direct_s)."""
        A = self.A

        def take(rows, cols, old):
            return A.createSubMatrix(rows, cols, submat=old)

        if not getattr(self, "_s_formed", False):
            copy = getattr(self, "_S_copy", None)
            self._S_copy = take(self.is_r, self.is_r, copy if copy is not None else self.S)
            self.S = self._S_copy  # K_rr, made S below
        if self.condensed:
            self.Krc = take(self.is_r, self.is_c, self.Krc)
            self.Kcr = take(self.is_c, self.is_r, self.Kcr)
            self.Kcc = take(self.is_c, self.is_c, self.Kcc)

    def _direct_s(self):
        """S formed cell by cell in the pass that assembled K (the tangent's cell loop:
        ``fem.matrix_assembly.CondensedS``) when it belongs to K's present values, else None
        (then S is formed from K's blocks). At the first factorisation the tangent's
        assembler is asked for it and forms it at the present K; it is compared with the
        blocks' S there (before any factor takes memory) and kept only when it agrees to
        1e-10 of the blocks' S in the max-row-sum norm. Every decision here is the same on
        all ranks (collective norms, CondensedS.usable)."""
        target = getattr(self, "_direct", None)
        if target is None:
            self._direct = False
            if not self.condensed:
                return None
            from lambdamuscle.fem.matrix_assembly import ASSEMBLER_ATTRIBUTE

            ref = self.A.getAttr(ASSEMBLER_ATTRIBUTE)  # (on every rank or none)
            asm = ref() if ref is not None else None
            if asm is None:
                return None
            r0 = self.A.getOwnershipRange()[0]
            target = asm.condense(self.is_r.getIndices() - r0, self.is_c.getIndices() - r0)
            if target is None or not asm.refill_condensed():
                if target is not None:
                    asm.drop_condensed()
                return None
            self._s_formed = False  # the blocks' S, to compare with
            try:
                self._take_blocks()
                self._blocks_s()
            except PETSc.Error:  # (raised on every rank alike, as from factorise)
                asm.drop_condensed()
                raise
            diff = target.S.copy()  # (its pattern holds the blocks' S)
            diff.axpy(-1.0, self.S, structure=self._copy_structure())
            same = diff.norm(PETSc.NormType.INFINITY) <= 1e-10 * self.S.norm(
                PETSc.NormType.INFINITY)
            diff.destroy()
            if not same:
                asm.drop_condensed()
                return None
            for obj in (self.T, self._S_copy):  # not needed while S comes formed
                obj.destroy()
            self.T = self._S_copy = self._axpy_structure = None
            self._direct = target
        if target is False or not target.current(self.A):  # (the same on every rank)
            return None
        return target

    def _blocks_s(self) -> None:
        """S = K_rr - K_rc D^-1 K_cr from the blocks just taken (D^-1, the kept triple
        product, the subtraction); PETSc.Error on every rank when it fails on one."""
        self._invert_cell_blocks()
        self.T = self.Krc.matMatMult(self.Dinv, self.Kcr, result=self.T)
        if self._axpy_structure is None:
            self._axpy_structure = self._pattern_relation()
        code = 0
        try:
            self._subtract_product()
        except PETSc.Error as exc:  # local work: decided on all ranks before the next
            code = int(exc.ierr) or 1  # collective (the symmetry test's products)
        code = -min_over_ranks(self.A.getComm(), -code)
        if code:
            self.failure_stage = f"forming S = K_rr - K_rc D^-1 K_cr (PETSc error {code})"
            raise PETSc.Error(code)

    def _copy_structure(self):
        """SUBSET_NONZERO_PATTERN on one rank, else DIFFERENT (see _pattern_relation)."""
        S = PETSc.Mat.Structure
        return S.SUBSET_NONZERO_PATTERN if self.A.getComm().getSize() == 1 \
            else S.DIFFERENT_NONZERO_PATTERN

    def _pattern_relation(self):
        """SAME_NONZERO_PATTERN on one rank when T's (row, column) pattern equals K_rr's (the
        axpy is then one pass over the values), else SUBSET_NONZERO_PATTERN (T's lies inside
        K_rr's). On several ranks always SUBSET: equal (row, global column) patterns do not
        make the off-diagonal blocks' column maps equal (on the refined face, on one rank,
        K_rr's off-diagonal block has 3024 columns, K_rr - T assembled on its own pattern
        3021: K_rr keeps off-process columns without entries), and PETSc's SAME path, which
        adds the blocks as they are stored, failed on that rank alone (error 60)."""
        S = PETSc.Mat.Structure
        if self.A.getComm().getSize() > 1:
            return S.SUBSET_NONZERO_PATTERN
        pi, pj, _ = self.S.getValuesCSR()
        ti, tj, _ = self.T.getValuesCSR()
        same = len(pj) == len(tj) and np.array_equal(pi, ti) and np.array_equal(pj, tj)
        return S.SAME_NONZERO_PATTERN if same else S.SUBSET_NONZERO_PATTERN

    def _invert_cell_blocks(self) -> None:
        """D^-1 from K_cc's 2 x 2 diagonal blocks (rows 2k, 2k + 1: the p, J of cell k)."""
        Kcc = self.Kcc
        r0 = Kcc.getOwnershipRange()[0]
        indptr, cols, vals = Kcc.getValuesCSR()
        rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
        cols = np.asarray(cols) - r0
        comm = Kcc.getComm()
        # both checks are decided on all ranks together: a rank that gave up alone would
        # leave the others waiting in the triple product (solvers/collective.py)
        if any_rank(comm, np.any(cols // 2 != rows // 2)):
            raise PETSc.Error(62)  # coupling between cells: not cell-wise
        blocks = np.zeros((self._n_pairs, 2, 2))
        blocks[rows // 2, rows % 2, cols % 2] = vals
        diag = blocks[:, 0, 0] * blocks[:, 1, 1]
        off = blocks[:, 0, 1] * blocks[:, 1, 0]
        det = diag - off
        # relative to its two terms: p (Pa) and J (1) make the entries differ by ~kappa
        if any_rank(comm, not np.all(np.abs(det) > 1e-13 * (np.abs(diag) + np.abs(off)))):
            raise PETSc.Error(71)  # a singular (or non-finite) cell block
        inv = np.empty_like(blocks)
        inv[:, 0, 0] = blocks[:, 1, 1] / det
        inv[:, 1, 1] = blocks[:, 0, 0] / det
        inv[:, 0, 1] = -blocks[:, 0, 1] / det
        inv[:, 1, 0] = -blocks[:, 1, 0] / det
        if self.Dinv is None:
            base = r0 + 2 * np.arange(self._n_pairs)
            coo_rows = np.column_stack([base, base, base + 1, base + 1]).ravel()
            coo_cols = np.column_stack([base, base + 1, base, base + 1]).ravel()
            D = PETSc.Mat().create(Kcc.getComm())
            D.setSizes(Kcc.getSizes())
            D.setType(PETSc.Mat.Type.AIJ)
            D.setPreallocationCOO(coo_rows.astype(PETSc.IntType),
                                  coo_cols.astype(PETSc.IntType))
            self.Dinv = D
        self.Dinv.setValuesCOO(inv.ravel(), addv=PETSc.InsertMode.INSERT_VALUES)

    def _subtract_product(self) -> None:
        """S = K_rr - K_rc D^-1 K_cr in K_rr's storage (its pattern holds the product's)."""
        self.S.axpy(-1.0, self.T, structure=self._axpy_structure)

    def factorise(self) -> None:
        """Form S from the current K and factorise it; PETSc.Error when that fails (on
        every rank when forming S failed on one)."""
        t0 = time.perf_counter()
        self.failure_stage = ""
        direct = self._direct_s()
        self._s_formed = direct is not None
        self._take_blocks()
        if direct is not None:  # S formed in the assembly; D^-1 for the solves
            self.S = direct.S
            self._invert_cell_blocks()
        elif self.condensed:
            self._blocks_s()
        self.last_reduction_s = time.perf_counter() - t0
        if isinstance(self.factor_choice, PardisoFactor):
            try:
                self.factor_choice.factorise(self.S)
            except PardisoError as exc:
                self.failure_stage = str(exc)
                raise
            return
        if not self._operator_set or self.ksp.getOperators()[0].handle != self.S.handle:
            self.ksp.setOperators(self.S)  # (again when S changed from K_rr's copy)
            self._operator_set = True
        self.factor_choice.factorise(self.S)

    def _scatters(self, b: PETSc.Vec) -> None:
        """The sub-vectors and the scatters between them and a full vector, made once."""
        comm = b.getComm()

        def vec(iset):
            return PETSc.Vec().createMPI((iset.getLocalSize(), PETSc.DECIDE), comm=comm)

        def part(iset):
            v = vec(iset)
            return v, PETSc.Scatter().create(b, iset, v, None)

        self._r = part(self.is_r)
        self._d = part(self.is_d) if self.is_d.getSize() else None
        self._c = part(self.is_c) if self.condensed else None
        self._work = [vec(self.is_r)] + ([vec(self.is_c), vec(self.is_c)]
                                         if self.condensed else [])

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        if self._r is None:
            self._scatters(b)
        fwd, rev = PETSc.ScatterMode.FORWARD, PETSc.ScatterMode.REVERSE
        ins = PETSc.InsertMode.INSERT_VALUES
        vr, sr = self._r
        sr.scatter(b, vr, ins, fwd)                 # R_r
        xr = self._work[0]
        if self.condensed:
            vc, sc = self._c
            yc, zc = self._work[1:]
            sc.scatter(b, vc, ins, fwd)             # R_c
            self.Dinv.mult(vc, yc)                  # D^-1 R_c
            self.Krc.mult(yc, xr)
            vr.axpy(-1.0, xr)                       # R_r - K_rc D^-1 R_c
        reason = self.factor_choice.solve(vr, xr)
        sr.scatter(xr, x, ins, rev)
        if self.condensed:
            self.Kcr.mult(xr, zc)                   # K_cr dw_r
            self.Dinv.mult(zc, vc)
            yc.axpy(-1.0, vc)                       # dw_c = D^-1 (R_c - K_cr dw_r)
            sc.scatter(yc, x, ins, rev)
        if self._d is not None:                     # Dirichlet rows are identity rows:
            vd, sd = self._d                        # dw_D = R_D
            sd.scatter(b, vd, ins, fwd)
            sd.scatter(vd, x, ins, rev)
        return reason

    def _vectors(self) -> list:
        parts = [p for p in (self._r, self._c, self._d) if p is not None]
        return [obj for p in parts for obj in p] + self._work

    def destroy(self) -> None:
        copy = getattr(self, "_S_copy", None)  # (S itself may be the assembler's)
        self.factor_choice.destroy()
        for obj in (copy, self.Krc, self.Kcr, self.Kcc, self.Dinv,
                    self.T, self.is_r, self.is_c, self.is_d,
                    *self._vectors()):
            if obj is not None:
                obj.destroy()
