"""The residual check of a direct solve whose factor is not known to be stable: an
unpivoted (SPD) MUMPS factor of an indefinite M (solvers.linear.FactorChoice), or a PARDISO
factor with perturbed pivots (solvers.pardiso.PardisoFactor). The solve is accepted when

    ||M x - b|| <= SOLVE_RTOL ||b||.
"""

from __future__ import annotations

import math

from lambdamuscle._dolfinx import PETSc

#: the pivoted factors of the cube's and the face's S give 1e-12 .. 2e-8 (kappa / mu ~ 1e4
#: makes S ill-conditioned), an unstable one O(1)
SOLVE_RTOL = 1e-6


def residual_norms(M: PETSc.Mat, x: PETSc.Vec, b: PETSc.Vec) -> tuple[float, float]:
    """(||M x - b||, ||b||); collective on M's communicator, so every rank gets the same
    figures and takes the same decision."""
    r = b.duplicate()
    try:
        M.mult(x, r)
        r.axpy(-1.0, b)
        return r.norm(), b.norm()
    finally:
        r.destroy()


def solve_accepted(nr: float, nb: float) -> bool:
    """||M x - b|| = nr finite and <= SOLVE_RTOL ||b|| (nb)."""
    return math.isfinite(nr) and nr <= SOLVE_RTOL * nb
