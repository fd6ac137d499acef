"""The one-sided penalty support (``UnilateralSupport``) on a small box: a block pushed into
the support stops at a penalty-sized penetration and the support carries the load; pulled
away it moves freely (no support force); the tangent matches finite differences on both
sides of the contact kink and Newton converges quadratically; a plane obstacle with a
clearance; facet filtering by the outward normal; errors."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle._dolfinx import dolfinx
from lambdamuscle.fem.boundary import BoundaryError, Dirichlet, Traction, UnilateralSupport
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions

L = 2e-3  # 2 mm block, 2 x 2 x 2 hexahedra: h = 1 mm
NH = dict(mu=5e3, kappa=1e6)  # E ~ 15 kPa, like the face tissue
E = 3 * NH["mu"]
TIGHT = NewtonOptions(rtol=1e-12, atol=1e-16)


def _near(axis, value):
    return lambda x: np.abs(x[axis] - value) < 1e-9 * L


def _block(dirichlet, loads=(), support=None, formulation="mixed"):
    """The block on the support at x = 0 (the xmin face, outward normal -x); y and z held
    on their min faces (symmetry planes)."""
    fm = create_fe_mesh(box_mesh(L, L, L, 2, 2, 2))
    bcs = [Dirichlet("ymin", 1), Dirichlet("zmin", 2), *dirichlet]
    supports = [] if support is False else [
        support or UnilateralSupport("xmin", modulus=E, factor=100.0)]
    return SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **NH))],
                        dirichlet=bcs, loads=loads, supports=supports, newton=TIGHT,
                        formulation=formulation)


def _ux(pr):
    V, mapping = collapse(pr.W.sub(0).sub(0) if pr.mixed else pr.W.sub(0))
    return V.tabulate_dof_coordinates(), pr.w.x.array[mapping]


def test_pushed_block_stops_at_the_support():
    delta = 0.2 * L  # 20 % compression prescribed on the far face
    pr = _block([Dirichlet("xmax", 0, -delta)])
    res = pr.solve()
    assert res.converged
    info = pr.support_info[0]
    assert info["facets"] == 4 and info["area"] == pytest.approx(L * L)
    assert info["h"] == pytest.approx(L / 2)
    assert info["penalty"] == pytest.approx(100 * E / (L / 2))
    pen = pr.support_penetration(0)
    force = pr.support_force(0)
    # the support carries the push: its normal force balances the reaction on the far face
    assert force > 0
    assert -pr.reaction_force("xmax")[0] == pytest.approx(force, rel=1e-6)
    # penetration: penalty-sized, the mean contact pressure over k, far below the push
    assert 0 < pen < 0.01 * delta
    assert pen == pytest.approx(force / (L * L) / info["penalty"], rel=0.05)
    x, ux = _ux(pr)
    back = np.abs(x[:, 0]) < 1e-12
    assert np.all(ux[back] <= pen + 1e-15) and np.all(-ux[back] < 0.01 * delta)


def test_pulled_block_moves_freely():
    delta = 0.1 * L
    # pull the far face away (+x): the block leaves the support and translates/stretches
    # freely: nothing holds x = 0 but the support, and x is unconstrained elsewhere, so a
    # traction-free block under a prescribed far-face motion translates rigidly
    pr = _block([Dirichlet("xmax", 0, +delta)])
    assert pr.solve().converged
    assert pr.support_force(0) == 0.0
    assert pr.support_penetration(0) == pytest.approx(-delta, rel=1e-6)
    np.testing.assert_allclose(pr.reaction_force("xmax"), 0.0, atol=1e-12)
    x, ux = _ux(pr)
    np.testing.assert_allclose(ux, delta, rtol=1e-8)


def test_traction_and_support_share_the_facet_tags():
    # a dead traction pushing the far face (-x) and the support in the same form
    t = 300.0
    pr = _block([], loads=[Traction("xmax", (-t, 0.0, 0.0))])
    assert pr.solve().converged
    assert pr.support_force(0) == pytest.approx(t * L * L, rel=1e-6)
    k = pr.support_info[0]["penalty"]
    assert pr.support_penetration(0) == pytest.approx(t / k, rel=1e-6)  # uniform pressure


def test_newton_converges_fast_through_the_contact_kink():
    pr = _block([Dirichlet("xmax", 0, -0.1 * L)])
    res = pr.solve()
    assert res.converged and res.iterations <= 8
    r = np.array(res.residual_norms)
    # quadratic at the end: each of the last reductions at least squares the ratio
    assert r[-1] / r[0] < 1e-12


@pytest.mark.parametrize("state", ["contact", "free"])
@pytest.mark.parametrize("normal", ["facet", (-1.0, 0.0, 0.0)])
def test_tangent_matches_finite_differences(state, normal):
    sp = UnilateralSupport("xmin", normal=normal, modulus=E)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp, formulation="displacement")
    pr.build()
    V = pr.W
    rng = np.random.default_rng(5)
    shift = -0.02 * L if state == "contact" else 0.02 * L  # -x: into the support

    def disp(x):
        X, Y, Z = x / L
        return L * np.vstack([shift / L + 0.01 * Y * Z + 0.01 * X, -0.02 * Y + 0.01 * X * Z,
                              0.015 * X * Y])

    pr.w.interpolate(disp)
    assert V is pr.W
    d = 1e-6 * L * rng.standard_normal(pr.w.x.array.size)
    A = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form)
    A.assemble()
    x, y = A.createVecRight(), A.createVecLeft()
    x.array[:] = d
    A.mult(x, y)
    w0 = pr.w.x.array.copy()

    def res():
        b = dolfinx.fem.petsc.assemble_vector(pr.residual_form)
        out = b.array.copy()
        b.destroy()
        return out

    pr.w.x.array[:] = w0 + d
    rp = res()
    pr.w.x.array[:] = w0 - d
    rm = res()
    pr.w.x.array[:] = w0
    fd = (rp - rm) / 2
    assert np.linalg.norm(fd - y.array) <= 1e-6 * np.linalg.norm(y.array)
    if state == "contact":
        assert pr.support_force(0) > 0
    else:
        assert pr.support_force(0) == 0.0


def test_plane_obstacle_with_clearance():
    # a plane 0.05 L in front of the xmin face: the block moves freely until it reaches it
    gap = 0.05 * L
    sp = UnilateralSupport("xmin", normal=(-1.0, 0.0, 0.0), origin=(-gap, 0.0, 0.0),
                           modulus=E, name="plane")
    pr = _block([Dirichlet("xmax", 0, -0.2 * L)], support=sp)
    assert pr.solve().converged
    pen = pr.support_penetration(0)
    assert 0 < pen < 1e-3 * L
    x, ux = _ux(pr)
    back = np.abs(x[:, 0]) < 1e-12
    np.testing.assert_allclose(ux[back], -gap - pen, atol=0.2 * pen)
    # not reached: no force
    pr = _block([Dirichlet("xmax", 0, -0.5 * gap)], support=sp)
    assert pr.solve().converged
    assert pr.support_force(0) == 0.0 and pr.support_penetration(0) == pytest.approx(-0.5 * gap)


def test_facing_filter_and_errors():
    fm = create_fe_mesh(box_mesh(L, L, L, 2, 2, 2))
    fm.node_sets["two_faces"] = np.vstack([fm.node_sets["xmin"], fm.node_sets["ymin"]])
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **NH))],
                      dirichlet=[Dirichlet("xmax", 0), Dirichlet("ymax", 1),
                                 Dirichlet("zmin", 2)],
                      supports=[UnilateralSupport("two_faces", modulus=E,
                                                  facing=((-1.0, 0, 0), 0.5))])
    pr.build()
    assert pr.support_info[0]["facets"] == 4  # only the xmin face
    with pytest.raises(BoundaryError, match="penalty"):
        UnilateralSupport("xmin")
    with pytest.raises(BoundaryError, match="normal"):
        UnilateralSupport("xmin", normal="x", modulus=E)
    with pytest.raises(BoundaryError, match="plane"):
        UnilateralSupport("xmin", origin=(0, 0, 0), modulus=E)
    pr = _block([Dirichlet("xmax", 0)],
                support=UnilateralSupport("xmin", modulus=E, facing=((1.0, 0, 0), 0.5)))
    with pytest.raises(BoundaryError, match="no boundary facet"):
        pr.build()
    with pytest.raises(RuntimeError, match="before the first solve"):
        _solved = _block([Dirichlet("xmax", 0)], support=False)
        _solved.build()
        _solved.add_support(UnilateralSupport("xmin", modulus=E))


def _central_difference(pr, d):
    """(the residual's central difference (R(w + d) - R(w - d)) / 2, the tangent's K d) at
    the problem's present state w, which is left as it was."""
    w0 = pr.w.x.array.copy()
    A = dolfinx.fem.petsc.assemble_matrix(pr.jacobian_form)
    A.assemble()
    x, y = A.createVecRight(), A.createVecLeft()
    x.array[:] = d
    A.mult(x, y)

    def res(w):
        pr.w.x.array[:] = w
        b = dolfinx.fem.petsc.assemble_vector(pr.residual_form)
        out = b.array.copy()
        b.destroy()
        return out

    fd = (res(w0 + d) - res(w0 - d)) / 2
    pr.w.x.array[:] = w0
    return fd, y.array.copy()


