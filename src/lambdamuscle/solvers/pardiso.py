"""An optional direct solver for one-rank runs: Intel MKL's PARDISO (``NewtonOptions.
direct_solver = "pardiso"``; ``pip install 'lambdamuscle[pardiso]'`` brings MKL).

PETSc with MUMPS stays the engine; PARDISO replaces only MUMPS's factorisation of the matrix
M that Newton factorises (the condensed S, or K), where the run has one rank. Measured reason
(benchmarks/README.md, "PARDISO"): on the cube's condensed S the two make nearly the same
fill, and PARDISO's numeric factorisation is the faster in the same process (its supernodal
kernels reach more GFlop/s than MUMPS's).

The binding is ``ctypes`` on MKL's single dynamic library ``mkl_rt`` (its C interface,
LP64: 32-bit indices): ``pardisoinit`` and ``pardiso`` (MKL Developer Reference, "PARDISO -
Parallel Direct Sparse Solver Interface"), phases

- 11: analysis (fill-reducing ordering: METIS nested dissection, ``iparm[1] = 2``; symbolic
  factorisation), once per nonzero pattern and matrix type;
- 22: numeric factorisation, at every factorisation (values only: the CSR's index arrays
  and the map from M's CSR into them are kept);
- 33: solve (forward and back substitution, with iterative refinement where pivots were
  perturbed);
- -1: release of all of MKL's memory for the handle (``destroy``, or when the object is
  freed).

Matrix types (``mtype``) and what :class:`PardisoFactor` does with them, as
:class:`~lambdamuscle.solvers.linear.FactorChoice` does with MUMPS's:

- symmetric M (the same symmetry test as FactorChoice), ``factorisation = "auto"``: real
  symmetric positive definite (``mtype = 2``, Cholesky L L^T, upper triangle given); where
  it meets a non-positive pivot (error -4) M is factorised again as real symmetric
  indefinite (``mtype = -2``: L D L^T with Bunch-Kaufman 1 x 1 and 2 x 2 pivoting inside the
  supernodes, pivots below 1e-8 ||M|| perturbed), and that factor is used (``fallbacks``
  counts them). MKL's L L^T cannot complete with negative pivots (MUMPS's unpivoted SYM = 1
  can), so there is no kept indefinite SPD factor here;
- ``"cholesky"``: ``mtype = 2`` only (a non-positive pivot fails the factorisation);
- ``"ldlt"``: ``mtype = -2`` always; ``negative_pivots`` is its inertia's negative count
  (``iparm[22]``);
- ``"lu"``, a non-symmetric M, or ``symmetric = "off"``: real non-symmetric (``mtype = 11``,
  L U with the whole CSR; scaling and weighted matching computed in the analysis on the first
  matrix's values).

A solve with a factor whose pivots were perturbed (``iparm[13] > 0``) is checked:
||M x - b|| <= ``SOLVE_RTOL`` ||b|| (the same bound as MUMPS's unpivoted solves), else it
fails (KSP reason -11, DIVERGED_PC_FAILED), a failed Newton iteration. A failed analysis or
factorisation (an error code, a non-finite entry of M, which is checked before PARDISO sees
it) raises :class:`PardisoError`, a ``PETSc.Error``: Newton handles it as a failed
iteration, as a MUMPS failure. Only one rank: on several ranks the Newton solver uses MUMPS
and says why (:func:`choose_direct_solver`).

Threads: ``threads`` given to :class:`PardisoFactor`, else ``MKL_NUM_THREADS``, else
``OMP_NUM_THREADS`` (:func:`environment_threads`), else MKL's default (1 on the developers'
2-core AMD machine); set with ``MKL_Domain_Set_Num_Threads`` for PARDISO's domain (the
setting is the process's). ``lambdamuscle bench`` runs its workers with one thread unless
these variables are set (``MKL_NUM_THREADS=2 lambdamuscle bench --case cube-20-pardiso``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import weakref
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import PETSc
from lambdamuscle.solvers.solve_check import SOLVE_RTOL, residual_norms, solve_accepted

__all__ = ["DIRECT_SOLVERS", "ERRORS", "INSTALL_HINT", "MKLNotFoundError", "PardisoError",
           "PardisoFactor", "PardisoHandle", "choose_direct_solver", "environment_threads",
           "find_mkl_rt", "mkl_available", "mkl_version", "pardiso_threads",
           "set_pardiso_threads"]

#: NewtonOptions.direct_solver
DIRECT_SOLVERS = ("mumps", "pardiso")
INSTALL_HINT = "install MKL with: pip install 'lambdamuscle[pardiso]' (or: pip install mkl)"
#: PARDISO's error codes (MKL Developer Reference, pardiso, "error")
ERRORS = {
    -1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem (for a "
        "symmetric positive definite factorisation: a non-positive pivot)",
    -5: "unclassified (internal) error", -6: "reordering failed",
    -7: "diagonal matrix is singular", -8: "32-bit integer overflow problem",
    -9: "not enough memory for OOC", -10: "error opening OOC files",
    -11: "read/write error with OOC files", -12: "pardiso_64 called from 32-bit library",
    -13: "interrupted by the mkl_progress function", -15: "internal error in the reordering",
}
#: the PETSc error a PardisoError carries: PETSC_ERR_LIB, "error in a library called"
PETSC_ERR_LIB = 76
#: error code of a non-finite entry of M, found before PARDISO is called (not MKL's)
NOT_FINITE = -100
MTYPE_SPD, MTYPE_INDEFINITE, MTYPE_NONSYMMETRIC = 2, -2, 11
#: the kinds a factor is reported as (FactorChoice.used): mtype -> name
KIND = {MTYPE_SPD: "cholesky", MTYPE_INDEFINITE: "ldlt", MTYPE_NONSYMMETRIC: "lu"}
#: MKL's thread domain of PARDISO (mkl_service.h: MKL_DOMAIN_PARDISO)
_MKL_DOMAIN_PARDISO = 4
#: the KSP reasons a solve returns: KSP_CONVERGED_ITS, KSP_DIVERGED_PC_FAILED
REASON_OK, REASON_FAILED = 4, -11

_LIB: ctypes.CDLL | None = None


class MKLNotFoundError(ImportError):
    """MKL's mkl_rt library was not found (or not loaded): the message names the extra."""


