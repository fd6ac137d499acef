"""Stability of an equilibrium: the smallest eigenvalues of the tangent Newton factorises.

At an equilibrium w of a hyperelastic body (R = dPi/dw = 0) the matrix that Newton's linear
solves use (:mod:`lambdamuscle.solvers.linear`) is, with the Dirichlet dofs dropped and the
cell-wise p, J of Q1/P0/P0 condensed out,

    S = K_rr - K_rc K_cc^-1 K_cr,

the second variation of the potential energy restricted to the displacement dofs (the
condensation eliminates p and J exactly). The equilibrium is stable while S is positive
definite; along a load path lambda_min(S) -> 0 marks a limit point (fold: no equilibrium
nearby beyond it, Newton's residual stalls at a positive minimum) or a bifurcation (Riks 1979,
Int J Solids Struct 15:529; Wriggers 2008, "Nonlinear finite element methods", ch. 7).

The few eigenvalues nearest to a shift sigma come from shift-invert Lanczos (ARPACK through
scipy.sparse.linalg.eigsh), with the solves S^-1 x done by the solver's own factorisation
(sigma = 0) or a fresh LU of S - sigma I. One rank only (the study tool of the face path).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import PETSc

__all__ = ["TangentSpectrum", "condensed_tangent", "smallest_eigenpairs"]


@dataclass
class TangentSpectrum:
    """Eigenvalues (ascending) of S nearest to the shift, their eigenvectors expanded to the
    dofs of w (zero on Dirichlet and cell-wise dofs), and S's asymmetry
    |S - S^T|_F / |S|_F."""

    eigenvalues: np.ndarray
    vectors: np.ndarray
    asymmetry: float


def _scipy_csr(M: PETSc.Mat):
    import scipy.sparse as sp

    indptr, cols, vals = M.getValuesCSR()
    n, m = M.getSize()
    return sp.csr_matrix((vals, cols, indptr), shape=(n, m))


def condensed_tangent(solver, refresh: bool = True):
    """(S as a scipy CSR matrix, the dofs of w that S's rows stand for) for the Newton solver
    ``solver`` at its current w (``refresh``: assemble and factorise K there first)."""
    if solver.comm.size > 1:
        raise RuntimeError("condensed_tangent works on one rank only")
    if refresh and not solver._refresh_tangent():
        raise RuntimeError("the tangent could not be factorised at this state")
    lin = solver.linear
    if hasattr(lin, "S") and lin.S is not None:
        rows = np.asarray(lin.is_r.getIndices())
        return _scipy_csr(lin.S), rows
    A = _scipy_csr(solver.A)
    free = solver._free_dofs
    return A[free][:, free].tocsr(), free


def smallest_eigenpairs(solver, k: int = 4, sigma: float = 0.0,
                        refresh: bool = True) -> TangentSpectrum:
    """The k eigenvalues of the condensed tangent S nearest to ``sigma`` at the solver's
    current state (see the module docstring), ascending."""
    import scipy.sparse.linalg as spla

    S, rows = condensed_tangent(solver, refresh)
    sym = 0.5 * (S + S.T)
    asym = float(spla.norm(S - S.T) / max(spla.norm(S), 1e-300))
    n = S.shape[0]
    k = int(min(k, n - 2))
    if sigma == 0.0 and hasattr(solver.linear, "S") and solver.linear.S is not None:
        ksp = solver.linear.ksp
        x, b = solver.linear.S.createVecs()

        def apply_inverse(v):
            b.array[:] = np.ravel(v)
            ksp.solve(b, x)
            return x.array.copy()

        opinv = spla.LinearOperator((n, n), matvec=apply_inverse, dtype=float)
        vals, vecs = spla.eigsh(sym, k=k, sigma=0.0, which="LM", OPinv=opinv, tol=1e-10)
    else:
        vals, vecs = spla.eigsh(sym.tocsc(), k=k, sigma=sigma, which="LM", tol=1e-10)
    order = np.argsort(vals)
    full = np.zeros((k, len(solver.w.x.array)))
    full[:, rows] = vecs[:, order].T
    return TangentSpectrum(vals[order], full, asym)
