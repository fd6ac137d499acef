"""The few maths operations the muscle laws need, for NumPy (1D twins, plots, oracles) and for
UFL (the FE forms), so one definition of each law serves both."""

from __future__ import annotations

import numpy as np

from lambdamuscle._dolfinx import ufl


class NumpyOps:
    exp = staticmethod(np.exp)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def where(cond, a, b):
        return np.where(cond, a, b)

    @staticmethod
    def lt(a, b):
        return np.less(a, b)

    @staticmethod
    def le(a, b):
        return np.less_equal(a, b)

    @staticmethod
    def max(a, b):
        return np.maximum(a, b)

    @staticmethod
    def min(a, b):
        return np.minimum(a, b)

    @staticmethod
    def pow(a, n):
        return np.power(a, n)


class UflOps:
    exp = staticmethod(ufl.exp)
    sqrt = staticmethod(ufl.sqrt)

    @staticmethod
    def where(cond, a, b):
        return ufl.conditional(cond, a, b)

    @staticmethod
    def lt(a, b):
        return ufl.lt(a, b)

    @staticmethod
    def le(a, b):
        return ufl.le(a, b)

    @staticmethod
    def max(a, b):
        return ufl.max_value(a, b)

    @staticmethod
    def min(a, b):
        return ufl.min_value(a, b)

    @staticmethod
    def pow(a, n):
        return a**n


NP = NumpyOps()
UFL = UflOps()
