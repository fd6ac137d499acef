"""What an inverse aims at: named quantities of the quasi-static equilibrium, each with its
value and derivative with respect to the muscle commands m (from
:class:`~lambdamuscle.fem.sensitivity.EquilibriumSensitivity`).

- displacement: f * mean over a node set of u_i (f = 1; f = -1 for ``protrusion``, the
  forward displacement of the face models, whose anterior is -x), less the mean over a
  second set ``minus`` if given (an aperture): J = e^T w, dJ/dm_k = e^T dw/dm_k;
- reaction: the reaction force R_i summed over a node set (its Dirichlet rows of the
  unmodified residual): dJ/dm_k = e_D^T (K dw/dm_k + dR/dm_k);
- stiffness: dF/dx of the node set along i, F a force spread evenly over its nodes and x
  their mean displacement: k = 1 / (e^T K^-1 e), dk/dm_k = -k^2 dC/dm_k (see the
  sensitivity module).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI

__all__ = ["KINDS", "Target", "TargetError"]

KINDS = ("displacement", "reaction", "stiffness")


class TargetError(ValueError):
    """A target names an unknown node set or component, or has a non-finite value."""


@dataclass
class Target:
    """``name``: as reported; ``node_set`` and ``component`` (0, 1, 2); ``wanted`` (SI:
    m, N, N/m); ``weight`` w and ``scale`` s of its least-squares residual
    sqrt(w) (achieved - wanted) / s (s = None: |wanted|, or 1 mm, 1 N, 1 N/m at 0)."""

    name: str
    kind: str
    node_set: str
    component: int
    wanted: float
    weight: float = 1.0
    scale: float | None = None
    factor: float = 1.0
    #: displacement only: the mean over this node set is subtracted
    minus: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise TargetError(f"target {self.name!r}: kind {self.kind!r}; allowed "
                              f"{', '.join(KINDS)}")
        if self.component not in (0, 1, 2):
            raise TargetError(f"target {self.name!r}: component {self.component!r}; allowed "
                              "0, 1, 2 (x, y, z)")
        for nm in ("wanted", "weight"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise TargetError(f"target {self.name!r}: {nm} = {v!r} must be a finite number")
        if self.weight <= 0:
            raise TargetError(f"target {self.name!r}: weight = {self.weight:g} must be > 0")
        if self.minus is not None and self.kind != "displacement":
            raise TargetError(f"target {self.name!r}: a difference of node sets is a "
                              "displacement target")
        if self.scale is not None and not self.scale > 0:
            raise TargetError(f"target {self.name!r}: scale = {self.scale!r} must be > 0")
        self.wanted = float(self.wanted)

    @property
    def residual_scale(self) -> float:
        if self.scale is not None:
            return float(self.scale)
        if self.wanted != 0.0:
            return abs(self.wanted)
        return {"displacement": 1e-3, "reaction": 1.0, "stiffness": 1.0}[self.kind]

    # ---------------------------------------------------------------- evaluation
    def bind(self, sens) -> None:
        """Build the weight vector e on the problem's space (needs the node set's dofs)."""
        pr = sens.problem
        e = sens.new_vector()
        for node_set, sign in ((self.node_set, 1.0), (self.minus, -1.0)):
            if node_set is None:
                continue
            wd, _, _, _ = pr.locate_component_dofs(node_set, self.component)
            owned = wd[wd < sens.n_owned]
            n = pr.mesh.comm.allreduce(len(owned), op=MPI.SUM)
            if n == 0:
                raise TargetError(f"target {self.name!r}: node set {node_set!r} has no node")
            fixed = pr.mesh.comm.allreduce(int(np.isin(owned, sens.fixed_owned).sum()),
                                           op=MPI.SUM)
            if self.kind == "reaction":
                if fixed == 0:
                    raise TargetError(f"target {self.name!r}: node set {node_set!r} has no "
                                      f"fixed dof in {'xyz'[self.component]} (a reaction "
                                      "needs one)")
            elif fixed:
                raise TargetError(f"target {self.name!r}: node set {node_set!r} has {fixed} "
                                  f"fixed dof(s) in {'xyz'[self.component]}; a {self.kind} "
                                  "target needs free nodes")
            e.array_w[owned] += sign * (1.0 if self.kind == "reaction" else 1.0 / n)
        self._e = e
        self._sens = sens

    def value(self) -> float:
        sens = self._sens
        if self.kind == "displacement":
            w = sens.problem.w.x.petsc_vec
            return self.factor * sens.dot(self._e, w)
        if self.kind == "reaction":
            return self.factor * float(sens.problem.reaction_force(self.node_set)[
                self.component])
        C, z, y = sens.compliance(self._e)
        self._zy = (z, y)
        return self.factor / C

    def gradient(self, dws: list, dRs: list) -> np.ndarray:
        """dJ/dm_k from dw/dm_k and dR/dm_k (call after :meth:`value` at the same state)."""
        sens = self._sens
        if self.kind == "displacement":
            return self.factor * np.array([sens.dot(self._e, dw) for dw in dws])
        if self.kind == "reaction":
            out = []
            for dw, dR in zip(dws, dRs, strict=True):
                Kdw = sens.tangent_action(dw)
                out.append(sens.dot(self._e, Kdw) + sens.dot(self._e, dR))
                Kdw.destroy()
            return self.factor * np.array(out)
        z, y = self._zy
        C = sens.dot(self._e, z)
        dC = sens.compliance_derivative(z, y, dws)
        return -self.factor * dC / C**2
