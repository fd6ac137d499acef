"""Point masses: a mass on the tip of a spring-like bar oscillates with the closed-form
period of the discrete mass-spring system, carries the kinetic energy 1/2 M v^2, and bad
input (a non-positive mass, nodes that are not vertices) is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lambdamuscle.fem.boundary import BoundaryError, Dirichlet
from lambdamuscle.fem.dynamics import Dynamics, fit_oscillation
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.point_mass import PointMass
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L, B = 0.1, 0.01           # bar 100 x 10 x 10 mm, one hexahedron
MU = 1e4                   # Pa; kappa = 2 mu / 3 gives Poisson's ratio 0: E = 2 mu
KAPPA = 2.0 * MU / 3.0
RHO = 1.0                  # kg/m^3: the bar's own mass m_bar = 1e-5 kg
M_TIP = 0.5                # kg on the tip face (4 nodes)
SYMMETRY = (("xmin", 0), ("ymin", 1), ("zmin", 2))

pytestmark = pytest.mark.filterwarnings("ignore:neo-hookean. kappa:UserWarning")


def _bar(formulation: str, cell_type: str = "hexahedron", dynamics=None):
    fm = create_fe_mesh(box_mesh(L, B, B, 1, 1, 1, cell_type=cell_type))
    mat = make_material("neo-hookean", mu=MU, kappa=KAPPA)
    return SolidProblem(fm, [MaterialRegion("all", mat)], formulation=formulation,
                        dirichlet=[Dirichlet(w, c) for w, c in SYMMETRY], dynamics=dynamics,
                        newton=NewtonOptions(rtol=1e-10, atol=1e-14))


@pytest.mark.parametrize("formulation", ["displacement", "mixed"])
def test_tip_mass_on_a_bar_oscillates_with_the_mass_spring_period(formulation):
    """Axial spring k = E A / L (uniaxial stress, nu = 0: no lateral motion) with the tip mass
    and a third of the bar's own mass (the consistent mass of the linear mode):
    w = sqrt(k / (M + m_bar / 3)). Newmark's average acceleration rule advances the linear
    oscillator exactly by the angle W dt = 2 atan(w dt / 2), at any dt."""
    k = 2.0 * MU * B * B / L
    m_eff = M_TIP + RHO * L * B * B / 3.0
    w = math.sqrt(k / m_eff)
    dt = 2.0 * math.pi / w / 40.0
    V = 1e-5  # m/s at the tip: strain amplitude ~1e-5, the linear regime
    pr = _bar(formulation, dynamics=Dynamics(
        RHO, scheme="newmark", point_masses=[PointMass("xmax", M_TIP)],
        v0=lambda x: np.vstack([V * x[0] / L, 0 * x[0], 0 * x[0]])))
    dyn = pr.dynamics
    assert dyn.point_masses.nodes == [4]
    pr.build()
    assert dyn.kinetic_energy() == pytest.approx(0.5 * m_eff * V * V, rel=1e-12)
    tip = np.flatnonzero(np.isclose(dyn.V.tabulate_dof_coordinates()[:, 0], L))
    ux = tip[0] * 3
    q, steps = [dyn.u_n.x.array[ux]], []
    run_steps(pr, StepControl(t_end=80 * dt, dt=dt, grow=1.0),
              on_step=lambda r: (q.append(dyn.u_n.x.array[ux]), steps.append(r.dt)))
    assert np.allclose(steps, dt, rtol=1e-9)  # uniform samples for the fit
    freq, decay = fit_oscillation(q, dt)
    assert freq == pytest.approx(2.0 / dt * math.atan(w * dt / 2.0), rel=1e-6)
    assert abs(decay) < 1e-6 * w  # Newmark: no numerical damping
    assert max(np.abs(q)) == pytest.approx(V / w, rel=1e-2)


def test_point_mass_adds_to_the_mass_matrix():
    pr = _bar("displacement", dynamics=Dynamics(RHO, point_masses=[PointMass("xmax", M_TIP)]))
    dyn = pr.dynamics
    M = dyn.assemble_matrix("mass", bcs=False)
    ones = M.createVecRight()
    ux = ones.duplicate()
    coords = dyn.V.tabulate_dof_coordinates()
    ones.array[:] = 0.0
    ones.array[0::3] = 1.0  # unit x translation
    M.mult(ones, ux)
    total = ones.dot(ux)
    assert total == pytest.approx(M_TIP + RHO * L * B * B, rel=1e-12)
    assert coords.shape[0] == 8


def test_bad_point_masses_are_refused():
    with pytest.raises(ValueError, match="mass = 0"):
        PointMass("xmax", 0.0)
    with pytest.raises(ValueError, match="mass = nan"):
        PointMass("xmax", float("nan"))
    with pytest.raises(BoundaryError, match="not mesh vertices"):
        _bar("displacement", "tetra10", Dynamics(RHO, point_masses=[PointMass("xmax", 1.0)]))
    with pytest.raises(BoundaryError, match="unknown node set"):
        _bar("displacement", dynamics=Dynamics(RHO, point_masses=[PointMass("tip", 1.0)]))
