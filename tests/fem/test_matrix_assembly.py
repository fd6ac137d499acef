"""The tangent filled through DOLFINx's CSR matrix and PETSc's COO interface equals
dolfinx.fem.petsc.assemble_matrix's, on 1 and 2 ranks, for the mixed space (block size 1)
and the displacement space (block size 3), with Dirichlet dofs on ghosts too.

Run as a script (``mpiexec -n 2 python test_matrix_assembly.py OUT.json``), it writes the
comparison for the ranks it runs on."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import MPI, PETSc, dolfinx
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.matrix_assembly import CSRMatrixAssembler
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.mesh.generators import box_mesh


def _problem(formulation: str, comm=MPI.COMM_WORLD) -> SolidProblem:
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 4, 4, 4), comm)
    bcs = [Dirichlet("xmin", i) for i in range(3)] + [Dirichlet("ymax", 1, 1e-5),
                                                      Dirichlet("zmax", 2, 0.0)]
    pr = SolidProblem(fm, [MaterialRegion("all", Blemker(g1=500.0, g2=700.0, kappa=1e6,
                                                          activation=0.5))],
                      fibres=(1.0, 0.2, 0.1), formulation=formulation, dirichlet=bcs)
    pr.build()

    def disp(x):
        X, Y, Z = x / 1e-3
        return 1e-3 * np.vstack([0.2 * X + 0.1 * Y * Z, -0.08 * Y + 0.05 * X * Y,
                                 0.06 * X * Z - 0.05 * Z])

    pr.interpolate_displacement(disp)
    return pr


def _ghost_bc_dofs(pr: SolidProblem) -> int:
    n = 0
    for bc in pr.bcs:
        dofs, first_ghost = bc.dof_indices()
        n += len(dofs) - first_ghost
    return n


def compare(formulation: str) -> dict:
    """|A_csr - A_petsc| / |A_petsc| at a deformed state, and again after w changed."""
    pr = _problem(formulation)
    asm = CSRMatrixAssembler(pr.jacobian_form)
    out = {"ghost_bc_dofs": int(pr.mesh.comm.allreduce(_ghost_bc_dofs(pr))),
           "block_size": int(asm.A.getBlockSize()), "differences": []}
    for scale in (1.0, 0.5):
        pr.w.x.array[:] *= scale
        ref = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form, bcs=pr.bcs, diag=1.0)
        ref.assemble()
        A = asm.assemble(pr.bcs, diag=1.0)
        assert A is asm.A
        assert A.assembled
        D = ref.copy()
        D.axpy(-1.0, A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        out["differences"].append(D.norm() / ref.norm())
        out["nonzeros"] = [A.getInfo()["nz_used"], ref.getInfo()["nz_used"]]
        for m in (D, ref):
            m.destroy()
    asm.destroy()
    return out


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
def test_matches_petsc_assembly_on_one_rank(formulation):
    res = compare(formulation)
    assert res["block_size"] == (1 if formulation == "mixed" else 3)
    assert max(res["differences"]) < 1e-15
    assert res["nonzeros"][0] == res["nonzeros"][1]


def test_one_rank_matrix_shares_the_csr_arrays():
    """On one rank K is made on the CSR's arrays: the assembly writes K's values (one copy
    of the entries), and a new assembly is seen by K."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("one rank only")
    pr = _problem("mixed")
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert asm.shared
    A = asm.assemble(pr.bcs, diag=1.0)
    _, _, vals = A.getValuesCSR()
    np.testing.assert_array_equal(vals, asm.csr.data)
    state = A.stateGet()
    pr.w.x.array[:] *= 0.5
    A = asm.assemble(pr.bcs, diag=1.0)
    assert A.stateGet() > state
    _, _, vals2 = A.getValuesCSR()
    np.testing.assert_array_equal(vals2, asm.csr.data)
    assert not np.array_equal(vals, vals2)
    asm.destroy()


def test_refuses_a_form_on_two_spaces():
    import ufl

    mesh = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2)).mesh
    V0 = dolfinx.fem.functionspace(mesh, ("DG", 0))
    V1 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    CSRMatrixAssembler(dolfinx.fem.form(
        ufl.TrialFunction(V0) * ufl.TestFunction(V0) * ufl.dx)).destroy()  # one space
    with pytest.raises(ValueError, match="one space"):
        CSRMatrixAssembler(dolfinx.fem.form(ufl.TrialFunction(V1) * ufl.TestFunction(V0)
                                            * ufl.dx))
    with pytest.raises(ValueError, match="bilinear"):
        CSRMatrixAssembler(dolfinx.fem.form(ufl.TestFunction(V0) * ufl.dx))


@pytest.mark.mpi
def test_matches_petsc_assembly_on_two_ranks(tmp_path):
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    res = run_on_ranks(__file__, 2, tmp_path / "two.json")
    for formulation, r in res.items():
        assert r["ghost_bc_dofs"] > 0, formulation  # the case of a ghost Dirichlet row
        # shared entries are summed in another order: round-off, not a missing or doubled term
        assert max(r["differences"]) < 1e-13, formulation
        assert r["nonzeros"][0] == r["nonzeros"][1], formulation


if __name__ == "__main__":
    result = {f: compare(f) for f in ("mixed", "displacement")}
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))
