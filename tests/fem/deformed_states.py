"""Deformed states of a small block, for the tangent tests: every law, both formulations, a
smooth non-homogeneous large deformation with p and J away from their trivial values."""

from __future__ import annotations

import warnings

import numpy as np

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


def deformed_problem(law, formulation, cell_type="hexahedron", stretch=1.2,
                     variations="invariant", muscles=None):
    md = box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2, cell_type=cell_type)
    fm = create_fe_mesh(md)
    with warnings.catch_warnings():  # blemker's kappa / mu = 71 on purpose (tangent checks)
        warnings.filterwarnings("ignore", "blemker: kappa .* times the shear modulus",
                                UserWarning)
        mat = make_material(law, **LAWS[law])
    pr = SolidProblem(fm, [MaterialRegion("all", mat)],
                      fibres=lambda x: np.c_[np.ones(len(x)), 0.3 * x[:, 1] / 1e-3,
                                             0.2 * np.ones(len(x))],
                      formulation=formulation, dirichlet=[Dirichlet("xmin", 0)],
                      variations=variations)
    for attach in muscles or ():
        attach(pr)
    pr.build()
    # a smooth, non-homogeneous large deformation: stretch along x plus shear and bulge
    rng = np.random.default_rng(7)

    def disp(x):
        X, Y, Z = x / 1e-3
        return 1e-3 * np.vstack([(stretch - 1.0) * X + 0.1 * Y * Z,
                                 -0.08 * Y + 0.05 * X * Y, 0.06 * X * Z - 0.05 * Z])

    pr.interpolate_displacement(disp)
    if pr.mixed:
        # p and J fields away from their trivial values
        pr.w.x.array[pr._j_map] = 1.0 + 0.01 * rng.standard_normal(len(pr._j_map))
        _, pmap = collapse(pr.W.sub(1))
        pr.w.x.array[pmap] = 50.0 * rng.standard_normal(len(pmap))
        pr.w.x.scatter_forward()
    return pr


def residual_array(pr):
    b = dolfinx.fem.petsc.assemble_vector(pr.residual_form)
    b.ghostUpdate()
    out = b.array.copy()
    b.destroy()
    return out
