"""The tangent against central finite differences of the assembled residual, for every
law, both formulations, and fibre states in each branch of the piecewise laws."""

from __future__ import annotations

import numpy as np
import pytest
from deformed_states import LAWS, deformed_problem, residual_array

from lambdamuscle._dolfinx import dolfinx
from lambdamuscle.fem.solid import collapse


def _fd_error(pr, d, eps):
    """|| (R(w + eps d) - R(w - eps d)) / 2 eps - K d || / || K d ||."""
    A = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form)
    A.assemble()
    x = A.createVecRight()
    x.array[:] = d
    y = A.createVecLeft()
    A.mult(x, y)
    w0 = pr.w.x.array.copy()
    pr.w.x.array[:] = w0 + eps * d
    rp = residual_array(pr)
    pr.w.x.array[:] = w0 - eps * d
    rm = residual_array(pr)
    pr.w.x.array[:] = w0
    fd = (rp - rm) / (2 * eps)
    return np.linalg.norm(fd - y.array) / np.linalg.norm(y.array)


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
@pytest.mark.parametrize("law", list(LAWS))
def test_tangent_matches_finite_differences(law, formulation):
    pr = deformed_problem(law, formulation)
    d = np.random.default_rng(3).standard_normal(pr.w.x.array.size)
    # scale the direction per field: displacements ~ 1e-6 m, p ~ 1 Pa, J ~ 1e-6
    scale = np.full(d.size, 1e-6)
    if pr.mixed:
        scale[collapse(pr.W.sub(1))[1]] = 1.0
    err = _fd_error(pr, d * scale, 1e-3)
    assert err < 1e-6, f"{law}/{formulation}: tangent vs FD relative error {err:.2e}"


@pytest.mark.parametrize("stretch", [0.95, 1.1, 1.3])
def test_blemker_tangent_in_each_fibre_branch(stretch):
    """Below lofl (no passive fibre), exponential branch, beyond lam_max (linear)."""
    pr = deformed_problem("blemker", "mixed", stretch=stretch)
    d = 1e-7 * np.random.default_rng(5).standard_normal(pr.w.x.array.size)
    err = _fd_error(pr, d, 1e-2)
    assert err < 1e-6, f"stretch {stretch}: tangent vs FD relative error {err:.2e}"


@pytest.mark.parametrize("cell_type", ["tetra", "tetra10"])
def test_tangent_on_tetrahedra(cell_type):
    pr = deformed_problem("neo-hookean", "mixed", cell_type=cell_type)
    d = 1e-7 * np.random.default_rng(1).standard_normal(pr.w.x.array.size)
    assert _fd_error(pr, d, 1e-2) < 1e-6
