"""Nonlinear and linear solvers: Newton-Raphson with line search and kept tangents, the
reduced linear systems, load and time stepping with cut-back."""

from lambdamuscle._lazy import lazy_exports, names_from

_EXPORTS = {
    **names_from("lambdamuscle.solvers.newton", "NewtonOptions", "NewtonResult",
                 "NewtonSolver"),
    **names_from("lambdamuscle.solvers.stepping", "StepControl", "StepFailedError",
                 "StepSummary", "run_steps"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
