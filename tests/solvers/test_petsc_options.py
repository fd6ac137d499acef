"""PETSc options pass through to the linear solver: an iterative solve gives the direct
solver's answer."""

from __future__ import annotations

import warnings

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions


def _solve(petsc_options):
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 2e-3, 2, 2, 4))
    with warnings.catch_warnings():  # kappa / mu = 50 on purpose: the iterative solver's case
        warnings.filterwarnings("ignore", "neo-hookean: kappa .* times the shear modulus",
                                UserWarning)
        mat = make_material("neo-hookean", mu=1e3, kappa=5e4)
    bcs = [Dirichlet("zmin", i) for i in range(3)] + [
        Dirichlet("zmax", 0, lambda t: 2e-4 * t), Dirichlet("zmax", 2, lambda t: 3e-4 * t)]
    opts = NewtonOptions(petsc_options=petsc_options) if petsc_options else NewtonOptions()
    pr = SolidProblem(fm, [MaterialRegion("all", mat)], formulation="displacement",
                      dirichlet=bcs, newton=opts)
    pr.set_time(1.0)
    res = pr.solve()
    assert res.converged, res.reason
    return pr, res


def test_iterative_solver_matches_mumps():
    direct, _ = _solve(None)
    iterative, res = _solve({"ksp_type": "gmres", "pc_type": "jacobi", "ksp_rtol": 1e-13,
                             "ksp_atol": 1e-30, "ksp_max_it": 5000})
    assert iterative._solver.ksp.getType() == "gmres"
    assert iterative._solver.ksp.getPC().getType() == "jacobi"
    np.testing.assert_allclose(iterative.w.x.array, direct.w.x.array, rtol=1e-7, atol=1e-13)


def _built_not_solved(linear_solver="iterative"):
    """A problem whose Newton solver is built (its options written) and never solved."""
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 2e-3, 2, 2, 4))
    mat = make_material("neo-hookean", mu=1e3, kappa=1e5)
    bcs = [Dirichlet("zmin", i) for i in range(3)]
    pr = SolidProblem(fm, [MaterialRegion("all", mat)], dirichlet=bcs,
                      newton=NewtonOptions(linear_solver=linear_solver))
    pr.build()
    return pr


def _prefixed(prefix):
    from lambdamuscle._dolfinx import PETSc

    return [k for k in PETSc.Options().getAll() if k.startswith(prefix)]


def test_a_solvers_options_leave_the_table_with_it():
    """The iterative path's fieldsplit options (read only at the first solve) are removed
    when the solver is destroyed or garbage collected, solved or not."""
    import gc

    pr = _built_not_solved()
    prefix = pr.solver.ksp.getOptionsPrefix()
    assert any("fieldsplit" in k for k in _prefixed(prefix))
    pr.solver.destroy()
    assert _prefixed(prefix) == []
    pr = _built_not_solved("direct")
    prefix = pr.solver.ksp.getOptionsPrefix()
    assert _prefixed(prefix)
    del pr
    gc.collect()
    assert _prefixed(prefix) == []


def test_no_unused_options_at_exit(tmp_path):
    """PETSc's own report at exit (-options_left) finds nothing left of a solver that was
    built and never solved."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "left.py"
    here = str(Path(__file__).parent)
    script.write_text(f"import sys\nsys.path.insert(0, {here!r})\n"
                      "from test_petsc_options import _built_not_solved\n"
                      "pr = _built_not_solved()\nprint('built', flush=True)\n")
    env = dict(os.environ, PETSC_OPTIONS="-options_left", OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, env=env)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "built" in proc.stdout, text[-2000:]
    assert "There are no unused options" in text, text[-2000:]
    assert "not used" not in text, text[-2000:]
