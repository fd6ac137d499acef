"""fem.powers: x^(k/3) through one cube root and small integer powers as products give
pow's values to a few ulp, keep NaN for a negative base, leave other powers alone, and
are switched off by LAMBDAMUSCLE_POWERS=0; a Blemker problem's forms keep one cube root."""

from __future__ import annotations

import numpy as np
from ufl.corealg.traversal import unique_pre_traversal

import lambdamuscle as lm
from lambdamuscle._dolfinx import dolfinx, ufl
from lambdamuscle.fem import powers
from lambdamuscle.fem.jit import compile_expression

EXPONENTS = (-1 / 3, -2 / 3, -4 / 3, -5 / 3, -7 / 3, -8 / 3, 2 / 3, 4 / 3, 5 / 3, 2, 3, -3, 4,
             2.5, 0.5)


def _fractional_powers(e) -> set:
    """The distinct (base, exponent) Power nodes with a non-integer exponent."""
    out = set()
    for o in unique_pre_traversal(e):
        if isinstance(o, ufl.classes.Power):
            v = float(o.ufl_operands[1])
            if v != int(v):
                out.add((repr(o.ufl_operands[0]), v))
    return out


def _values(sign: float):
    mesh = lm.create_fe_mesh(lm.box_mesh(1.0, 1.0, 1.0, 1, 1, 1)).mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    f = dolfinx.fem.Function(V)
    f.interpolate(lambda x: sign * (0.3 + x[0] + 2.0 * x[1] * x[2]))
    e = ufl.as_vector([f ** c for c in EXPONENTS] + [f])
    r = powers.rewrite(e)
    pts = np.array([[0.1, 0.2, 0.3], [0.7, 0.9, 0.4], [0.5, 0.5, 0.5]])
    cells = np.array([0], dtype=np.int32)
    a = compile_expression(r, pts).eval(mesh, cells).reshape(3, -1)
    return e, r, a


def test_rewritten_powers_equal_pow():
    e, r, a = _values(1.0)
    x = a[:, -1]
    ref = np.power.outer(x, np.array(EXPONENTS))
    assert np.allclose(a[:, :-1], ref, rtol=1e-14, atol=0.0)
    # one cube root of the base is left (and the untouched 2.5 and 0.5)
    kept = {v for _, v in _fractional_powers(r)}
    assert kept == {1.0 / 3.0, 2.5, 0.5}
    assert len(_fractional_powers(e)) == 11


def test_negative_base_keeps_nan():
    _, _, a = _values(-1.0)
    for i, c in enumerate(EXPONENTS):
        if c != int(c):
            assert np.all(np.isnan(a[:, i])), c
        else:
            assert np.all(np.isfinite(a[:, i])), c


def test_switched_off(monkeypatch):
    monkeypatch.setenv("LAMBDAMUSCLE_POWERS", "0")
    x = ufl.variable(ufl.as_ufl(2.0))
    e = x ** (-2.0 / 3.0)
    assert powers.rewrite(e) is e


def _form_exponents(form) -> set:
    from ufl.algorithms import expand_derivatives

    out = set()
    for integral in expand_derivatives(form).integrals():
        out |= {v for _, v in _fractional_powers(integral.integrand())}
    return out


def test_problem_forms_take_one_cube_root(monkeypatch):
    """The powers are rewritten on the invariant coefficients (fem.variations): a Blemker
    problem's residual and tangent keep x^(1/3) alone; without the rewrite they hold J^(k/3)
    for several k."""

    def forms():
        mesh = lm.create_fe_mesh(lm.box_mesh(1.0, 1.0, 1.0, 1, 1, 1))
        pr = lm.SolidProblem(mesh, [lm.MaterialRegion("all", lm.Blemker(g1=500.0, g2=700.0,
                                                                          kappa=1e6))],
                             fibres=(1.0, 0.0, 0.0), dirichlet=[lm.Dirichlet("xmin", 0)])
        return pr._forms()

    for form in forms():
        assert _form_exponents(form) == {1.0 / 3.0}
    monkeypatch.setenv("LAMBDAMUSCLE_POWERS", "0")
    for form in forms():
        assert len(_form_exponents(form)) >= 4