class PardisoError(PETSc.Error):
    """A PARDISO phase that failed: ``code`` (PARDISO's error, or NOT_FINITE), ``phase``;
    a PETSc.Error, so Newton treats it as a failed factorisation or solve."""

    def __init__(self, code: int, phase: int, detail: str = ""):
        super().__init__(PETSC_ERR_LIB)
        self.code = int(code)
        self.phase = int(phase)
        what = "a non-finite entry in the matrix" if code == NOT_FINITE else \
            ERRORS.get(code, "unknown error")
        self.text = f"PARDISO phase {phase}: error {code}, {what}" + (
            f" ({detail})" if detail else "")

    def __str__(self) -> str:
        return self.text


def _candidates() -> list[str]:
    """Where mkl_rt may be: the environment's lib folder (the PyPI ``mkl`` wheel puts it
    there), the dynamic loader's search (find_library), the plain sonames."""
    out = []
    for root in dict.fromkeys((sys.prefix, sys.base_prefix, os.environ.get("CONDA_PREFIX"))):
        if root:
            lib = Path(root) / "lib"
            out += sorted(str(p) for p in lib.glob("libmkl_rt.so*"))
    found = ctypes.util.find_library("mkl_rt")
    if found:
        out.append(found)
    out += ["libmkl_rt.so.3", "libmkl_rt.so.2", "libmkl_rt.so"]
    return list(dict.fromkeys(out))


def find_mkl_rt() -> str | None:
    """The mkl_rt library PARDISO uses: the first that exists in the environment's lib
    folders, else the one the dynamic loader finds (loaded to tell), or None."""
    for c in _candidates():
        if os.path.sep in c and Path(c).exists():
            return c
    try:
        return _load()._name
    except MKLNotFoundError:
        return None


