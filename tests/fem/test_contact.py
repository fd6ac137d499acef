"""Deformable-deformable contact (``lm.ContactPair``): the patch test of two blocks pressed
together (matching interface meshes: uniform pressure to round-off; non-matching: the
total force, not a uniform pressure), Newton's convergence with contact active, the contact
tangent against finite differences of the contact residual, the projection, results and
errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from contact_meshes import DOWN, UP, E, L, blocks_problem

import lambdamuscle as lm
from lambdamuscle.fem.contact import ContactError, ContactPair
from lambdamuscle.fem.contact_search import facet_areas, project

PUSH = 0.02 * L  # 1 % strain of the two-block column


def _pressures(pr):
    return [p["pressure"][p["active"]] for p in pr.contact.state[0]]


@pytest.fixture(scope="module")
def matching():
    pr = blocks_problem(2, 2, PUSH)
    res = pr.solve()
    assert res.converged
    return pr, res


def test_patch_matching_uniform_pressure_to_roundoff(matching):
    pr, _ = matching
    r = pr.contact_results()["blocks"]
    assert r["active_points"] == 2 * 9  # every interface node, both passes
    p = np.concatenate(_pressures(pr))
    assert np.ptp(p) <= 1e-9 * p.mean()
    # the contact carries the push: its force is the top's reaction ...
    assert r["force_N"] == pytest.approx(-pr.reaction_force("top")[2], rel=1e-9)
    # ... a uniform pressure over the interface area, penetration = p / eps
    assert r["force_N"] == pytest.approx(p.mean() * L * L, rel=1e-9)
    assert r["penalty_Pa_per_m"] == pytest.approx(100 * E / (L / 2))
    assert r["max_penetration_m"] == pytest.approx(p.mean() / r["penalty_Pa_per_m"],
                                                   rel=1e-9)
    # the column's stress: ~ E times the strain PUSH / 2L (small strain, within 3 %)
    assert p.mean() == pytest.approx(E * PUSH / (2 * L), rel=0.03)
    assert r["tangent_entries_dropped"] == 0


def test_newton_converges_fast_with_contact_active(matching):
    """The frozen-projection tangent leaves out terms of relative size p / (eps h) (the
    penetration over the facet size, ~1e-4 here): Newton converges linearly with about that
    rate once the active set is found (|R| 3e-2, 7e-7, 7e-12, 1e-16)."""
    _, res = matching
    norms = np.array(res.residual_norms)
    tail = norms[1:]  # the active set is found by the first update
    assert len(tail) >= 3 and tail[-1] < 1e-12 * tail[0]
    rates = tail[1:] / tail[:-1]
    assert np.all(rates[:2] < 1e-3)


def test_patch_nonmatching_force_not_uniform_pressure():
    """Non-matching meshes (2 x 2 below, 3 x 3 above): node-to-surface contact carries the
    total force exactly but does not pass the patch test (the pressure is not uniform)."""
    pr = blocks_problem(2, 3, PUSH)
    assert pr.solve().converged
    r = pr.contact_results()["blocks"]
    # force_N sums |p| over the points; their normals tilt slightly: z alone to 1e-6
    assert r["force_N"] == pytest.approx(-pr.reaction_force("top")[2], rel=1e-6)
    p = np.concatenate(_pressures(pr))
    assert r["force_N"] / (L * L) == pytest.approx(E * PUSH / (2 * L), rel=0.03)
    assert np.ptp(p) > 0.1 * p.mean()  # stated: the patch test is not passed


def test_blocks_apart_feel_nothing():
    pr = blocks_problem(2, 2, 0.5 * 0.1 * L, gap=0.1 * L)  # pushed half the gap
    assert pr.solve().converged
    r = pr.contact_results()["blocks"]
    assert r["force_N"] == 0.0 and r["active_points"] == 0
    assert r["min_gap_m"] == pytest.approx(0.05 * L, rel=1e-6)
    assert r["max_penetration_m"] == 0.0


def _contact_residual(pr) -> np.ndarray:
    b = np.zeros(pr.w.x.array.size)
    pr.contact.add_residual(b)
    return b


def _contact_tangent(pr) -> sp.csr_matrix:
    rows, cols = pr.contact.coo_pattern()
    n = pr.w.x.array.size
    return sp.coo_matrix((pr.contact.coo_values(), (rows, cols)), shape=(n, n)).tocsr()


def test_contact_tangent_against_finite_differences(matching):
    """K du against (r(u + h du) - r(u - h du)) / 2h of the contact residual alone, in the
    pressed state, for a random du: the frozen-projection tangent is exact to O(p / eps)."""
    pr, _ = matching
    w0 = pr.w.x.array.copy()
    rng = np.random.default_rng(3)
    # small beside the penetration (~5e-8 m), so no point crosses the contact kink
    du = rng.standard_normal(w0.size) * 1e-11
    K = _contact_tangent(pr)
    bc = np.zeros(w0.size, dtype=bool)
    for b in pr.bcs:
        d, fg = b.dof_indices()
        bc[d[:fg]] = True
    du[bc] = 0.0
    h = 1.0
    pr.w.x.array[:] = w0 + h * du
    rp = _contact_residual(pr)
    pr.w.x.array[:] = w0 - h * du
    rm = _contact_residual(pr)
    pr.w.x.array[:] = w0
    fd = (rp - rm) / (2 * h)
    kdu = K @ du
    free = ~bc
    err = np.linalg.norm((kdu - fd)[free]) / np.linalg.norm(fd[free])
    assert np.linalg.norm(fd[free]) > 0
    assert err < 1e-3, err


def test_projection_on_a_warped_facet():
    """The closest point on a bilinear facet: the point minimises the distance (checked on a
    fine grid of the facet) and the gap is d . n with d normal to the surface."""
    X = np.array([[[0, 0, 0], [1, 0, 0.2], [1, 1, 0], [0, 1, 0.1]]], dtype=float)
    x = np.array([[0.3, 0.6, 0.5]])
    xi, eta, N, n, d, g = project(x, X)
    s = np.linspace(-1, 1, 401)
    XI, ETA = np.meshgrid(s, s)
    from lambdamuscle.fem.contact_search import shape_functions
    Nf, _, _ = shape_functions(XI.ravel(), ETA.ravel())
    S = Nf @ X[0]
    best = np.min(np.linalg.norm(S - x[0], axis=1))
    assert np.linalg.norm(d) == pytest.approx(best, abs=1e-5)
    assert abs(abs(g[0]) - np.linalg.norm(d)) < 1e-12  # d along the normal
    assert g[0] > 0  # above the facet, on the side its normal points to
    assert facet_areas(X[:, [0, 1, 2, 3]])[0] > 1.0


def test_contact_results_and_public_names():
    assert lm.ContactPair is ContactPair
    pr = blocks_problem(1, 1, PUSH)
    assert pr.solve().converged
    r = pr.contact_results()
    assert set(r) == {"blocks"}
    assert {"force_N", "max_penetration_m", "active_points"} <= set(r["blocks"])


@pytest.mark.parametrize("kw, match", [
    (dict(penalty=-1.0), "penalty = -1.0 must be"),
    (dict(penalty=0.0), "penalty = 0.0 must be"),
    (dict(), "give penalty"),
    (dict(modulus=1e3, factor=0.0), "factor = 0.0"),
    (dict(modulus=1e3, search_radius=-1.0), "search_radius"),
])
def test_bad_pairs(kw, match):
    with pytest.raises(ContactError, match=match):
        ContactPair("c", "a", "b", **kw)


def test_same_surface_refused():
    with pytest.raises(ContactError, match="same surface"):
        ContactPair("c", "a", "a", modulus=1e3)


def test_unknown_surface_set_named():
    pr = blocks_problem(1, 1, PUSH)
    pr.contact.pairs[0].surface_b = "interface_uper"
    with pytest.raises(ContactError, match="interface_uper.*did you mean 'interface_upper'"):
        pr.build()


def test_surfaces_that_do_not_face_each_other_refused():
    # the lower block's top against the upper block's top: both face up
    from lambdamuscle.fem.contact import ContactSet

    pr = blocks_problem(1, 1, PUSH)
    pr.contact = ContactSet(pr, [ContactPair("wrong", "interface_lower", "top",
                                             modulus=E, facing_a=UP, facing_b=UP)])
    with pytest.raises(ContactError, match="do not face each other"):
        pr.build()
    assert DOWN  # the facing filters of the blocks' own pair
