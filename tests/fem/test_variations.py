"""The closed-form (invariant) variations against UFL's automatic differentiation: the
invariants' first and second variations one by one, and the assembled residual and tangent of
every law, formulation and muscle law, which must agree to round-off."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from deformed_states import LAWS, deformed_problem, residual_array

from lambdamuscle._dolfinx import dolfinx, ufl
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.fem.variations import (
    depends_outside_invariants,
    first_variation,
    second_variation,
)
from lambdamuscle.materials.isotropic import NeoHookean
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import DFMParams, HillParams

RTOL = 1e-12


def _matrix(form) -> np.ndarray:
    A = dolfinx.fem.petsc.assemble_matrix(form)
    A.assemble()
    dense = A.convert("dense").getDenseArray().copy()
    A.destroy()
    return dense


def _compare(make):
    """Residual and tangent of variations="invariant" against "automatic", at the same
    state; returns the two relative differences."""
    a, b = make("invariant"), make("automatic")
    b.w.x.array[:] = a.w.x.array
    Ra, Rb = residual_array(a), residual_array(b)
    Ka, Kb = _matrix(a.jacobian_form), _matrix(b.jacobian_form)
    return (np.abs(Ra - Rb).max() / np.abs(Rb).max(),
            np.abs(Ka - Kb).max() / np.abs(Kb).max())


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
@pytest.mark.parametrize("law", list(LAWS))
def test_invariant_variations_equal_automatic(law, formulation):
    dr, dk = _compare(lambda v: deformed_problem(law, formulation, variations=v))
    assert dr < RTOL and dk < RTOL, f"{law}/{formulation}: residual {dr:.1e}, tangent {dk:.1e}"


@pytest.mark.parametrize("stretch", [0.95, 1.1, 1.3])
def test_blemker_variations_in_each_fibre_branch(stretch):
    dr, dk = _compare(lambda v: deformed_problem("blemker", "mixed", stretch=stretch,
                                                 variations=v))
    assert dr < RTOL and dk < RTOL


@pytest.mark.parametrize("cell_type", ["tetra", "tetra10"])
def test_invariant_variations_on_tetrahedra(cell_type):
    dr, dk = _compare(lambda v: deformed_problem("trans-iso-mooney-rivlin", "mixed",
                                                 cell_type=cell_type, variations=v))
    assert dr < RTOL and dk < RTOL


def _dynamic_muscle(law):
    def attach(pr):
        m = pr.add_muscle(Muscle("m", "all", law), dynamic=True)
        m.points.dt.value = 1e-3
        # a previous stretch different from the current one: the rate terms are active
        m.points.lam_n.x.array[:] = 1.05
        law_state = m.stress_law
        if isinstance(law, DFMParams):
            law_state.s_n.x.array[:] = 200.0
            law_state.lam_hist.x.array[:] = 1.02
            law_state.lamdot_hist.x.array[:] = 3.0
            law_state.theta.value = 0.4
            law_state.implicit_rate.value = 0.5
    return attach


MUSCLES = {
    "dfm-static": lambda pr: pr.add_muscle(Muscle("m", "all", DFMParams(
        sigma_max=1e4, lambda_star=0.9, k=5.0, cap="hill"))),
    "dfm-dynamic": _dynamic_muscle(DFMParams(sigma_max=1e4, lambda_star=0.9, k=5.0,
                                             reflex_damping=0.02, tau=0.01, delay=0.01,
                                             cap="hard")),
    "hill-dynamic": _dynamic_muscle(HillParams(sigma_max=1e4, activation=0.6)),
}


@pytest.mark.parametrize("muscle", list(MUSCLES))
def test_muscle_fibre_stress_variations_equal_automatic(muscle):
    dr, dk = _compare(lambda v: deformed_problem("mooney-rivlin", "mixed", variations=v,
                                                 muscles=[MUSCLES[muscle]]))
    assert dr < RTOL and dk < RTOL, f"{muscle}: residual {dr:.1e}, tangent {dk:.1e}"


@dataclass
class _CbarNeoHookean(NeoHookean):
    """neo-Hookean written with Cbar itself (not through the invariants)."""

    name: ClassVar[str] = "cbar-neo-hookean"

    def deviatoric_energy(self, kin, c):
        return 0.5 * c["mu"] * (ufl.tr(kin.Cbar) - 3.0)


def test_energy_outside_the_invariants_falls_back_to_automatic():
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.mesh.generators import box_mesh

    def make(v):
        fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2))
        pr = SolidProblem(fm, [MaterialRegion("all", _CbarNeoHookean(mu=1e3, kappa=1e5))],
                          variations=v)
        pr.build()
        return pr

    a = make("invariant")
    kin = a.kinematics()
    assert depends_outside_invariants(ufl.tr(kin.Cbar), kin, a.w)
    assert not depends_outside_invariants(kin.I1bar * kin.J, kin, a.w)
    assert not depends_outside_invariants(3.0, kin, a.w)


def test_fallback_tangent_equals_automatic():
    """A law written with Cbar (invisible to the invariant calculus) still gets its exact
    tangent: that term goes to UFL's automatic derivative."""
    from lambdamuscle.fem.boundary import Dirichlet
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.mesh.generators import box_mesh

    def make(v):
        fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 2, 2, 2))
        pr = SolidProblem(fm, [MaterialRegion("all", _CbarNeoHookean(mu=1e3, kappa=1e5))],
                          dirichlet=[Dirichlet("xmin", 0)], variations=v)
        pr.build()
        pr.interpolate_displacement(lambda x: np.vstack([0.2 * x[0] + 0.1 * x[1],
                                                         50.0 * x[2] ** 2, -0.1 * x[2]]))
        return pr

    dr, dk = _compare(make)
    assert dr < RTOL and dk < RTOL


def test_unknown_variations_setting_is_refused():
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.materials.isotropic import NeoHookean
    from lambdamuscle.mesh.generators import box_mesh

    fm = create_fe_mesh(box_mesh(1.0, 1.0, 1.0, 1, 1, 1))
    with pytest.raises(ValueError, match="variations = 'symbolic': allowed are invariant"):
        SolidProblem(fm, [MaterialRegion("all", NeoHookean(mu=1.0, kappa=1e3))],
                     variations="symbolic")


@pytest.mark.parametrize("name", ["I1", "K2", "I4", "I5", "J"])
def test_invariant_variations_equal_derivatives(name):
    """Dx[A] = dx/dF : A and D2x[A, B] = d(Dx[A])/dF : B, on a deformed block with constant
    random directions A and B."""
    pr = deformed_problem("blemker", "displacement")
    kin = pr.kinematics()
    rng = np.random.default_rng(11)
    A = ufl.as_matrix(rng.standard_normal((3, 3)).tolist())
    B = ufl.as_matrix(rng.standard_normal((3, 3)).tolist())
    x = kin.invariants[name]
    g = first_variation(name, kin, A)
    pairs = [(g, ufl.inner(ufl.diff(x, kin.F), A)),
             (second_variation(name, kin, A, B), ufl.inner(ufl.diff(g, kin.F), B))]
    for closed, automatic in pairs:
        vals = [dolfinx.fem.assemble_scalar(dolfinx.fem.form(e * ufl.dx(domain=pr.mesh)))
                for e in (closed, automatic)]
        assert abs(vals[0] - vals[1]) <= 1e-12 * abs(vals[1]), (name, vals)
