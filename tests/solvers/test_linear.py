"""The reduced linear solves ("free": Dirichlet dofs dropped; "condensed": the cell-wise p, J
condensed out too) give the full solve's update, on 1 and 2 ranks; Newton takes the same
iterations with each.

Run as a script (``mpiexec -n 2 python test_linear.py OUT.json``), it writes the comparison
for the ranks it runs on."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.linear import FullSolve, ReducedSolve, cellwise_pairs
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS, NewtonOptions

CASES = {  # name: (cell type, formulation, condensation possible)
    "hex-mixed": ("hexahedron", "mixed", True),
    "hex-displacement": ("hexahedron", "displacement", False),
    "tet-mixed": ("tetra", "mixed", False),  # p, J continuous P1: nothing cell-wise
}


def _block(cell_type="hexahedron", formulation="mixed", newton=None):
    md = box_mesh(1e-3, 1e-3, 2e-3, 2, 2, 4, cell_type=cell_type)
    fm = create_fe_mesh(md, MPI.COMM_WORLD)
    mat = make_material("blemker", g1=500.0, g2=500.0, kappa=1e6, activation=0.5)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 4e-4 * t), Dirichlet("zmax", 2, lambda t: 3e-4 * t)]
    return SolidProblem(fm, [MaterialRegion("all", mat)], fibres=(0.2, 0.0, 1.0),
                        formulation=formulation, dirichlet=bcs, newton=newton)


def _deform(pr) -> None:
    """A smooth large deformation (stretch, shear, bulge) into the displacement of w."""
    def disp(x):
        X, Y, Z = x / 1e-3
        return 1e-3 * np.vstack([0.1 * X + 0.05 * Y * Z, -0.04 * Y + 0.03 * X * Z,
                                 0.1 * Z - 0.02 * X * Y])

    pr.interpolate_displacement(disp)


_prefixes = iter(range(10**6))


def _full_solve(A) -> FullSolve:
    prefix = f"lm_test_full_{next(_prefixes)}_"
    opts = PETSc.Options()
    for k, v in DEFAULT_PETSC_OPTIONS.items():
        opts[prefix + k] = v
    return FullSolve(A, prefix)


def compare(name: str, system: str) -> dict:
    """|dw_reduced - dw_full| / |dw_full| for a random R, at two deformed states."""
    cell_type, formulation, _ = CASES[name]
    pr = _block(cell_type, formulation, newton=NewtonOptions(linear_system=system))
    pr.build()
    _deform(pr)
    sol = pr._solver
    assert isinstance(sol.linear, ReducedSolve)
    full = _full_solve(sol.A)
    out = {"condensed": sol.linear.condensed, "differences": [],
           "unknowns": [sol.A.getSize()[0], None]}
    rng = np.random.default_rng(5 + pr.mesh.comm.rank)
    for scale in (1.0, 1.3):
        pr.w.x.array[:] *= scale
        pr.w.x.scatter_forward()
        sol.assemble_tangent()
        sol.linear.factorise()
        full.factorise()
        b = sol.b.copy()
        b.array[:] = rng.standard_normal(len(b.array))
        x_red, x_full = b.duplicate(), b.duplicate()
        assert sol.linear.solve(b, x_red) > 0
        assert full.solve(b, x_full) > 0
        d = x_red.copy()
        d.axpy(-1.0, x_full)
        out["differences"].append(d.norm() / x_full.norm())
        for v in (b, x_red, x_full, d):
            v.destroy()
    out["unknowns"][1] = sol.linear.S.getSize()[0]
    full.destroy()
    return out


@pytest.mark.parametrize("system", ["free", "condensed"])
@pytest.mark.parametrize("name", list(CASES))
def test_reduced_solve_matches_full_solve(name, system):
    res = compare(name, system)
    assert res["condensed"] is (system == "condensed" and CASES[name][2])
    assert max(res["differences"]) < 1e-10
    assert res["unknowns"][1] < res["unknowns"][0]  # the Dirichlet dofs, at least, are gone


def test_cellwise_pairs_only_for_dg0_pressure_and_dilatation():
    hexa = _block("hexahedron", "mixed")
    pairs = cellwise_pairs(hexa.W)
    n_cells = hexa.mesh.topology.index_map(3).size_local
    assert pairs.shape == (n_cells, 2)
    assert len(np.unique(pairs)) == 2 * n_cells
    assert cellwise_pairs(_block("tetra", "mixed").W) is None
    assert cellwise_pairs(_block("hexahedron", "displacement").W) is None


@pytest.mark.parametrize("name", ["hex-mixed", "hex-displacement"])
def test_newton_takes_the_same_iterations_either_way(name):
    cell_type, formulation, _ = CASES[name]
    runs = {}
    for system in ("free", "condensed", "full"):
        pr = _block(cell_type, formulation,
                    newton=NewtonOptions(rtol=1e-12, atol=1e-20, linear_system=system))
        pr.set_time(0.25)
        res = pr.solve()
        assert res.converged, res.reason
        runs[system] = (res.residual_norms, pr.w.x.array.copy(), pr._solver.linear)
    n_full, w_full, lin_full = runs.pop("full")
    assert isinstance(lin_full, FullSolve)
    for n_red, w_red, lin_red in runs.values():
        assert isinstance(lin_red, ReducedSolve)
        assert len(n_red) == len(n_full)
        np.testing.assert_allclose(w_red, w_full, rtol=1e-9,
                                   atol=1e-12 * np.abs(w_full).max())


def test_a_singular_cell_block_is_a_failed_factorisation():
    pr = _block("hexahedron", "mixed", newton=NewtonOptions(linear_system="condensed"))
    pr.set_time(0.5)
    pr.solve()
    sol = pr._solver
    sol.assemble_tangent()
    pairs = cellwise_pairs(pr.W)
    start = sol.A.getOwnershipRange()[0]
    sol.A.zeroRows((pairs[:1, 0] + start).astype(PETSc.IntType), diag=0.0)  # p row of cell 0
    with pytest.raises(PETSc.Error):
        sol.linear.factorise()


def test_unknown_linear_system_is_refused():
    with pytest.raises(ValueError, match="linear_system = 'schur'.*condensed, free, full"):
        NewtonOptions(linear_system="schur")


@pytest.mark.mpi
def test_reduced_solve_on_two_ranks(tmp_path):
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    res = run_on_ranks(__file__, 2, tmp_path / "two.json")
    for key, r in res.items():
        name, system = key.split(" ")
        assert r["condensed"] is (system == "condensed" and CASES[name][2]), key
        assert max(r["differences"]) < 1e-10, key


if __name__ == "__main__":
    result = {f"{name} {system}": compare(name, system)
              for name in ("hex-mixed", "hex-displacement") for system in ("free", "condensed")}
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(result))