def _load() -> ctypes.CDLL:
    """mkl_rt, loaded once (RTLD_LOCAL: its BLAS symbols do not replace PETSc's)."""
    global _LIB
    if _LIB is not None:
        return _LIB
    errors = []
    for c in _candidates():
        try:
            lib = ctypes.CDLL(c)
        except OSError as exc:
            errors.append(str(exc))
            continue
        if not hasattr(lib, "pardiso"):
            continue
        pint = ctypes.POINTER(ctypes.c_int32)
        vp = ctypes.c_void_p
        lib.pardiso.restype = None
        lib.pardiso.argtypes = [vp, pint, pint, pint, pint, pint, vp, vp, vp, vp, pint, vp,
                                pint, vp, vp, pint]
        lib.pardisoinit.restype = None
        lib.pardisoinit.argtypes = [vp, pint, vp]
        lib.MKL_Get_Max_Threads.restype = ctypes.c_int
        lib.MKL_Domain_Get_Max_Threads.restype = ctypes.c_int
        lib.MKL_Domain_Get_Max_Threads.argtypes = [ctypes.c_int]
        lib.MKL_Domain_Set_Num_Threads.restype = ctypes.c_int
        lib.MKL_Domain_Set_Num_Threads.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.MKL_Get_Version_String.restype = None
        lib.MKL_Get_Version_String.argtypes = [ctypes.c_char_p, ctypes.c_int]
        _LIB = lib
        return lib
    raise MKLNotFoundError("direct_solver = 'pardiso' needs Intel MKL's mkl_rt library, "
                             f"which was not found; {INSTALL_HINT}"
                             + (f" ({errors[-1]})" if errors else ""))


def mkl_available() -> bool:
    """mkl_rt can be loaded (loads it)."""
    try:
        _load()
        return True
    except MKLNotFoundError:
        return False


def mkl_version() -> str:
    """MKL's version string (loads mkl_rt)."""
    buf = ctypes.create_string_buffer(256)
    _load().MKL_Get_Version_String(buf, 256)
    return buf.value.decode(errors="replace").strip()


def pardiso_threads() -> int:
    """The threads PARDISO will use (MKL's setting for its domain)."""
    return int(_load().MKL_Domain_Get_Max_Threads(_MKL_DOMAIN_PARDISO))


def set_pardiso_threads(n: int) -> None:
    """PARDISO's threads (MKL's PARDISO domain; the rest of MKL keeps its setting)."""
    if int(n) < 1:
        raise ValueError(f"PARDISO threads = {n}: must be >= 1")
    _load().MKL_Domain_Set_Num_Threads(int(n), _MKL_DOMAIN_PARDISO)


def environment_threads() -> int | None:
    """The threads the environment asks for: MKL_NUM_THREADS, else OMP_NUM_THREADS (the first
    number of a list), or None (then MKL's own default, 1 on the developers' machine)."""
    for key in ("MKL_NUM_THREADS", "OMP_NUM_THREADS"):
        text = os.environ.get(key, "").split(",")[0].strip()
        if text.isdigit() and int(text) >= 1:
            return int(text)
    return None


def choose_direct_solver(direct_solver: str, ranks: int, report=None) -> str:
    """The direct solver a run uses: ``direct_solver`` ("mumps" | "pardiso"), except
    "pardiso" on several ranks, which becomes "mumps" with the reason said through
    ``report`` (PARDISO here is the shared-memory solver of one process; MKL's distributed
    cluster PARDISO is not bound). MKLNotFoundError when "pardiso" is asked for on one rank
    without MKL."""
    if direct_solver not in DIRECT_SOLVERS:
        raise ValueError(f"direct_solver = {direct_solver!r}: allowed "
                         f"{', '.join(DIRECT_SOLVERS)}")
    if direct_solver == "mumps":
        return "mumps"
    if ranks > 1:
        if report is not None:
            report(f"direct_solver = 'pardiso' is for runs on one rank; this run has {ranks} "
                   "ranks: MUMPS factorises instead")
        return "mumps"
    _load()
    return "pardiso"


