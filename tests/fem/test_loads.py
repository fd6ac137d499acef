"""Loads on a single Q1/P0 hexahedron against the closed forms: nodal forces, dead tractions,
follower pressure; reaction forces and global equilibrium; errors for loads that select
nothing.

On one hexahedron a uniform traction t on the x = L face is consistently lumped into four equal
nodal forces t A / 4 (each bilinear face shape function integrates to A / 4), and the
homogeneous uniaxial state is represented exactly, so the FE answer equals the closed form
up to the Newton tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from lambdamuscle import analytic
from lambdamuscle.fem.boundary import BoundaryError, Dirichlet, NodalForce, Pressure, Traction
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L = 1e-3  # 1 mm cube
A = L * L
NH = dict(mu=1e3, kappa=1e6)
# forces on a 1 mm cube of kPa tissue are ~1e-4 N: an absolute tolerance far below that
TIGHT = NewtonOptions(rtol=1e-12, atol=1e-20)


def _near(axis: int, value: float):
    return lambda x: np.abs(x[axis] - value) < 1e-9 * L


def _all(*preds):
    return lambda x: np.logical_and.reduce([p(x) for p in preds])


def _minimal_restraints() -> list[Dirichlet]:
    """u_x = 0 on x = 0 (node set), u_y = 0 on the edge x = y = 0 and u_z = 0 at the origin
    (predicates): removes the rigid motions and leaves lateral contraction free."""
    return [
        Dirichlet("xmin", 0),
        Dirichlet(_all(_near(0, 0.0), _near(1, 0.0)), 1),
        Dirichlet(_all(_near(0, 0.0), _near(1, 0.0), _near(2, 0.0)), 2),
    ]


def _cube_problem(loads, law="neo-hookean", prm=NH, n=1, dirichlet=None) -> SolidProblem:
    fm = create_fe_mesh(box_mesh(L, L, L, n, n, n))
    return SolidProblem(
        fm, [MaterialRegion("all", make_material(law, **prm))],
        dirichlet=_minimal_restraints() if dirichlet is None else dirichlet,
        loads=loads, newton=TIGHT,
    )


def _run(pr: SolidProblem, dt: float = 0.5) -> None:
    summary = run_steps(pr, StepControl(t_end=1.0, dt=dt))
    assert summary.steps[-1].time == pytest.approx(1.0)


def _stretch_at_P11(P11: float, law="neo-hookean", prm=NH, lo=0.3, hi=3.0) -> float:
    """The uniaxial stretch at which the closed-form nominal stress equals P11."""
    return brentq(lambda s: analytic.uniaxial(law, prm, s).P11 - P11, lo, hi, xtol=1e-15,
                  rtol=1e-14)


def test_nodal_force_reaction_and_stretch():
    F = 4e-4  # N on a 1 mm^2 face: P11 = 400 Pa
    pr = _cube_problem([NodalForce("xmax", (F / 4.0, 0.0, 0.0), scale=lambda t: t)])
    _run(pr)
    R = pr.reaction_force("xmin")
    assert R[0] == pytest.approx(-F, rel=1e-9)
    assert np.all(np.abs(R[1:]) <= 1e-9 * F)
    lam = _stretch_at_P11(F / A)
    Fbar = pr.average_deformation_gradient()
    assert Fbar[0, 0] == pytest.approx(lam, rel=1e-6)
    # lateral contraction free and equal in y and z (isotropic law)
    ref = analytic.uniaxial("neo-hookean", NH, lam)
    assert Fbar[1, 1] == pytest.approx(ref.lateral, rel=1e-6)
    assert Fbar[2, 2] == pytest.approx(ref.lateral, rel=1e-6)
    assert pr.average_first_piola()[0, 0] == pytest.approx(F / A, rel=1e-8)


def test_nodal_force_scale_follows_time():
    F = 4e-4
    pr = _cube_problem([NodalForce("xmax", (F / 4.0, 0.0, 0.0), scale=lambda t: 0.5 * t)])
    _run(pr)
    assert pr.reaction_force("xmin")[0] == pytest.approx(-0.5 * F, rel=1e-9)
    assert pr.average_deformation_gradient()[0, 0] == pytest.approx(
        _stretch_at_P11(0.5 * F / A), rel=1e-6)


@pytest.mark.parametrize("t", [600.0, -250.0])
def test_dead_traction_gives_uniform_P11(t):
    pr = _cube_problem([Traction("xmax", (t, 0.0, 0.0), scale=lambda s: s)])
    _run(pr, dt=0.25)
    P = pr.average_first_piola()
    assert P[0, 0] == pytest.approx(t, rel=1e-8)
    off = np.abs(P - np.diag([P[0, 0], 0.0, 0.0])).max()
    assert off <= 1e-8 * abs(t), P
    lam = _stretch_at_P11(t)
    assert pr.average_deformation_gradient()[0, 0] == pytest.approx(lam, rel=1e-6)
    assert pr.reaction_force("xmin")[0] == pytest.approx(-t * A, rel=1e-9)


def test_dead_traction_mooney_rivlin():
    prm = dict(c10=2500.0, c01=400.0, c20=1175.0, kappa=5e6)
    t = 3e3
    pr = _cube_problem([Traction("xmax", (t, 0.0, 0.0), scale=lambda s: s)],
                       law="mooney-rivlin", prm=prm)
    _run(pr, dt=0.25)
    assert pr.average_first_piola()[0, 0] == pytest.approx(t, rel=1e-8)
    lam = _stretch_at_P11(t, "mooney-rivlin", prm)
    assert pr.average_deformation_gradient()[0, 0] == pytest.approx(lam, rel=1e-6)


def test_follower_pressure_gives_cauchy_minus_p():
    p = 300.0
    pr = _cube_problem([Pressure("xmax", p, scale=lambda s: s)])
    _run(pr, dt=0.25)
    sigma = pr.average_cauchy()
    assert sigma[0, 0] == pytest.approx(-p, rel=1e-6)
    assert abs(sigma[1, 1]) <= 1e-6 * p and abs(sigma[2, 2]) <= 1e-6 * p
    Fbar = pr.average_deformation_gradient()
    assert Fbar[0, 0] < 1.0  # compressed
    lam = brentq(lambda s: analytic.uniaxial("neo-hookean", NH, s).sigma11 + p, 0.5, 1.0,
                 xtol=1e-15, rtol=1e-14)
    assert Fbar[0, 0] == pytest.approx(lam, rel=1e-6)
    # a follower pressure is not a dead load: the nominal stress is -p times the current
    # area ratio, which differs from -p
    J = np.linalg.det(Fbar)
    assert pr.average_first_piola()[0, 0] == pytest.approx(-p * J / Fbar[0, 0], rel=1e-6)
    assert abs(pr.average_first_piola()[0, 0] + p) > 1e-3 * p


def test_follower_pressure_differs_from_dead_traction():
    """Same magnitude, dead vs follower: the dead one gives P11 = -p, the follower
    sigma11 = -p; with lateral expansion under compression these differ."""
    p = 300.0
    dead = _cube_problem([Traction("xmax", (-p, 0.0, 0.0), scale=lambda s: s)])
    follower = _cube_problem([Pressure("xmax", p, scale=lambda s: s)])
    _run(dead, dt=0.25)
    _run(follower, dt=0.25)
    assert dead.average_first_piola()[0, 0] == pytest.approx(-p, rel=1e-8)
    assert follower.average_cauchy()[0, 0] == pytest.approx(-p, rel=1e-6)
    l_dead = dead.average_deformation_gradient()[0, 0]
    l_foll = follower.average_deformation_gradient()[0, 0]
    assert abs(l_dead - l_foll) > 1e-4


def test_reactions_balance_with_dirichlet_loading_only():
    """Global equilibrium: with no external loads, the reactions over all constrained sets
    sum to zero (each component), on a 2x2x2 mesh in a non-homogeneous state."""
    shift = 0.15 * L
    bcs = [Dirichlet("xmin", i) for i in range(3)]
    bcs += [
        Dirichlet("xmax", 0, lambda t: t * shift),
        Dirichlet("xmax", 1, lambda t: 0.5 * t * shift),
        Dirichlet("xmax", 2, 0.0),
    ]
    pr = _cube_problem([], law="mooney-rivlin",
                       prm=dict(c10=2500.0, c01=400.0, c20=1175.0, kappa=5e6), n=2,
                       dirichlet=bcs)
    _run(pr)
    r0 = pr.reaction_force("xmin")
    r1 = pr.reaction_force("xmax")
    scale = np.abs(r0).max()
    assert scale > 0.0
    assert abs(r0[0]) > 0.0 and abs(r0[1]) > 0.0
    np.testing.assert_allclose(r0 + r1, 0.0, atol=1e-9 * scale)
    # the free nodes carry no force: the whole-body sum vanishes as well
    every = lambda x: np.ones(x.shape[1], dtype=bool)  # noqa: E731
    np.testing.assert_allclose(pr.reaction_force(every), 0.0, atol=1e-9 * scale)


def test_reaction_on_loaded_face_of_traction_problem_vanishes_in_sum():
    """External load + reactions balance: reaction(x=0) = -(traction resultant)."""
    t = 500.0
    pr = _cube_problem([Traction("xmax", (t, 0.0, 0.0), scale=lambda s: s)], n=2)
    _run(pr)
    assert pr.reaction_force("xmin")[0] == pytest.approx(-t * A, rel=1e-9)


# ---------------------------------------------------------------- errors


def test_unknown_node_set_suggests_close_name():
    pr = _cube_problem([], dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmaks", 0, 1e-4)])
    with pytest.raises(BoundaryError) as ei:
        pr.build()
    msg = str(ei.value)
    assert "'xmaks'" in msg and "did you mean 'xmax'" in msg, msg
    assert "xmin" in msg  # the known sets are listed


def test_unknown_node_set_in_load_suggests_close_name():
    pr = _cube_problem([NodalForce("xmx", (1e-5, 0.0, 0.0))])
    with pytest.raises(BoundaryError, match="did you mean 'xmax'"):
        pr.build()


def test_dirichlet_predicate_selecting_nothing():
    nowhere = lambda x: x[0] > 2 * L  # noqa: E731
    pr = _cube_problem([], dirichlet=[*_minimal_restraints(), Dirichlet(nowhere, 0, 1e-4)])
    with pytest.raises(BoundaryError, match="no node found") as ei:
        pr.build()
    assert "u0" in str(ei.value)


def test_nodal_force_predicate_selecting_nothing():
    nowhere = lambda x: x[1] < -L  # noqa: E731
    pr = _cube_problem([NodalForce(nowhere, (1e-5, 0.0, 0.0))])
    with pytest.raises(BoundaryError, match="NodalForce.*no node found"):
        pr.build()


def test_traction_predicate_selecting_no_facet():
    # one node of the face only: no facet has all its nodes there
    corner = _all(_near(0, L), _near(1, L), _near(2, L))
    pr = _cube_problem([Traction(corner, (100.0, 0.0, 0.0))])
    with pytest.raises(BoundaryError, match="Traction.*no boundary facet"):
        pr.build()


def test_dirichlet_component_out_of_range():
    with pytest.raises(BoundaryError, match="component"):
        Dirichlet("xmin", 3)


def test_two_surface_loads_on_different_faces():
    """A dead traction on x = L and a follower pressure on y = L at once (two tagged facet
    sets in one measure): P11 = t and sigma22 = -p, sigma33 = 0."""
    t, p = 500.0, 200.0
    sym = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2)]
    pr = _cube_problem([Traction("xmax", (t, 0.0, 0.0), scale=lambda s: s),
                        Pressure("ymax", p, scale=lambda s: s)], dirichlet=sym)
    _run(pr, dt=0.25)
    P = pr.average_first_piola()
    sigma = pr.average_cauchy()
    assert P[0, 0] == pytest.approx(t, rel=1e-8)
    assert sigma[1, 1] == pytest.approx(-p, rel=1e-6)
    assert abs(sigma[2, 2]) <= 1e-6 * t
    # the closed form at the FE's F has the same stresses (homogeneous state)
    Fbar = pr.average_deformation_gradient()
    ref = analytic.first_piola("neo-hookean", NH, Fbar)
    np.testing.assert_allclose(P, ref, atol=1e-6 * t)