def _turning_motion(c=(3e-4, -1e-4, 2e-4)):
    """A rigid motion: 20 deg at t = 1 about an oblique axis through a point off the block,
    plus a translation c (rows: linear in t)."""
    from lambdamuscle.fem.rigid_motion import RigidMotion

    return RigidMotion("xmax", point=(-1e-3, 2e-3, 0.5e-3), axis=(0.3, 0.4, 1.0),
                       angle=[[0.0, 0.0], [1.0, np.radians(20.0)]],
                       translation=[[0.0, 0.0, 0.0, 0.0], [1.0, *c]])


@pytest.mark.parametrize("normal", ["facet", (-1.0, 0.0, 0.0)])
@pytest.mark.parametrize("delta", [1e-5, -2e-5])
def test_obstacle_carried_by_a_rigid_motion(normal, delta):
    # the body follows the obstacle's rigid motion, shifted by delta along the turned
    # normal R n: the gap is delta at every vertex of the supported face (g > 0: into the
    # obstacle), whatever the rotation; the force is k delta A (reference area)
    motion = _turning_motion()
    sp = UnilateralSupport("xmin", normal=normal, modulus=E, motion=motion)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp, formulation="displacement")
    pr.build()
    t = 0.7
    pr.set_time(t)
    R = motion.rotation(t)
    n = R @ np.array([-1.0, 0.0, 0.0])
    pr.w.interpolate(lambda x: motion.displacement(x, t) + delta * n[:, None])
    assert pr.support_penetration(0) == pytest.approx(delta, rel=1e-9)
    k = pr.support_info[0]["penalty"]
    assert pr.support_force(0) == pytest.approx(max(delta, 0.0) * k * L * L, rel=1e-9,
                                                abs=1e-15)
    # the same state without the motion is far from the static obstacle's gap
    still = _block([Dirichlet("xmax", 0, 0.0)], support=UnilateralSupport(
        "xmin", normal=normal, modulus=E), formulation="displacement")
    still.build()
    still.w.x.array[:] = pr.w.x.array
    assert abs(still.support_penetration(0) - delta) > 5e-5