def _release(lib, pt, mtype, n, iparm) -> None:
    """Phase -1 on a handle (weakref.finalize: also when the object is freed)."""
    one = ctypes.c_int32(1)
    err = ctypes.c_int32(0)
    zero = ctypes.c_int32(0)
    dummy = np.zeros(1, dtype=np.int32)
    lib.pardiso(pt.ctypes.data, ctypes.byref(one), ctypes.byref(one),
                ctypes.byref(ctypes.c_int32(mtype)), ctypes.byref(ctypes.c_int32(-1)),
                ctypes.byref(ctypes.c_int32(n)), None, dummy.ctypes.data, dummy.ctypes.data,
                dummy.ctypes.data, ctypes.byref(one), iparm.ctypes.data, ctypes.byref(zero),
                None, None, ctypes.byref(err))


class PardisoHandle:
    """One PARDISO instance: one matrix type, one CSR pattern (``indptr``, ``indices``:
    zero-based, sorted columns; for a symmetric type the upper triangle with every diagonal
    entry), analysed once (:meth:`analyse`), then :meth:`factorise` and :meth:`solve` with
    values in that pattern. ``iparm`` holds MKL's outputs after each phase."""

    def __init__(self, mtype: int, indptr: np.ndarray, indices: np.ndarray):
        self.lib = _load()
        self.mtype = int(mtype)
        self.indptr = np.ascontiguousarray(indptr, dtype=np.int32)
        self.indices = np.ascontiguousarray(indices, dtype=np.int32)
        self.n = len(self.indptr) - 1
        self.pt = np.zeros(64, dtype=np.int64)   # PARDISO's opaque handle
        self.iparm = np.zeros(64, dtype=np.int32)
        self.lib.pardisoinit(self.pt.ctypes.data, ctypes.byref(ctypes.c_int32(self.mtype)),
                             self.iparm.ctypes.data)
        p = self.iparm
        p[0] = 1     # the values below, not all defaults
        p[1] = 2     # METIS nested dissection
        p[5] = 0     # the solution into x, b unchanged
        p[17] = -1   # report the factor's nonzeros (iparm[17])
        p[18] = -1   # report the factorisation's MFlop (iparm[18])
        p[26] = 0    # no matrix checker (the pattern is built here)
        p[27] = 0    # double precision
        p[34] = 1    # zero-based indices
        self._perm = np.zeros(max(self.n, 1), dtype=np.int32)
        self._values: np.ndarray | None = None
        self.analysed = False
        self.factorised = False
        self._finalizer = None

    def _call(self, phase: int, values: np.ndarray | None, b=None, x=None) -> int:
        err = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        msglvl = ctypes.c_int32(0)
        a = values if values is not None else self._values
        self.lib.pardiso(self.pt.ctypes.data, ctypes.byref(one), ctypes.byref(one),
                         ctypes.byref(ctypes.c_int32(self.mtype)),
                         ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(
                             self.n)), a.ctypes.data, self.indptr.ctypes.data,
                         self.indices.ctypes.data, self._perm.ctypes.data,
                         ctypes.byref(one), self.iparm.ctypes.data, ctypes.byref(msglvl),
                         None if b is None else b.ctypes.data,
                         None if x is None else x.ctypes.data, ctypes.byref(err))
        return int(err.value)

    def analyse(self, values: np.ndarray) -> None:
        """Phase 11 (ordering, symbolic factorisation); PardisoError when it fails."""
        self._values = np.ascontiguousarray(values, dtype=np.float64)
        code = self._call(11, self._values)
        if self._finalizer is None:  # MKL's memory goes with the handle
            self._finalizer = weakref.finalize(self, _release, self.lib, self.pt, self.mtype,
                                               self.n, self.iparm)
        if code:
            raise PardisoError(code, 11)
        self.analysed = True

    def factorise(self, values: np.ndarray) -> None:
        """Phase 22 with ``values`` (kept: the solves use them); analysis first if not yet
        made. PardisoError when it fails (the factor is then unusable until the next)."""
        values = np.ascontiguousarray(values, dtype=np.float64)
        self.factorised = False
        if not self.analysed:
            self.analyse(values)
        self._values = values
        code = self._call(22, values)
        if code:
            detail = f"at equation {int(self.iparm[29])}" if code == -4 and \
                self.mtype == MTYPE_SPD else ""
            raise PardisoError(code, 22, detail)
        self.factorised = True

    def free_factor(self) -> None:
        """Phase 0: MKL frees the numeric factor (L and U); the analysis is kept, so the
        next :meth:`factorise` is numeric only."""
        if self.analysed:
            self._call(0, None)
        self.factorised = False

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Phase 33: x = M^-1 b with the last factor; PardisoError when it fails."""
        rhs = np.array(b, dtype=np.float64, copy=True)
        x = np.zeros_like(rhs)
        code = self._call(33, None, rhs, x)
        if code:
            raise PardisoError(code, 33)
        return x

    @property
    def perturbed_pivots(self) -> int:
        return int(self.iparm[13])

    @property
    def refinement_steps(self) -> int:
        return int(self.iparm[6])

    @property
    def inertia(self) -> tuple[int, int]:
        """(positive, negative) eigenvalue counts of a symmetric indefinite factor."""
        return int(self.iparm[21]), int(self.iparm[22])

    @property
    def factor_entries(self) -> int:
        return int(self.iparm[17])

    @property
    def mflop(self) -> int:
        return int(self.iparm[18])

    def memory_kb(self) -> dict:
        """MKL's memory figures (KiB): the analysis' peak, the permanent part and the
        numeric factorisation's (iparm[14..16]); peak = max(analysis, permanent + numeric)."""
        p = self.iparm
        return {"analysis_peak_kb": int(p[14]), "permanent_kb": int(p[15]),
                "factorisation_kb": int(p[16]),
                "peak_kb": int(max(p[14], p[15] + p[16]))}

    def release(self) -> None:
        """Phase -1: MKL frees the handle's memory."""
        if self._finalizer is not None:
            self._finalizer()
        self.analysed = self.factorised = False


