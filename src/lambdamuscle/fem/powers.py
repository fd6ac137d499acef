"""Fractional powers of one base written through its cube root.

The isochoric invariants (I1bar = J^(-2/3) I1, lam_bar = J^(-1/3) lam, ...) and their
derivatives give the generated kernels many powers of J with exponents k/3: J^(-1/3),
J^(-2/3), J^(-4/3), J^(-5/3), J^(-7/3), J^(-8/3), ..., each a call of the C library's
``pow`` at every quadrature point (a few tens of ns each: in the Blemker tangent's kernel
the largest share of its scalar code's time). Here every such power of a base x is
rewritten as

    x^(k/3) = x^q r^m,   r = x^(1/3),   k = 3 q + m,  m in {0, 1, 2}

with x^q a product (q < 0: one division), so that a kernel calls ``pow`` once per base. Small
integer powers x^n (2 <= |n| <= 4) become products as well. Results change by round-off only
(a few ulp); x <= 0 still gives what ``pow`` gives (NaN for x < 0: r = pow(x, 1/3)), so an
inverted element keeps its NaN. ``LAMBDAMUSCLE_POWERS=0`` turns it off (to compare).
"""

from __future__ import annotations

import os

from lambdamuscle._dolfinx import ufl

_MAX_INT = 4


def enabled() -> bool:
    return os.environ.get("LAMBDAMUSCLE_POWERS", "1").strip() not in ("0", "off", "no")


def _integer_power(x, n: int):
    """x^n for an integer n, as products (x^0 = 1)."""
    if n == 0:
        return ufl.as_ufl(1.0)
    m = abs(n)
    out = x
    for _ in range(m - 1):
        out = out * x
    return out if n > 0 else 1.0 / out


def _thirds(value: float) -> int | None:
    k = round(3.0 * value)
    if abs(3.0 * value - k) > 1e-12 * max(1.0, abs(value)) or k % 3 == 0:
        return None
    return int(k)


class _Rewrite(ufl.corealg.multifunction.MultiFunction):
    expr = ufl.corealg.multifunction.MultiFunction.reuse_if_untouched

    def power(self, o, base, exponent):
        e = o.ufl_operands[1]
        if isinstance(e, ufl.classes.ScalarValue) and not isinstance(e, ufl.classes.Zero):
            v = float(e)
            if v == int(v) and 2 <= abs(v) <= _MAX_INT:
                return _integer_power(base, int(v))
            k = _thirds(v)
            if k is not None:
                q, m = divmod(k, 3)
                r = ufl.classes.Power(base, ufl.as_ufl(1.0 / 3.0))
                out = _integer_power(base, q) if q != 0 else None
                for _ in range(m):
                    out = r if out is None else out * r
                return out
        return self.reuse_if_untouched(o, base, exponent)


def rewrite_expressions(exprs: list) -> list:
    """The expressions of ``exprs`` (UFL expressions without unexpanded derivatives, or plain
    numbers, passed through) with their powers rewritten, in one pass over their shared
    nodes; unchanged where :func:`enabled` is false."""
    if not enabled():
        return list(exprs)
    from ufl.corealg.map_dag import map_expr_dags

    where = [i for i, e in enumerate(exprs) if isinstance(e, ufl.core.expr.Expr)]
    out = list(exprs)
    for i, e in zip(where, map_expr_dags(_Rewrite(), [exprs[i] for i in where]), strict=True):
        out[i] = e
    return out


def rewrite(obj):
    """A form or an expression with its powers rewritten (module docstring); derivatives are
    expanded first. Unchanged where :func:`enabled` is false."""
    if not enabled():
        return obj
    from ufl.algorithms import expand_derivatives
    from ufl.algorithms.map_integrands import map_integrand_dags
    from ufl.corealg.map_dag import map_expr_dag

    obj = expand_derivatives(obj)
    if isinstance(obj, ufl.Form):
        return map_integrand_dags(_Rewrite(), obj)
    return map_expr_dag(_Rewrite(), obj)
