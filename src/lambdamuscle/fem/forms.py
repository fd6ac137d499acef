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

from dataclasses import dataclass, field

from lambdamuscle._dolfinx import ufl
from lambdamuscle.fem.parameters import symbolic_copy
from lambdamuscle.fem.variations import (
    StressTerm,
    depends_outside_invariants,
    direction_integrand,
    invariant_coefficients,
    tangent_ingredients,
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


@dataclass
class TangentSplit:
    """The tangent K split as K = rest + sum over regions of int_region Grad v : C : Grad du
    (:func:`residual_forms` with ``split=True``): ``rest`` the UFL form of the remainder
    (None where it is empty), ``parts`` per region (the subdomain ids of its measure, the
    UFL vector of its tangent's ingredients: ``variations.tangent_ingredients`` of its
    closed-form terms, then K = J^-1 (9) and |det J|), from which the element matrix of the
    part is

        A_(3i+a)(3j+b) = sum_q w_q |det J| grad phi_i . C_a.b. grad phi_j,
        grad phi_i = K^T D phi_i

    (D: reference derivatives of the displacement basis; ``fem.matrix_assembly``)."""

    rest: object = None
    parts: list = field(default_factory=list)


def _ids(measure) -> tuple:
    sid = measure.subdomain_id()
    return tuple(sid) if isinstance(sid, tuple) else (sid,)


class _StripVariables(ufl.corealg.multifunction.MultiFunction):
    expr = ufl.corealg.multifunction.MultiFunction.reuse_if_untouched

    def variable(self, o, e, label):
        return e


def _ingredients(terms, kin, mesh, coefficients):
    """tangent_ingredients, then K = J^-1 (9, K_MJ row-major) and |det J| (52 values),
    without ``ufl.variable`` wrappers: FFCx's signature of an expression (its JIT cache key)
    numbers the variables' labels by the count of labels made in the process before, so an
    expression with variables would be compiled anew in every process that made another
    number of them first (a form's signature renumbers them)."""
    from ufl.corealg.map_dag import map_expr_dag

    K = ufl.JacobianInverse(mesh)
    v = tangent_ingredients(terms, kin, coefficients)
    vec = ufl.as_vector([v[i] for i in range(v.ufl_shape[0])]
                        + [K[m, j] for m in range(3) for j in range(3)]
                        + [abs(ufl.JacobianDeterminant(mesh))])
    return map_expr_dag(_StripVariables(), vec)


def _region_residual(pr, tag: int, kin, p, dp, v, du, split: TangentSplit | None = None):
    """(closed-form R, closed-form K, UFL-differentiated R) of a region's stresses; with
    ``split``, the region's material tangent goes to ``split.parts`` and the rest of its
    closed-form K (the direction part, the muscles on sets of their own) as a fourth value."""
    dx = pr.dx(tag)
    if pr.variations == "automatic":
        out = (0, 0, ufl.inner(pr.first_piola(tag, kin, p), ufl.grad(v)) * dx)
        return out + (None,) if split is not None else out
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
    coefficients = invariant_coefficients(closed, kin)  # formed once: R, K and the split
    rc, kc = variation_integrands(closed, kin, ufl.grad(v), ufl.grad(du), coefficients)
    rc, kc = rc * dx, kc * dx
    rest = 0
    if split is not None:
        d = direction_integrand(closed, kin, ufl.grad(v))
        rest = 0 if isinstance(d, int) else d * dx
        split.parts.append((_ids(dx), _ingredients(closed, kin, pr.mesh, coefficients)))
    if not isinstance(rm, int):   # muscles on sets of their own: on their cells only
        rc, kc = rc + rm * pr.dx.muscles(tag), kc + km * pr.dx.muscles(tag)
        rest = rest + km * pr.dx.muscles(tag)
    return (rc, kc, R, rest) if split is not None else (rc, kc, R)


def residual_forms(pr, split: bool = False):
    """(R, K): the residual form and its exact tangent; ``split``: (R, K, TangentSplit), or
    (R, K, None) with ``variations = "automatic"`` (no closed-form material tangent)."""
    u, p, Jt = pr.fields()
    tests = ufl.TestFunctions(pr.W) if pr.mixed else (ufl.TestFunction(pr.W),)
    v = tests[0]
    dw = ufl.TrialFunction(pr.W)
    du, dp = (ufl.split(dw)[0], ufl.split(dw)[1]) if pr.mixed else (dw, None)
    kin = pr.kinematics(u)
    closed_R, closed_K, R = 0, 0, 0
    sp = TangentSplit() if split and pr.variations != "automatic" else None
    rest = 0
    for tag, region in enumerate(pr.regions):
        out = _region_residual(pr, tag, kin, p if pr.mixed else None, dp, v, du, sp)
        rc, kc, r = out[:3]
        closed_R, closed_K, R = closed_R + rc, closed_K + kc, R + r
        if sp is not None:
            rest = rest + out[3]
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
        dR = ufl.derivative(R, pr.w, dw)
        closed_K = closed_K + dR
        rest = rest + dR
    R, K = closed_R + R, closed_K
    if not split:
        return R, K
    if sp is not None:
        sp.rest = None if isinstance(rest, int) else rest
    return R, K, sp
