"""Closed-form first and second variations of stresses given through invariants.

A stress term ``s dphi/dF`` (an energy: s = 1, phi = W; a fibre stress: phi = lam_bar; the
pressure: s = p, phi = J), where s and phi are functions of the five primitive invariants
x = (I1, K2, I4, I5, J) of ``materials.kinematics``, has the residual and tangent integrands

    R[dF]      = sum_k a_k  Dx_k[dF]
    K[dF, DF]  = sum_k a_k  D2x_k[dF, DF] + sum_kl b_kl Dx_k[dF] Dx_l[DF] + Ds[DF] Dphi[dF]

    a_k  = s phi_k,      b_kl = s_l phi_k + s phi_kl      (subscripts: d/dx)

with dF = Grad v (test), DF = Grad du (trial) and Ds the part of the derivative of s that is
not through the invariants (the pressure field's own trial function). The variations of the
invariants, with dC[A] = A^T F + F^T A, are

    I1 = F:F          DI1 = 2 F:A                 D2I1 = 2 A:B
    K2 = C:C          DK2 = 2 C:dC[A]             D2K2 = 2 dC[A]:dC[B] + 4 C:(A^T B)
    I4 = a0.C a0      DI4 = 2 (F a0).(A a0)       D2I4 = 2 (A a0).(B a0)
    I5 = |C a0|^2     DI5 = 2 (C a0).(dC[A] a0)   D2I5 = 2 (dC[A] a0).(dC[B] a0)
                                                         + 2 (C a0).((A^T B + B^T A) a0)
    J = det F         DJ  = cof F : A             D2J  = J (tr(F^-1 A) tr(F^-1 B)
                                                              - tr(F^-1 B F^-1 A))

D2J is evaluated without F^-1, from det being trilinear in the columns F_j of F:
D2J[A, B] = sum of the six triple products [X_1, Y_2, Z_3] with {X, Y, Z} = {A, B, F}.

(e.g. Holzapfel, Nonlinear Solid Mechanics, 2000, sections 6.6-6.7). The scalar derivatives
phi_k, phi_kl, s_l are UFL's (``ufl.diff`` with respect to the invariant variables).

This is the same tangent UFL builds by differentiating the stress tensor twice with respect to
F (the tests compare the assembled matrices to round-off), but its generated kernel is much
shorter.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from lambdamuscle._dolfinx import ufl
from lambdamuscle.fem.powers import rewrite_expressions
from lambdamuscle.materials.kinematics import Kinematics


@dataclass
class StressTerm:
    """The stress ``s dphi/dF``.

    ``s_direction``: the derivative of ``s`` along the trial function that does not go through
    the invariants (for s = p, the pressure's trial function), or None when s depends on the
    state only through the invariants.
    """

    s: object
    phi: object
    s_direction: object = None


def _expanded(e):
    return ufl.algorithms.expand_derivatives(e)


def _is_zero(e) -> bool:
    return isinstance(e, ufl.classes.Zero)


def depends_outside_invariants(expr, kin: Kinematics, state) -> bool:
    """Whether ``expr`` depends on the coefficient ``state`` other than through the primitive
    invariant variables of ``kin`` (then its closed-form variations would be incomplete)."""
    if isinstance(expr, int | float):
        return False
    labels = {v.label() for v in kin.invariants.values()}
    stack, seen = [expr], set()
    while stack:
        o = stack.pop()
        if id(o) in seen:
            continue
        seen.add(id(o))
        if isinstance(o, ufl.classes.Variable) and o.label() in labels:
            continue
        if o is state:
            return True
        stack.extend(o.ufl_operands)
    return False


def _column(M, j: int):
    return ufl.as_vector([M[i, j] for i in range(3)])


def _triple(a, b, c):
    return ufl.dot(a, ufl.cross(b, c))


def _second_variation_det(F, A, B):
    """D2 det[A, B] = sum over the six placements of A and B in two of the three columns:
    det is trilinear in the columns F_1, F_2, F_3 (no inverse, no division)."""
    f, a, b = ([_column(M, j) for j in range(3)] for M in (F, A, B))
    return (_triple(a[0], b[1], f[2]) + _triple(b[0], a[1], f[2])
            + _triple(a[0], f[1], b[2]) + _triple(b[0], f[1], a[2])
            + _triple(f[0], a[1], b[2]) + _triple(f[0], b[1], a[2]))


def _dC(kin: Kinematics, A):
    return A.T * kin.F + kin.F.T * A


def first_variation(name: str, kin: Kinematics, A):
    """Dx[A]: the directional derivative of the primitive invariant ``name`` along A."""
    F = kin.F
    if name == "I1":
        return 2.0 * ufl.inner(F, A)
    if name == "K2":
        return 2.0 * ufl.inner(kin.C, _dC(kin, A))
    if name == "I4":
        return 2.0 * ufl.dot(F * kin.a0, A * kin.a0)
    if name == "I5":
        return 2.0 * ufl.dot(kin.C * kin.a0, _dC(kin, A) * kin.a0)
    if name == "J":
        return ufl.inner(ufl.cofac(F), A)
    raise KeyError(f"unknown invariant {name!r}")


def second_variation(name: str, kin: Kinematics, A, B):
    """D2x[A, B]: the second directional derivative of the invariant ``name``."""
    if name == "I1":
        return 2.0 * ufl.inner(A, B)
    if name == "K2":
        return 2.0 * ufl.inner(_dC(kin, A), _dC(kin, B)) + 4.0 * ufl.inner(kin.C, A.T * B)
    if name == "I4":
        return 2.0 * ufl.dot(A * kin.a0, B * kin.a0)
    if name == "I5":
        a0 = kin.a0
        return (2.0 * ufl.dot(_dC(kin, A) * a0, _dC(kin, B) * a0)
                + 2.0 * ufl.dot(kin.C * a0, (A.T * B + B.T * A) * a0))
    if name == "J":
        return _second_variation_det(kin.F, A, B)
    raise KeyError(f"unknown invariant {name!r}")


def _scalar_derivative(e, x):
    if isinstance(e, int | float):
        return ufl.classes.Zero()
    return _expanded(ufl.diff(e, x))


class _Derivatives:
    """d e / d x of scalar expressions with respect to invariant variables, as
    :func:`_scalar_derivative` gives them, with less symbolic work: each expression is lowered
    (``apply_algebra_lowering``) once, not once per derivative (a derivative is lowered
    already), and a derivative with respect to a variable that does not occur in the
    expression is zero without a traversal by ``apply_derivatives``."""

    def __init__(self) -> None:
        self._lowered: dict = {}
        self._labels: dict = {}

    def _prepare(self, e):
        key = id(e)
        if key not in self._lowered:
            from ufl.algorithms.apply_algebra_lowering import apply_algebra_lowering
            from ufl.corealg.traversal import unique_pre_traversal

            low = apply_algebra_lowering(e)
            self._lowered[key] = (e, low)  # e kept: its id stays unique
            self._labels[key] = {o.ufl_operands[1] for o in unique_pre_traversal(low)
                                 if isinstance(o, ufl.classes.Variable)}
        return self._lowered[key][1], self._labels[key]

    def __call__(self, e, x):
        if isinstance(e, int | float) or _is_zero(e):
            return ufl.classes.Zero()
        from ufl.algorithms.apply_derivatives import apply_derivatives

        low, labels = self._prepare(e)
        if x.label() not in labels:
            return ufl.classes.Zero()
        return apply_derivatives(ufl.diff(low, x))


def variation_integrands(terms: Sequence[StressTerm] | Iterable[StressTerm], kin: Kinematics,
                         A, B, coefficients: tuple[dict, dict] | None = None):
    """(R, K): the residual integrand (linear in the test gradient A) and the tangent integrand
    (bilinear in A and the trial gradient B) of the sum of ``terms``; ``coefficients``: their
    :func:`invariant_coefficients` where already formed (they are formed here otherwise)."""
    terms = list(terms)
    names = list(kin.invariants)
    a, b = invariant_coefficients(terms, kin) if coefficients is None else coefficients
    direction = direction_integrand(terms, kin, A)
    gA = {k: first_variation(k, kin, A) for k in names}
    gB = {k: first_variation(k, kin, B) for k in names}
    R = 0
    K = direction
    for k in names:
        if isinstance(a[k], int):
            continue
        R = R + a[k] * gA[k]
        K = K + a[k] * second_variation(k, kin, A, B)
    # sum_k Dx_k[A] (sum_m b_km Dx_m[B]): the inner sums first, so that the generated kernel
    # forms 9 trial-side coefficients per invariant instead of 81 per (k, m) pair
    inner: dict[str, object] = {}
    for (k, m), coeff in b.items():
        inner[k] = inner.get(k, 0) + coeff * gB[m]
    for k, t in inner.items():
        K = K + gA[k] * t
    return R, K


def direction_integrand(terms: Sequence[StressTerm] | Iterable[StressTerm], kin: Kinematics, A):
    """sum_t Ds_t[DF] Dphi_t[dF]: the part of the tangent integrand of ``terms`` that is not
    bilinear in the two gradients (the pressure's own trial function times cof F : A);
    0 when no term has an ``s_direction``."""
    x = kin.invariants
    out = 0
    for t in terms:
        if t.s_direction is None:
            continue
        dphi = 0
        for k in x:
            phi_k = _scalar_derivative(t.phi, x[k])
            if not _is_zero(phi_k):
                dphi = dphi + phi_k * first_variation(k, kin, A)
        out = out + t.s_direction * dphi
    return out


def invariant_coefficients(terms: Sequence[StressTerm] | Iterable[StressTerm],
                           kin: Kinematics) -> tuple[dict, dict]:
    """(a, b): the coefficients a_k and b_kl of the module docstring, by invariant name
    (a[k] 0, pairs absent where they vanish)."""
    x = kin.invariants
    names = list(x)
    a = dict.fromkeys(names, 0)
    b: dict[tuple[str, str], object] = {}
    diff = _Derivatives()
    for t in terms:
        phi_k = {k: diff(t.phi, x[k]) for k in names}
        s_l = {k: diff(t.s, x[k]) for k in names}
        second: dict[tuple[str, str], object] = {}  # phi_km = phi_mk: each pair once
        for i, k in enumerate(names):
            for m in names[i:]:
                second[(k, m)] = second[(m, k)] = diff(phi_k[k], x[m])
        for k in names:
            if _is_zero(phi_k[k]):
                continue
            a[k] = a[k] + t.s * phi_k[k]
            for m in names:
                phi_km = second[(k, m)]
                term = 0
                if not _is_zero(s_l[m]):
                    term = s_l[m] * phi_k[k]
                if not _is_zero(phi_km):
                    term = term + t.s * phi_km
                if not isinstance(term, int):
                    b[(k, m)] = b.get((k, m), 0) + term
    # the powers J^(k/3) of the derivatives through one cube root (fem.powers)
    na = len(a)
    values = rewrite_expressions(list(a.values()) + list(b.values()))
    return dict(zip(a, values[:na], strict=True)), dict(zip(b, values[na:], strict=True))


#: the order of the primitive invariants in :func:`tangent_ingredients`
INGREDIENT_INVARIANTS = ("I1", "K2", "I4", "I5", "J")
#: the length of :func:`tangent_ingredients`' vector
INGREDIENTS = 9 + 3 + 5 + 25


def tangent_ingredients(terms: Sequence[StressTerm] | Iterable[StressTerm], kin: Kinematics,
                        coefficients: tuple[dict, dict] | None = None):
    """The vector (F (9, row-major), a0 (3; 0 without fibres), a_k (5), b_kl (25, row-major))
    with k, l in the order I1, K2, I4, I5, J (0 where absent) from which the material tangent
    of the bilinear part of the tangent integrand (all but the direction part) follows,

        C_aJbL = sum_k a_k d2x_k/dF_aJ dF_bL + sum_kl b_kl (dx_k/dF_aJ) (dx_l/dF_bL),

    K[A, B] = A : C : B, with the closed-form derivatives of the invariants (module
    docstring; in components in ``fem.jit``'s ``lm_material_tangent``). ``coefficients``: as
    for :func:`variation_integrands` (the direction parts do not enter them)."""
    a, b = invariant_coefficients(terms, kin) if coefficients is None else coefficients
    F = kin.F
    out = [F[i, j] for i in range(3) for j in range(3)]
    out += [kin.a0[i] for i in range(3)] if kin.a0 is not None else [0.0] * 3
    out += [a.get(k, 0) for k in INGREDIENT_INVARIANTS]
    out += [b.get((k, m), 0) for k in INGREDIENT_INVARIANTS for m in INGREDIENT_INVARIANTS]
    return ufl.as_vector([0.0 if isinstance(e, int) else e for e in out])
