"""Small dense matrices as PETSc matrices, and a factorise-and-solve with a FullSolve, for the
factorisation tests (tests/solvers)."""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.solvers.linear import FullSolve


def dense_matrix(dense: np.ndarray) -> PETSc.Mat:
    """A sequential AIJ matrix with the entries of ``dense``."""
    n = dense.shape[0]
    A = PETSc.Mat().createAIJ((n, n), comm=MPI.COMM_SELF)
    A.setUp()
    for i in range(n):
        A.setValues(i, np.arange(n, dtype=PETSc.IntType), dense[i])
    A.assemble()
    return A


def factorise_and_solve(solver: FullSolve, rhs: np.ndarray) -> np.ndarray:
    """Factorise ``solver``'s matrix and solve for ``rhs`` (the solve must succeed)."""
    b = solver.A.createVecLeft()
    b.array[:] = rhs
    x = b.duplicate()
    solver.factorise()
    assert solver.solve(b, x) > 0
    return x.array.copy()
