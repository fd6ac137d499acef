"""The split tangent of the cell loop (``fem.matrix_assembly.SplitKernels``: the rest's FFCx
kernel plus the material tangent C from its ingredients, contracted in the loop) equals
DOLFINx's assembly of the whole tangent to round-off, for every material law, mixed and
displacement spaces, muscles (DFM, Hill) with dynamics, and after the Dirichlet conditions
change; a wrong split is caught at its first assembly and the loop falls back to the whole
tangent's kernel; the cube's Newton iterations and answers are those without it; the
ingredients' JIT key does not depend on the process's history. Two ranks:
``test_matrix_assembly.py``'s script asserts that the split is used and kept there."""

from __future__ import annotations

import numpy as np
import pytest

import lambdamuscle as lm
from lambdamuscle._dolfinx import PETSc, dolfinx
from lambdamuscle.fem.matrix_assembly import SPLIT_ATTRIBUTE, CSRMatrixAssembler

L = 1e-3

LAWS = {
    "neo-hookean": lambda: lm.NeoHookean(mu=1e3, kappa=1e6),
    "mooney-rivlin": lambda: lm.MooneyRivlin(c10=400.0, c01=150.0, c20=80.0, kappa=1e6),
    "trans-iso": lambda: lm.TransIsoMooneyRivlin(c1=500.0, c2=100.0, c3=20.0, c4=30.0,
                                                 c5=4000.0, lam_max=1.2, kappa=1e6),
    "blemker": lambda: lm.Blemker(g1=500.0, g2=700.0, kappa=1e6, activation=0.4),
}


@pytest.fixture(autouse=True)
def _split_on(monkeypatch):
    """The split is opt-in (fem.matrix_assembly): on for these tests."""
    monkeypatch.setenv("LAMBDAMUSCLE_SPLIT_TANGENT", "1")


def _problem(material, formulation="mixed", muscles=(), dynamics=None, n=2):
    mesh = lm.create_fe_mesh(lm.box_mesh(L, L, L, n, n, n))
    bcs = [lm.Dirichlet("xmin", i) for i in range(3)] + [lm.Dirichlet("ymax", 1, 1e-5)]
    pr = lm.SolidProblem(mesh, [lm.MaterialRegion("all", material)], fibres=(1.0, 0.2, 0.1),
                         dirichlet=bcs, formulation=formulation, muscles=muscles,
                         dynamics=dynamics)
    pr.build()

    def disp(x):
        X, Y, Z = x / L
        return L * np.vstack([0.25 * X + 0.1 * Y * Z, -0.08 * Y + 0.05 * X * Y,
                              0.06 * X * Z - 0.05 * Z])

    pr.interpolate_displacement(disp)
    return pr


def _difference(pr, asm, bcs) -> float:
    ref = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form, bcs=bcs, diag=1.0)
    ref.assemble()
    A = asm.assemble(bcs, diag=1.0)
    D = ref.copy()
    D.axpy(-1.0, A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    out = D.norm() / ref.norm()
    for m in (D, ref):
        m.destroy()
    return out


def _split_kept(asm) -> bool:
    return asm.cell_loop is not None and asm.cell_loop.split is not None


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
@pytest.mark.parametrize("law", sorted(LAWS))
def test_split_equals_dolfinx_for_every_law(law, formulation):
    pr = _problem(LAWS[law](), formulation)
    assert getattr(pr.jacobian_form, SPLIT_ATTRIBUTE, None) is not None
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert _split_kept(asm)
    assert _difference(pr, asm, pr.bcs) < 1e-13
    assert _split_kept(asm)  # it passed its first-use check (1e-12)
    # other Dirichlet conditions: offsets found anew, compared again
    assert _difference(pr, asm, pr.bcs[:1]) < 1e-13
    assert _split_kept(asm)
    asm.destroy()


@pytest.mark.parametrize("muscle", ["dfm", "hill"])
def test_split_with_muscles_and_dynamics(muscle):
    law = (lm.DFM(sigma_max=1e4, k=3.0, lambda_star=0.9, delay=0.01) if muscle == "dfm"
           else lm.Hill(sigma_max=1e4, activation=0.5))
    pr = _problem(lm.Blemker(g1=500.0, g2=700.0, kappa=1e6), muscles=[lm.Muscle("m", "all", law)],
                  dynamics=lm.Dynamics(1000.0))
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert _split_kept(asm)
    assert _difference(pr, asm, pr.bcs) < 1e-13
    assert _split_kept(asm)
    asm.destroy()


def test_wrong_split_falls_back_to_the_whole_kernel():
    pr = _problem(LAWS["blemker"]())
    asm = CSRMatrixAssembler(pr.jacobian_form)
    assert _split_kept(asm)
    asm.cell_loop.split.tab[0, 0, 0] += 0.1  # a wrong basis derivative
    assert _difference(pr, asm, pr.bcs) < 1e-15
    assert asm.cell_loop is not None and asm.cell_loop.split is None
    asm.destroy()


@pytest.mark.parametrize("env", [None, "0", "off"])
def test_split_off_by_default_and_switched_off(monkeypatch, env):
    if env is None:
        monkeypatch.delenv("LAMBDAMUSCLE_SPLIT_TANGENT")
    else:
        monkeypatch.setenv("LAMBDAMUSCLE_SPLIT_TANGENT", env)
    pr = _problem(LAWS["neo-hookean"](), n=1)
    assert getattr(pr.jacobian_form, SPLIT_ATTRIBUTE, None) is None
    asm = pr._solver._tangent
    assert asm.cell_loop is not None and asm.cell_loop.split is None


def test_cube_answers_with_and_without_split(monkeypatch):
    from lambdamuscle.bench.cube import cube_answers, cube_control, cube_problem
    from lambdamuscle.bench.instrument import RunTimer

    out = []
    for env in ("1", "0"):
        monkeypatch.setenv("LAMBDAMUSCLE_SPLIT_TANGENT", env)
        pr = cube_problem(3)
        timer = RunTimer()
        timer.run(pr, cube_control())
        out.append((timer.newton_iterations_all, cube_answers(pr),
                    _split_kept(pr._solver._tangent)))
    (it1, a1, used), (it0, a0, unused) = out
    assert used and not unused
    assert it1 == it0
    for k in a1:
        assert abs(a1[k] - a0[k]) <= 1e-12 * abs(a0[k]), k


def test_ingredients_have_one_jit_key_in_any_process_history():
    """FFCx keys a compiled expression on its signature, which numbers ufl.variable labels
    by how many were made before in the process (a form's renumbers them): the ingredients
    carry no variables, so a problem built after other labels were made has the same key
    (it had a new one, i.e. was compiled anew, in every test of a suite)."""
    from ffcx.naming import compute_signature

    from lambdamuscle._dolfinx import ufl
    from lambdamuscle.fem import forms

    keys = []
    for extra in (0, 7):
        for _ in range(extra):
            ufl.variable(ufl.as_ufl(1.0))
        pr = _problem(LAWS["blemker"](), n=1)
        _, _, split = forms.residual_forms(pr, split=True)
        keys.append(compute_signature([(split.parts[0][1], np.zeros((1, 3)))], "key"))
    assert keys[0] == keys[1]
