"""Tangent stiffness of a node set at equilibrium (``lambdamuscle.fem.stiffness``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lambdamuscle.fem.boundary import Dirichlet, NodalForce
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.fem.stiffness import tangent_stiffness
from lambdamuscle.materials.isotropic import NeoHookean
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import DFMParams

L, W = 0.02, 0.004
MU, KAPPA = 5e3, 5e8
AREA = W * W


def column(force_holder: list[float], formulation: str = "mixed", muscle: bool = False):
    """A column along x: u_x = 0 at x = 0, symmetry planes y = 0, z = 0, a force along x on
    the four end nodes (homogeneous uniaxial stress)."""
    fm = create_fe_mesh(box_mesh(L, W, W, 4, 1, 1))
    law = DFMParams(sigma_max=2e4, k=3.0, lambda_star=0.95, cap="none")
    return SolidProblem(fm, [MaterialRegion("all", NeoHookean(mu=MU, kappa=KAPPA))],
                        fibres=(1.0, 0.0, 0.0), formulation=formulation,
                        dirichlet=[Dirichlet("xmin", 0), Dirichlet("ymin", 1),
                                   Dirichlet("zmin", 2)],
                        loads=[NodalForce("xmax", (0.25, 0.0, 0.0),
                                          scale=lambda t: force_holder[0])],
                        muscles=[Muscle("m", "all", law)] if muscle else ())


def end_displacement(pr) -> float:
    V_dofs, _, _, _ = pr.locate_component_dofs("xmax", 0)
    return float(np.mean(pr.w.x.array[V_dofs]))


def solve_at(pr, holder, force) -> float:
    holder[0] = force
    pr.set_time(pr.time)
    res = pr.solve()
    assert res.converged, res.reason
    return end_displacement(pr)


@pytest.mark.parametrize("formulation", ["mixed", "displacement"])
def test_reference_stiffness_is_EA_over_L(formulation):
    holder = [0.0]
    pr = column(holder, formulation)
    solve_at(pr, holder, 0.0)
    k = tangent_stiffness(pr, "xmax", (1.0, 0.0, 0.0))
    E = 9.0 * KAPPA * MU / (3.0 * KAPPA + MU)      # linear isotropic, shear modulus mu
    assert k.nodes == 4
    assert k.stiffness == pytest.approx(E * AREA / L, rel=1e-9)
    assert k.compliance == pytest.approx(1.0 / k.stiffness, rel=1e-15)


@pytest.mark.parametrize("muscle", [False, True])
def test_tangent_stiffness_matches_a_finite_difference_of_equilibria(muscle):
    """At a stretched equilibrium (force F), against (F + dF, F - dF) equilibria, and against
    the incompressible closed form A0 dP/dlam / L."""
    holder = [0.0]
    pr = column(holder, muscle=muscle)
    F = 0.6 * MU * AREA if not muscle else 0.3 * 2e4 * AREA
    u0 = solve_at(pr, holder, F)
    k = tangent_stiffness(pr, "xmax").stiffness
    dF = 1e-4 * F
    up = solve_at(pr, holder, F + dF)
    um = solve_at(pr, holder, F - dF)
    k_fd = 2.0 * dF / (up - um)
    assert k == pytest.approx(k_fd, rel=1e-6)
    lam = 1.0 + u0 / L
    slope = MU * (1.0 + 2.0 * lam**-3)                   # neo-Hookean P11 slope
    if muscle:
        slope += 2e4 * 3.0 * math.exp(3.0 * (lam - 0.95))
    assert k == pytest.approx(AREA * slope / L, rel=2e-4)  # kappa finite: J = 1 only nearly


def test_bad_direction_and_empty_set_are_refused():
    holder = [0.0]
    pr = column(holder)
    solve_at(pr, holder, 0.0)
    with pytest.raises(ValueError, match="direction"):
        tangent_stiffness(pr, "xmax", (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="no node found"):
        tangent_stiffness(pr, lambda x: x[0] > 10.0)
