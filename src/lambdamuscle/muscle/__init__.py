"""Active muscle laws: the Distributed Feldman Model (DFM) and the Hill-type active stress,
the protocol a law implements, their command signals, activation dynamics,
per-quadrature-point history and 1D twins."""

from lambdamuscle._lazy import lazy_exports, names_from

_EXPORTS = {
    **names_from("lambdamuscle.muscle.params", "DFMParams", "HillParams", "C_LITERATURE",
                 "MuscleParameterError", DFM="DFMParams", Hill="HillParams"),
    **names_from("lambdamuscle.muscle.protocol", "ActiveLaw", "ActiveStress"),
    **names_from("lambdamuscle.muscle.active", "MusclePoints"),
    **names_from("lambdamuscle.muscle.fe_muscle", "Muscle", "FEMuscle", "MuscleError"),
    **names_from("lambdamuscle.muscle.signals", "PiecewiseLinear", "FunctionSignal",
                 "read_table", "as_signal", "feldman_rc", "SignalError"),
    **names_from("lambdamuscle.muscle.lumped", "LumpedMuscle", "pair_equilibrium",
                 "pair_stiffness", "simulate_pair", "rc_pair"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