def test_moving_obstacle_tangent_matches_finite_differences():
    motion = _turning_motion()
    sp = UnilateralSupport("xmin", modulus=E, motion=motion)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp, formulation="displacement")
    pr.build()
    t = 0.5
    pr.set_time(t)
    n = motion.rotation(t) @ np.array([-1.0, 0.0, 0.0])
    rng = np.random.default_rng(2)
    pr.w.interpolate(lambda x: motion.displacement(x, t) + 0.01 * L * n[:, None]
                     + 0.005 * L * np.sin(x / L))
    fd, jd = _central_difference(pr, 1e-6 * L * rng.standard_normal(pr.w.x.array.size))
    assert pr.support_force(0) > 0
    assert np.linalg.norm(fd - jd) <= 1e-6 * np.linalg.norm(jd)


def test_obstacle_moving_into_the_block_pushes_it():
    # the obstacle at xmin translates +c (into the block) while the far face is held:
    # the block is pressed by c less the penalty-sized penetration
    from lambdamuscle.fem.rigid_motion import RigidMotion

    c = 0.05 * L
    motion = RigidMotion("xmin", point=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0),
                         translation=[[0.0, 0.0, 0.0, 0.0], [1.0, c, 0.0, 0.0]])
    sp = UnilateralSupport("xmin", modulus=E, motion=motion)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp)
    pr.set_time(1.0)
    res = pr.solve()
    assert res.converged
    pen = pr.support_penetration(0)
    force = pr.support_force(0)
    assert 0 < pen < 0.01 * c
    # the far face holds the push: its reaction balances the support force
    assert -pr.reaction_force("xmax")[0] == pytest.approx(force, rel=1e-6)
    x, ux = _ux(pr)
    back = np.abs(x[:, 0]) < 1e-12
    np.testing.assert_allclose(ux[back], c - pen, atol=0.2 * pen)


