"""Finite-difference check of a SolidProblem's tangent, shared by the muscle tests."""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import dolfinx


def tangent_fd_error(pr, scale: float = 1e-8, seed: int = 2) -> float:
    """|(R(w + e d) - R(w - e d)) / 2e - K d| / |K d| for a random direction d (e = 1e-2)."""
    pr.build()
    A = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form)
    A.assemble()
    w0 = pr.w.x.array.copy()
    d = scale * np.random.default_rng(seed).standard_normal(w0.size)
    x = A.createVecRight()
    x.array[:] = d
    y = A.createVecLeft()
    A.mult(x, y)

    def res():
        b = dolfinx.fem.petsc.assemble_vector(pr.residual_form)
        b.ghostUpdate()
        return b.array.copy()

    eps = 1e-2
    pr.w.x.array[:] = w0 + eps * d
    rp = res()
    pr.w.x.array[:] = w0 - eps * d
    rm = res()
    pr.w.x.array[:] = w0
    return np.linalg.norm((rp - rm) / (2 * eps) - y.array) / np.linalg.norm(y.array)
