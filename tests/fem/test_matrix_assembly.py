"""The tangent filled through DOLFINx's CSR matrix and PETSc's COO interface equals
dolfinx.fem.petsc.assemble_matrix's, on 1 and 2 ranks, for the mixed space (block size 1)
and the displacement space (block size 3), with Dirichlet dofs on ghosts too; the compiled
cell loop is the one used there (on 2 ranks also with the opt-in split tangent; and equals
DOLFINx's assembly on two material regions, with other Dirichlet conditions, and gives way
to DOLFINx's on forms it does not take).

Run as a script (``mpiexec -n 2 python test_matrix_assembly.py OUT.json``), it writes the
comparison for the ranks it runs on (for an OUT named ``condensed.json``: the cube with S
formed in the assembly against the blocks' S)."""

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
    out["cell_loop_built"] = asm.cell_loop is not None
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
    out["cell_loop_kept"] = asm.cell_loop is not None  # it passed its first-use check
    # the split tangent (test_matrix_assembly_split.py) used and kept
    out["split_kept"] = asm.cell_loop is not None and asm.cell_loop.split is not None
    asm.destroy()
    return out


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
def test_matches_petsc_assembly_on_one_rank(formulation):
    res = compare(formulation)
    assert res["cell_loop_built"] and res["cell_loop_kept"]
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
        assert r["cell_loop_built"] and r["cell_loop_kept"], formulation
        assert r["split_kept"] == formulation.endswith("split=1"), formulation
    assert len(res) == 4


def _reference(pr, bcs):
    ref = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form, bcs=bcs, diag=1.0)
    ref.assemble()
    return ref


def _difference(A, ref) -> float:
    D = ref.copy()
    D.axpy(-1.0, A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    out = D.norm() / ref.norm()
    D.destroy()
    return out


def test_cell_loop_on_two_regions_and_changed_conditions():
    """Two regions of different laws (two cell integrals, two kernels): the loop's matrix is
    DOLFINx's; with another set of Dirichlet conditions too (its offsets found anew)."""
    from lambdamuscle.mesh.sets import cell_set_where

    md = box_mesh(2e-3, 1e-3, 1e-3, 4, 2, 2)
    cell_set_where(md, lambda c: c[:, 0] < 1e-3, "left")
    cell_set_where(md, lambda c: c[:, 0] > 1e-3, "right")
    fm = create_fe_mesh(md)
    regions = [MaterialRegion("left", Blemker(g1=500.0, g2=700.0, kappa=1e6)),
               MaterialRegion("right", Blemker(g1=5000.0, g2=300.0, kappa=1e7,
                                               activation=0.3))]
    pr = SolidProblem(fm, regions, fibres=(1.0, 0.3, 0.0),
                      dirichlet=[Dirichlet("xmin", i) for i in range(3)])
    pr.build()
    pr.interpolate_displacement(lambda x: np.vstack([0.1 * x[0] + 0.05 * x[1] * x[2] / 1e-3,
                                                     -0.04 * x[1], 0.03 * x[0]]))
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert asm.cell_loop is not None and len(asm.cell_loop.integrals) == 2
    assert _difference(asm.assemble(pr.bcs), ref := _reference(pr, pr.bcs)) < 1e-15
    ref.destroy()
    other = pr.bcs[:1]  # only x held at xmin: other rows and columns zeroed
    assert _difference(asm.assemble(other), ref := _reference(pr, other)) < 1e-15
    assert asm.cell_loop is not None
    ref.destroy()
    asm.destroy()


def test_cell_loop_checked_at_first_use(monkeypatch):
    """A loop that gets an entry wrong is dropped at its first assembly (DOLFINx's matrix
    is kept), and ``LAMBDAMUSCLE_CELL_LOOP=0`` does without it."""
    from lambdamuscle.fem import matrix_assembly

    pr = _problem("mixed")
    real = matrix_assembly.CellLoop.add

    def wrong(self, bcs=()):
        real(self, bcs)
        self.csr.data[7] += 1.0

    monkeypatch.setattr(matrix_assembly.CellLoop, "add", wrong)
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert asm.cell_loop is not None
    A = asm.assemble(pr.bcs)
    assert asm.cell_loop is None
    assert _difference(A, ref := _reference(pr, pr.bcs)) < 1e-15
    ref.destroy()
    asm.destroy()
    monkeypatch.setattr(matrix_assembly.CellLoop, "add", real)
    monkeypatch.setenv("LAMBDAMUSCLE_CELL_LOOP", "0")
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert asm.cell_loop is None
    asm.destroy()


def test_cell_loop_leaves_facet_integrals_to_dolfinx():
    import ufl

    mesh = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2)).mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    with_facets = CSRMatrixAssembler(dolfinx.fem.form(u * v * ufl.dx + u * v * ufl.ds))
    assert with_facets.cell_loop is None
    cells_only = CSRMatrixAssembler(dolfinx.fem.form(ufl.inner(ufl.grad(u), ufl.grad(v))
                                                     * ufl.dx))
    assert cells_only.cell_loop is not None
    for a in (with_facets, cells_only):
        a.destroy()


