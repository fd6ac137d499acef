"""The UFL tangent against central finite differences of the assembled residual, for every
law, both formulations, and fibre states in each branch of the piecewise laws."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle._dolfinx import dolfinx
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh

LAWS = {
    "neo-hookean": dict(mu=1e3, kappa=1e5),
    "mooney-rivlin": dict(c10=2500.0, c01=300.0, c20=1175.0, kappa=2e6),
    "trans-iso-mooney-rivlin": dict(c1=1e3, c2=100.0, c3=200.0, c4=8.0, c5=2e4, lam_max=1.15,
                                    kappa=1e6),
    "blemker": dict(g1=500.0, g2=700.0, kappa=1e5, activation=0.7, lam_max=1.15),
}


def _problem(law, formulation, cell_type="hexahedron", stretch=1.2):
    md = box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2, cell_type=cell_type)
    fm = create_fe_mesh(md)
    mat = make_material(law, **LAWS[law])
    pr = SolidProblem(fm, [MaterialRegion("all", mat)],
                      fibres=lambda x: np.c_[np.ones(len(x)), 0.3 * x[:, 1] / 1e-3,
                                             0.2 * np.ones(len(x))],
                      formulation=formulation, dirichlet=[Dirichlet("xmin", 0)])
    pr.build()
    # a smooth, non-homogeneous large deformation: stretch along x plus shear and bulge
    rng = np.random.default_rng(7)

    def disp(x):
        X, Y, Z = x / 1e-3
        return 1e-3 * np.vstack([(stretch - 1.0) * X + 0.1 * Y * Z,
                                 -0.08 * Y + 0.05 * X * Y, 0.06 * X * Z - 0.05 * Z])

    if pr.mixed:
        V, mapping = collapse(pr.W.sub(0))
        ut = dolfinx.fem.Function(V)
        ut.interpolate(disp)
        pr.w.x.array[mapping] = ut.x.array
        # p and J fields away from their trivial values
        pr.w.x.array[pr._j_map] = 1.0 + 0.01 * rng.standard_normal(len(pr._j_map))
        _, pmap = collapse(pr.W.sub(1))
        pr.w.x.array[pmap] = 50.0 * rng.standard_normal(len(pmap))
    else:
        pr.w.interpolate(disp)
    pr.w.x.scatter_forward()
    return pr


def _residual(pr):
    b = dolfinx.fem.petsc.assemble_vector(pr.residual_form)
    b.ghostUpdate()
    out = b.array.copy()
    b.destroy()
    return out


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
    rp = _residual(pr)
    pr.w.x.array[:] = w0 - eps * d
    rm = _residual(pr)
    pr.w.x.array[:] = w0
    fd = (rp - rm) / (2 * eps)
    return np.linalg.norm(fd - y.array) / np.linalg.norm(y.array)


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
@pytest.mark.parametrize("law", list(LAWS))
def test_tangent_matches_finite_differences(law, formulation):
    pr = _problem(law, formulation)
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
    pr = _problem("blemker", "mixed", stretch=stretch)
    d = 1e-7 * np.random.default_rng(5).standard_normal(pr.w.x.array.size)
    err = _fd_error(pr, d, 1e-2)
    assert err < 1e-6, f"stretch {stretch}: tangent vs FD relative error {err:.2e}"


@pytest.mark.parametrize("cell_type", ["tetra", "tetra10"])
def test_tangent_on_tetrahedra(cell_type):
    pr = _problem("neo-hookean", "mixed", cell_type=cell_type)
    d = 1e-7 * np.random.default_rng(1).standard_normal(pr.w.x.array.size)
    assert _fd_error(pr, d, 1e-2) < 1e-6