class _Pattern:
    """M's CSR pattern as PETSc gives it and the pattern PARDISO gets: the upper triangle
    with every diagonal entry (inserted as zero where M has none) for a symmetric type, the
    whole CSR for a non-symmetric one; ``take[k]``: the position in M's values of entry k."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, upper: bool):
        self.source = (np.array(indptr, copy=True), np.array(indices, copy=True))
        n = len(indptr) - 1
        rows = np.repeat(np.arange(n), np.diff(indptr))
        self.upper = upper
        if not upper:
            self.indptr, self.indices = self.source
            self.size = len(indices)
            return
        keep = np.flatnonzero(indices >= rows).astype(np.int32)
        r, c = rows[keep], np.asarray(indices)[keep]
        has_diag = np.zeros(n, dtype=bool)
        has_diag[r[r == c]] = True
        missing = np.flatnonzero(~has_diag)
        # the missing diagonal entries (value 0) and the kept ones, sorted by row, column
        r_all = np.concatenate([r, missing])
        c_all = np.concatenate([c, missing])
        src = np.concatenate([keep, np.full(len(missing), -1, dtype=np.int32)])
        order = np.lexsort((c_all, r_all))
        r_all, c_all, src = r_all[order], c_all[order], src[order]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r_all, minlength=n))])
        self.indices = c_all
        self.size = len(c_all)
        #: the values' positions in M's: all present (np.take), or with inserted zeros
        self.full = len(missing) == 0
        self.take = src if self.full else None
        self.dst = None if self.full else np.flatnonzero(src >= 0).astype(np.int32)
        self.src = None if self.full else src[src >= 0]
        self._buf = np.zeros(self.size)

    def matches(self, indptr: np.ndarray, indices: np.ndarray) -> bool:
        a, b = self.source
        return len(b) == len(indices) and np.array_equal(a, indptr) and \
            np.array_equal(b, indices)

    def values(self, vals: np.ndarray) -> np.ndarray:
        """PARDISO's values from M's, in a buffer kept (and reused) for the next call."""
        if self.upper is False:
            return np.ascontiguousarray(vals, dtype=np.float64)
        if self.full:
            return np.take(vals, self.take, out=self._buf)
        self._buf[self.dst] = vals[self.src]
        return self._buf


class PardisoFactor:
    """The factorisation of Newton's direct solves by PARDISO (module docstring): the
    interface of :class:`~lambdamuscle.solvers.linear.FactorChoice` (``factorise(M)``,
    ``solve(b, x)`` -> KSP reason, ``used``, ``negative_pivots``, ``fallbacks``,
    ``indefinite``, ``asymmetry``, ``destroy``), for a sequential AIJ matrix M. ``ksp`` is
    the object itself (it solves with the last factor). One handle per matrix type, each
    analysed once for M's pattern (a new pattern is analysed again); only the factor in use
    is kept (the others' are freed by phase 0, their analyses kept)."""

    def __init__(self, comm, factorisation: str = "auto", symmetric: str = "auto",
                 threads: int | None = None):
        from lambdamuscle.solvers.linear import FACTORISATIONS, SYMMETRIC_MODES

        if factorisation not in FACTORISATIONS:
            raise ValueError(f"factorisation = {factorisation!r}: allowed "
                             f"{', '.join(FACTORISATIONS)}")
        if symmetric not in SYMMETRIC_MODES:
            raise ValueError(f"symmetric = {symmetric!r}: allowed "
                             f"{', '.join(SYMMETRIC_MODES)}")
        size = comm.getSize() if hasattr(comm, "getSize") else comm.Get_size()
        if size > 1:
            raise ValueError(f"PARDISO factorises on one rank; this communicator has {size} "
                             "(choose_direct_solver gives MUMPS there)")
        _load()
        threads = threads if threads is not None else environment_threads()
        if threads is not None:
            set_pardiso_threads(threads)
        self.comm = comm
        self.factorisation = factorisation
        self.symmetric_mode = symmetric
        self.active = True
        self.used = ""
        self.asymmetry: float | None = None
        self.negative_pivots: int | None = None
        self.fallbacks = 0
        self.indefinite = 0
        #: analyses (phase 11) made, over all handles: one per pattern and matrix type
        self.analyses = 0
        self.perturbed_pivots = 0
        #: what the last solve's failure was, and the last factorisation's ('' when none)
        self.last_error = ""
        self.factor_error = ""
        self._handles: dict[int, PardisoHandle] = {}
        self._patterns: dict[bool, _Pattern] = {}
        self._handle: PardisoHandle | None = None
        self._M: PETSc.Mat | None = None
        self._verify = False

    @property
    def ksp(self) -> PardisoFactor:
        return self

    @property
    def symmetric(self) -> bool:
        return self.used in ("cholesky", "ldlt")

    def _csr(self, M: PETSc.Mat, upper: bool) -> tuple[_Pattern, np.ndarray]:
        indptr, indices, vals = M.getValuesCSR()
        if not np.all(np.isfinite(vals)):
            raise PardisoError(NOT_FINITE, 22)
        pat = self._patterns.get(upper)
        if pat is None or not pat.matches(indptr, indices):
            pat = _Pattern(indptr, indices, upper)
            self._patterns[upper] = pat
            for mtype in [m for m in self._handles if (m != MTYPE_NONSYMMETRIC) == upper]:
                self._handles.pop(mtype).release()  # a new pattern: analysed again
        return pat, pat.values(vals)

    def _factor(self, mtype: int, M: PETSc.Mat) -> PardisoHandle:
        self._handle = None
        for other, h in self._handles.items():  # one factor in memory at a time (freed
            if other != mtype and h.factorised:  # before M's CSR is copied out)
                h.free_factor()
        pat, values = self._csr(M, mtype != MTYPE_NONSYMMETRIC)
        h = self._handles.get(mtype)
        if h is None:
            h = PardisoHandle(mtype, pat.indptr, pat.indices)
            self._handles[mtype] = h
        if not h.analysed:
            self.analyses += 1
        try:
            h.factorise(values)
        except PardisoError:
            h.free_factor()  # (what a failed factorisation left)
            raise
        self._handle = h
        self.used = KIND[mtype]
        self.perturbed_pivots = h.perturbed_pivots
        self.negative_pivots = h.inertia[1] if mtype == MTYPE_INDEFINITE else (
            0 if mtype == MTYPE_SPD else None)
        return h

    def factorise(self, M: PETSc.Mat) -> None:
        """Factorise M as chosen (module docstring); PardisoError (a PETSc.Error) when it
        fails."""
        from lambdamuscle.solvers.linear import SYMMETRY_RTOL, asymmetry

        self._verify = False
        self._M = M
        self.last_error = self.factor_error = ""
        try:
            if self.symmetric_mode == "off" or self.factorisation == "lu":
                h = self._factor(MTYPE_NONSYMMETRIC, M)
            else:
                self.asymmetry = asymmetry(M)
                if self.asymmetry > SYMMETRY_RTOL:
                    h = self._factor(MTYPE_NONSYMMETRIC, M)
                elif self.factorisation == "ldlt":
                    h = self._factor(MTYPE_INDEFINITE, M)
                elif self.factorisation == "cholesky":
                    h = self._factor(MTYPE_SPD, M)
                else:
                    try:
                        h = self._factor(MTYPE_SPD, M)
                    except PardisoError as exc:
                        if exc.code != -4:
                            raise
                        self.fallbacks += 1
                        self.indefinite += 1
                        h = self._factor(MTYPE_INDEFINITE, M)
        except PardisoError as exc:  # (its text goes with the exception)
            self.factor_error = str(exc)
            raise
        self._verify = h.perturbed_pivots > 0

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> int:
        """x = M^-1 b with the last factor; the KSP reason (REASON_OK, or REASON_FAILED when
        a solve with perturbed pivots misses its residual bound or the result is not
        finite). PardisoError when there is no factor or PARDISO fails."""
        h = self._handle
        if h is None or not h.factorised:
            raise PardisoError(-1, 33, "no factorisation to solve with")
        try:
            out = h.solve(b.getArray(readonly=True))
        except PardisoError as exc:
            self.last_error = str(exc)
            raise
        x.array[:] = out
        if not np.all(np.isfinite(out)):
            self.last_error = "PARDISO's solution is not finite"
            return REASON_FAILED
        if not self._verify:
            return REASON_OK
        nr, nb = residual_norms(self._M, x, b)
        if solve_accepted(nr, nb):
            return REASON_OK
        self.last_error = (f"PARDISO solve with {h.perturbed_pivots} perturbed pivots: "
                           f"||M x - b|| = {nr:.3e} > {SOLVE_RTOL:g} ||b|| = {nb:.3e}")
        return REASON_FAILED

    def getConvergedReason(self) -> int:  # noqa: N802 (the KSP method stability.py may call)
        return REASON_OK if self._handle is not None and self._handle.factorised else \
            REASON_FAILED

    def diagnosis(self) -> str:
        """What the last solve's failure was ('' when none; a factorisation's goes with its
        PardisoError)."""
        return self.last_error

    def report(self) -> dict:
        """The last factor's figures: kind, factor entries, MFlop, perturbed pivots,
        inertia, MKL's memory (KiB), threads."""
        h = self._handle
        if h is None:
            return {"solver": "pardiso", "factorisation": self.used or None}
        out = {"solver": "pardiso", "factorisation": self.used, "mtype": h.mtype,
               "factor_entries": h.factor_entries, "mflop": h.mflop,
               "perturbed_pivots": h.perturbed_pivots, "threads": pardiso_threads(),
               "analyses": self.analyses, "memory_kb": h.memory_kb(),
               "factors_kept": sum(x.factorised for x in self._handles.values())}
        if h.mtype == MTYPE_INDEFINITE:
            out["inertia_positive_negative"] = list(h.inertia)
        return out

    def destroy(self) -> None:
        """Release every handle's MKL memory (phase -1)."""
        for h in self._handles.values():
            h.release()
        self._handles.clear()
        self._handle = None
        self._M = None