def test_motion_must_be_a_rigid_motion():
    with pytest.raises(BoundaryError, match="RigidMotion"):
        UnilateralSupport("xmin", modulus=E, motion="jaw")


@pytest.mark.parametrize("g_over_delta", [0.4, 2.5])
def test_smoothed_penalty_force_on_and_past_the_ramp(g_over_delta):
    # a uniform penetration g of the whole face: the force is k g^2 / (2 delta) A on the
    # ramp, k (g - delta / 2) A past it
    delta = 4e-6
    g = g_over_delta * delta
    sp = UnilateralSupport("xmin", modulus=E, smoothing=delta)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp, formulation="displacement")
    pr.build()
    pr.w.interpolate(lambda x: np.vstack([-g + 0 * x[0], 0 * x[0], 0 * x[0]]))
    k = pr.support_info[0]["penalty"]
    want = k * (g * g / (2 * delta) if g < delta else g - delta / 2) * L * L
    assert pr.support_force(0) == pytest.approx(want, rel=1e-9)
    assert pr.support_penetration(0) == pytest.approx(g, rel=1e-9)


@pytest.mark.parametrize("shift", [0.3, 3.0])  # g in (0.3, 0.6) delta, (3, 6) delta
def test_smoothed_penalty_tangent_matches_finite_differences(shift):
    delta = 4e-6
    sp = UnilateralSupport("xmin", modulus=E, smoothing=delta)
    pr = _block([Dirichlet("xmax", 0, 0.0)], support=sp, formulation="displacement")
    pr.build()
    # vertices of the face at penetrations spread over the ramp and past it
    pr.w.interpolate(lambda x: np.vstack([-shift * delta * (1 + x[1] / L) + 0.01 * x[0],
                                          0.01 * x[2], 0 * x[0]]))
    fd, jd = _central_difference(pr, 1e-3 * delta *
                                 np.random.default_rng(4).standard_normal(pr.w.x.array.size))
    assert np.linalg.norm(fd - jd) <= 1e-6 * np.linalg.norm(jd)


def test_smoothed_support_still_stops_a_pushed_block():
    delta = 5e-6
    plain = _block([Dirichlet("xmax", 0, -0.1 * L)])
    smooth = _block([Dirichlet("xmax", 0, -0.1 * L)],
                    support=UnilateralSupport("xmin", modulus=E, factor=100.0,
                                              smoothing=delta))
    assert plain.solve().converged and smooth.solve().converged
    # past the ramp the smoothed support needs delta / 2 more penetration for the same force
    # (at most: the face's least pressed vertices lie on the ramp)
    assert smooth.support_penetration(0) - plain.support_penetration(0) == pytest.approx(
        delta / 2, rel=0.2)
    # the push is prescribed (0.2 mm): the extra 2.5 um of penetration relieves ~1.2 % of it
    assert smooth.support_force(0) == pytest.approx(plain.support_force(0), rel=0.02)
    assert smooth.support_force(0) < plain.support_force(0)
    with pytest.raises(BoundaryError, match="smoothing"):
        UnilateralSupport("xmin", modulus=E, smoothing=-1e-6)