def condensed_on_ranks() -> dict:
    """The cube with S formed in the assembly and with the blocks' S (loop off): whether
    the first was used on each rank, and the largest relative difference of the answers."""
    import os

    pr, summary, answers = _cube_run()
    lin = pr.solver.linear
    used = bool(lin._direct) and lin.T is None and lin.S is lin._direct.S
    os.environ["LAMBDAMUSCLE_CELL_LOOP"] = "0"
    try:
        pr0, summary0, answers0 = _cube_run()
    finally:
        os.environ.pop("LAMBDAMUSCLE_CELL_LOOP")
    diff = max(abs(answers[k] - answers0[k]) / max(abs(answers0[k]), 1e-300) for k in answers)
    comm = pr.mesh.comm
    return {"used_on_all_ranks": bool(comm.allreduce(used, op=MPI.LAND)),
            "blocks_when_off": not pr0.solver.linear._direct,
            "same_iterations": [s.iterations for s in summary.steps]
            == [s.iterations for s in summary0.steps], "answers_difference": diff}


@pytest.mark.mpi
def test_condensed_s_on_two_ranks(tmp_path):
    """On 2 ranks S is formed in the assembly too (ghost rows summed into their owners'
    through the COO interface): the cube's answers and iterations are the blocks' ones."""
    from mpi_script import run_on_ranks

    res = run_on_ranks(__file__, 2, tmp_path / "condensed.json")  # (the name picks the run)
    assert res["used_on_all_ranks"] and res["blocks_when_off"] and res["same_iterations"]
    assert res["answers_difference"] < 1e-12


def _cube_run(n: int = 4, t_end: float = 0.3):
    from lambdamuscle.bench.cube import cube_answers, cube_problem
    from lambdamuscle.solvers.stepping import StepControl, run_steps

    pr = cube_problem(n)
    summary = run_steps(pr, StepControl(t_end=t_end, dt=0.1, dt_max=0.1))
    return pr, summary, cube_answers(pr)


def _s_from_blocks(lin) -> PETSc.Mat:
    """K_rr - K_rc D^-1 K_cr by PETSc's products from the present K (the blocks' route)."""
    A = lin.A
    Krr = A.createSubMatrix(lin.is_r, lin.is_r)
    Krc = A.createSubMatrix(lin.is_r, lin.is_c)
    Kcr = A.createSubMatrix(lin.is_c, lin.is_r)
    T = Krc.matMatMult(lin.Dinv, Kcr)
    Krr.axpy(-1.0, T, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
    for m in (Krc, Kcr, T):
        m.destroy()
    return Krr


def test_condensed_s_formed_in_the_assembly(monkeypatch):
    """On one rank S comes formed by the tangent's cell loop (no triple product kept): it is
    the blocks' K_rr - K_rc D^-1 K_cr at the same K, and the cube's answers, Newton
    iterations and residual histories are those of DOLFINx's assembly with the blocks'
    S (LAMBDAMUSCLE_CELL_LOOP=0)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("one rank only")
    pr, summary, answers = _cube_run()
    lin = pr.solver.linear
    assert lin._direct and lin.T is None and lin.S is lin._direct.S
    pr.solver.assemble_tangent()
    lin.factorise()
    assert lin._direct.current(lin.A)
    ref = _s_from_blocks(lin)
    D = ref.copy()
    D.axpy(-1.0, lin.S, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    assert D.norm() <= 1e-13 * ref.norm()
    for m in (D, ref):
        m.destroy()
    monkeypatch.setenv("LAMBDAMUSCLE_CELL_LOOP", "0")
    pr0, summary0, answers0 = _cube_run()
    lin0 = pr0.solver.linear
    assert not lin0._direct and lin0.T is not None
    assert [s.iterations for s in summary.steps] == [s.iterations for s in summary0.steps]
    for k, v in answers.items():
        assert v == pytest.approx(answers0[k], rel=1e-12, abs=1e-300), k


def test_condensed_s_dropped_when_its_check_fails(monkeypatch):
    """An S formed wrong in the assembly is caught by its first comparison with the
    blocks' S: from there S comes from the blocks, and the answers are right."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("one rank only")
    from lambdamuscle.fem import matrix_assembly

    real = matrix_assembly.CellLoop.add

    def wrong(self, bcs=()):
        real(self, bcs)
        if self.condensed is not None:
            self.condensed.values[3] += 1.0

    monkeypatch.setattr(matrix_assembly.CellLoop, "add", wrong)
    pr, _, answers = _cube_run(3, 0.2)
    lin = pr.solver.linear
    assert lin._direct is False and lin.T is not None
    assert pr.solver._tangent.cell_loop.condensed is None
    monkeypatch.setattr(matrix_assembly.CellLoop, "add", real)
    monkeypatch.setenv("LAMBDAMUSCLE_CELL_LOOP", "0")
    _, _, answers0 = _cube_run(3, 0.2)
    for k, v in answers.items():
        assert v == pytest.approx(answers0[k], rel=1e-12, abs=1e-300), k


if __name__ == "__main__":
    if Path(sys.argv[1]).name == "condensed.json":
        result = condensed_on_ranks()
        if MPI.COMM_WORLD.rank == 0:
            Path(sys.argv[1]).write_text(json.dumps(result))
        sys.exit(0)
    import os

    result = {}
    for split in ("0", "1"):  # the cell loop on the whole kernel, and the (opt-in) split
        os.environ["LAMBDAMUSCLE_SPLIT_TANGENT"] = split
        result |= {f"{f}/split={split}": compare(f) for f in ("mixed", "displacement")}
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))
