"""Nonlinear solvers: Newton-Raphson with line search, and load/time stepping with cut-back."""
