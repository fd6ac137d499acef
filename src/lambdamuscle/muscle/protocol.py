"""The protocol of an active muscle law (pure Python: the 1D twins use the same parameter
classes without DOLFINx).

``ActiveLaw.realise(points)`` returns the law's :class:`ActiveStress` on a muscle's quadrature
points (:class:`lambdamuscle.muscle.active.MusclePoints`): s(lam) in UFL, and its state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lambdamuscle.muscle.active import MusclePoints


class ActiveStress(ABC):
    """A law's FE realisation on a muscle (see the module docstring)."""

    @abstractmethod
    def stress(self, lam):
        """s(lam) in UFL (Pa per reference area along the fibre)."""

    def on_time(self, t: float) -> None:  # noqa: B027 (optional hook)
        """Set commands and step constants for a solve at time t (t_n, dt are set)."""

    def on_commit(self, t: float) -> None:  # noqa: B027 (optional hook)
        """The step to t converged; ``points.lam_n`` still holds the stretch at t_n and
        ``points.current_stretch()`` the one at t."""

    #: the UFL constant of the law's command (the DFM's lambda*, Hill's activation), set
    #: from the command signal at each time; None for a law without one. The inverse
    #: problems differentiate the residual with respect to it.
    command_constant = None

    def save(self) -> dict:
        """The law's state (NumPy arrays and numbers), for checkpoints and cut-back."""
        return {}

    def restore(self, state: dict) -> None:  # noqa: B027 (optional hook)
        """Restore what :meth:`save` returned."""


class ActiveLaw(ABC):
    """A muscle law's parameters (a dataclass), able to realise itself on a muscle."""

    name: str = "active"

    @abstractmethod
    def realise(self, points: MusclePoints) -> ActiveStress:
        """The FE state of this law on ``points``."""
