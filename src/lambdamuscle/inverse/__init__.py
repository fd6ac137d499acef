"""Inverse commands: which muscle commands (lambda*, Feldman's r and c, Hill activation) put
the quasi-static equilibrium where the researcher wants it (positions, reactions, joint
stiffness), by bounded least squares with exact sensitivities from the FE tangent."""

from lambdamuscle.inverse.controls import (
    CommandMap,
    Control,
    ControlError,
    feldman_controls,
    muscle_control,
)
from lambdamuscle.inverse.solve import InverseOptions, InverseProblem, InverseResult
from lambdamuscle.inverse.targets import Target, TargetError
from lambdamuscle.inverse.twin import pair_commands_closed_form

__all__ = ["CommandMap", "Control", "ControlError", "InverseOptions", "InverseProblem",
           "InverseResult", "Target", "TargetError", "feldman_controls", "muscle_control",
           "pair_commands_closed_form"]
