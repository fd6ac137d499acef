"""The residual and tangent forms of a :class:`~lambdamuscle.fem.solid.SolidProblem`.

Total Lagrangian; the mixed residuals (R_u, R_p, R_J) or R_u alone (see the problem's module
docstring). Per region, the material stresses are terms s dphi/dF
(:class:`~lambdamuscle.fem.variations.StressTerm`): the deviatoric energy, the fibre stress
s(lam_bar) (the law's and the muscles') and the pressure. With ``variations="invariant"`` they
are varied in closed form; a term that depends on the state outside the invariants, and the
p and J rows, surface terms and added residual terms (inertia, damping) are differentiated
by UFL.
"""

from __future__ import annotations

from lambdamuscle._dolfinx import ufl
from lambdamuscle.fem.parameters import symbolic_copy
from lambdamuscle.fem.variations import (
    StressTerm,
    depends_outside_invariants,
    variation_integrands,
)
from lambdamuscle.materials.base import volumetric_pressure
from lambdamuscle.materials.kinematics import Kinematics


def material_terms(pr, region: int, kin: Kinematics, p=None, dp=None) -> list[StressTerm]:
    """The stresses of a region as terms s dphi/dF: the deviatoric energy (s = 1), the
    fibre stress (phi = lam_bar) and the pressure (phi = J; s = p, or U'(J) when p is
    None). ``dp``: the pressure's trial function (its own derivative). The law is
    evaluated on its symbolic copy (its numbers are the region's constants)."""
    c = pr.constants[region]
    mat = symbolic_copy(pr.regions[region].material, c)
    terms = [StressTerm(1.0, mat.deviatoric_energy(kin, c))]
    s = mat.fibre_stress(kin.lam_bar, c) if mat.has_fibres else None
    for term in pr.fibre_terms.get(region, []):
        extra = term(kin)
        s = extra if s is None else s + extra
    if s is not None:
        terms.append(StressTerm(s, kin.lam_bar))
    terms += [term(kin) for term in pr.fibre_field_terms.get(region, [])]
    if p is None:
        terms.append(StressTerm(volumetric_pressure(kin.J, c["kappa"], mat.volumetric), kin.J))
    else:
        terms.append(StressTerm(p, kin.J, s_direction=dp))
    return terms


def _region_residual(pr, tag: int, kin, p, dp, v, du):
    """(closed-form R, closed-form K, UFL-differentiated R) of a region's stresses."""
    dx = pr.dx(tag)
    if pr.variations == "automatic":
        return 0, 0, ufl.inner(pr.first_piola(tag, kin, p), ufl.grad(v)) * dx
    closed, R, rm, km = [], 0, 0, 0
    for t in material_terms(pr, tag, kin, p, dp):
        own = getattr(t, "kin", None)  # a FibreFieldTerm: varied with its own kinematics
        if own is not None and not depends_outside_invariants(t.s, own, pr.w):
            r_own, k_own = variation_integrands([t], own, ufl.grad(v), ufl.grad(du))
            rm, km = rm + r_own, km + k_own
        elif own is not None:
            R = R + ufl.inner(t.s * ufl.diff(t.phi, kin.F), ufl.grad(v)) * pr.dx.muscles(tag)
        elif t.s_direction is None and (depends_outside_invariants(t.s, kin, pr.w)
                                      or depends_outside_invariants(t.phi, kin, pr.w)):
            R = R + ufl.inner(t.s * ufl.diff(t.phi, kin.F), ufl.grad(v)) * dx
        else:
            closed.append(t)
    rc, kc = variation_integrands(closed, kin, ufl.grad(v), ufl.grad(du))
    rc, kc = rc * dx, kc * dx
    if not isinstance(rm, int):   # muscles on sets of their own: on their cells only
        rc, kc = rc + rm * pr.dx.muscles(tag), kc + km * pr.dx.muscles(tag)
    return rc, kc, R


def residual_forms(pr):
    """(R, K): the residual form and its exact tangent."""
    u, p, Jt = pr.fields()
    tests = ufl.TestFunctions(pr.W) if pr.mixed else (ufl.TestFunction(pr.W),)
    v = tests[0]
    dw = ufl.TrialFunction(pr.W)
    du, dp = (ufl.split(dw)[0], ufl.split(dw)[1]) if pr.mixed else (dw, None)
    kin = pr.kinematics(u)
    closed_R, closed_K, R = 0, 0, 0
    for tag, region in enumerate(pr.regions):
        rc, kc, r = _region_residual(pr, tag, kin, p if pr.mixed else None, dp, v, du)
        closed_R, closed_K, R = closed_R + rc, closed_K + kc, R + r
        if pr.mixed:
            dx = pr.dx(tag)
            q, r = tests[1], tests[2]
            kappa = pr.constants[tag]["kappa"]
            R = R + (kin.J - Jt) * q * dx
            R = R + (volumetric_pressure(Jt, kappa, region.material.volumetric) - p) * r * dx
    R = R + pr.surface.form(kin, u, v)
    for builder in pr.residual_terms:
        R = R + builder(pr, u, v)
    if isinstance(R, ufl.Form):
        closed_K = closed_K + ufl.derivative(R, pr.w, dw)
    return closed_R + R, closed_K
