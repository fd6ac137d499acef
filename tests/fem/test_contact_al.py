"""Augmented-Lagrangian contact (``method = "augmented-lagrangian"``, the default): the
two-block patch test against the Lagrange answer (one fused block: the interface tied),
penetration within the tolerance, the Uzawa updates, a budget that runs out (a failed
solve with its reason, and a cut-back in the stepper), multipliers released when the
surfaces part, and the multipliers as history (save / restore, checkpoint round trip)."""

from __future__ import annotations

import numpy as np
import pytest
from contact_meshes import DOWN, NH, TIGHT, UP, E, L, blocks_problem

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.contact import ContactError, ContactPair
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh

PUSH = 0.02 * L
AL = dict(method="augmented-lagrangian", factor=10.0, penetration_tol=1e-13,
          max_augmentations=30)


def _pressures(pr) -> np.ndarray:
    return np.concatenate([p["pressure"][p["active"]] for p in pr.contact.state[0]])


@pytest.fixture(scope="module")
def lagrange_force() -> float:
    """The tied answer: one block [0, L]^2 x [0, 2 L] with the same mesh as the two
    blocks (2 x 2 x 4), the same supports and push; the force through it (N)."""
    md = box_mesh(L, L, 2 * L, 2, 2, 4)
    p = md.points
    tol = 1e-9 * L
    md.node_sets = {"bottom": np.flatnonzero(np.abs(p[:, 2]) < tol),
                    "top": np.flatnonzero(np.abs(p[:, 2] - 2 * L) < tol),
                    "x0": np.flatnonzero(np.abs(p[:, 0]) < tol),
                    "y0": np.flatnonzero(np.abs(p[:, 1]) < tol)}
    pr = SolidProblem(create_fe_mesh(md), [MaterialRegion("all",
                                                          make_material("neo-hookean", **NH))],
                      dirichlet=[Dirichlet("bottom", 2), Dirichlet("x0", 0),
                                 Dirichlet("y0", 1), Dirichlet("top", 2, -PUSH)],
                      newton=TIGHT)
    assert pr.solve().converged
    return float(-pr.reaction_force("top")[2])


@pytest.fixture(scope="module")
def pressed():
    pr = blocks_problem(2, 2, PUSH, **AL)
    res = pr.solve()
    assert res.converged
    return pr, res


def test_default_is_augmented_lagrangian_with_factor_10():
    pair = ContactPair("c", "a", "b", modulus=E)
    assert pair.method == "augmented-lagrangian"
    assert pair.factor == 10.0 and pair.penetration_tol == 5e-5
    assert pair.max_augmentations == 10
    assert ContactPair("c", "a", "b", modulus=E, method="penalty").factor == 100.0


def test_patch_test_gives_the_lagrange_answer(pressed, lagrange_force):
    """With the augmentations the blocks carry the tied block's force to 2e-8 (the
    penalty at the same eps: 2.5e-3 off) with a uniform pressure and no penetration
    beyond the tolerance."""
    pr, res = pressed
    r = pr.contact_results()["blocks"]
    assert r["method"] == "augmented-lagrangian"
    assert 1 <= r["augmentations"] <= AL["max_augmentations"]
    assert r["max_penetration_m"] <= AL["penetration_tol"]
    p = _pressures(pr)
    assert np.ptp(p) <= 1e-9 * p.mean()
    assert r["force_N"] == pytest.approx(lagrange_force, rel=2e-8)
    assert r["force_N"] == pytest.approx(-pr.reaction_force("top")[2], rel=1e-9)
    assert p.mean() * L * L == pytest.approx(lagrange_force, rel=2e-8)
    # the multipliers are the pressure (up to eps times the penetration left)
    lam = np.concatenate(pr.contact.multipliers()["blocks"])
    assert lam.max() == pytest.approx(p.mean(), rel=1e-6)
    penalty = blocks_problem(2, 2, PUSH, method="penalty", factor=10.0)
    assert penalty.solve().converged
    rp = penalty.contact_results()["blocks"]
    assert rp["augmentations"] == 0
    assert abs(rp["force_N"] / lagrange_force - 1) > 1e-3  # the penalty's error
    assert rp["max_penetration_m"] > 1e4 * r["max_penetration_m"]


def test_augmentations_reduce_the_penetration_geometrically():
    """Uzawa at eps = 10 E / h: each update reduces the penetration by a constant factor
    (the structure's compliance over the penalty's), here by more than 10 a time."""
    pens = []
    for n in range(4):
        pr = blocks_problem(2, 2, PUSH, method="augmented-lagrangian", factor=10.0,
                            penetration_tol=1e-30, max_augmentations=n)
        res = pr.solve()
        if n < 3:
            assert not res.converged  # the tolerance cannot be met in n updates
        pens.append(pr.contact_results()["blocks"]["max_penetration_m"])
    pens = np.array(pens)
    assert np.all(pens[1:] < 0.1 * pens[:-1]), pens


def test_spent_budget_is_a_failed_solve_with_its_reason():
    pr = blocks_problem(2, 2, PUSH, method="augmented-lagrangian", factor=10.0,
                        penetration_tol=1e-13, max_augmentations=1)
    res = pr.solve()
    assert not res.converged
    assert "contact 'blocks' (augmented Lagrangian)" in res.reason
    assert "max_augmentations = 1" in res.reason and "penetration_tol = 1e-13" in res.reason


def test_spent_budget_cuts_the_step_back_then_reports():
    """In the stepper a spent budget is a failed attempt: the step is cut back, and at
    dt_min the report names the contact, no traceback from inside."""
    import lambdamuscle as lm
    from lambdamuscle.solvers.stepping import StepFailedError

    pr = blocks_problem(2, 2, PUSH, method="augmented-lagrangian", factor=10.0,
                        penetration_tol=1e-13, max_augmentations=1)
    with pytest.raises(StepFailedError, match="augmented Lagrangian"):
        lm.run_steps(pr, lm.StepControl(t_end=1.0, dt=1.0, dt_min=0.25))


def test_multipliers_released_when_the_blocks_part(pressed):
    """Pressed, then pulled apart: no force remains, and the multipliers of the points
    that left contact go back to 0 (a stale multiplier would hold the open gap)."""
    pr = blocks_problem(2, 2, PUSH, **AL)
    assert pr.solve().converged
    assert np.concatenate(pr.contact.multipliers()["blocks"]).max() > 0
    top = [bc for bc in pr.dirichlet if bc.where == "top"][0]
    top.value = 0.5 * PUSH  # the top now pulled up: the blocks part
    pr.set_time(1.0)
    res = pr.solve()
    assert res.converged
    r = pr.contact_results()["blocks"]
    assert r["force_N"] == 0.0 and r["active_points"] == 0
    assert r["min_gap_m"] > 0
    assert np.all(np.concatenate(pr.contact.multipliers()["blocks"]) == 0.0)


def test_save_restore_multipliers(pressed):
    pr, _ = pressed
    lam = pr.contact.multipliers()["blocks"]
    state = pr.save_state()
    pr.contact._lam[0][0][:] = 123.0
    pr.restore_state(state)
    for a, b in zip(pr.contact.multipliers()["blocks"], lam, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ContactError, match="does not match the contact surfaces"):
        pr.contact.restore([[np.zeros(3)]])


def test_multipliers_round_trip_through_a_checkpoint(pressed, tmp_path):
    """Written with the state, read back into a fresh problem: the same multipliers, and
    the same contact force at the restored displacement (no re-solve)."""
    from lambdamuscle.io.checkpoint import read_checkpoint, write_checkpoint

    pr, _ = pressed
    write_checkpoint(tmp_path, 3, 1.0, pr.save_state())
    fresh = blocks_problem(2, 2, PUSH, **AL)
    ck = read_checkpoint(tmp_path)
    fresh.restore_state(ck.state)
    fresh.build()
    for a, b in zip(fresh.contact.multipliers()["blocks"], pr.contact.multipliers()["blocks"],
                    strict=True):
        np.testing.assert_array_equal(a, b)
    assert fresh.contact_results()["blocks"]["force_N"] == \
        pr.contact_results()["blocks"]["force_N"]


def test_bad_al_parameters():
    for kw, match in [(dict(method="lagrange"), "method = 'lagrange'; allowed"),
                      (dict(penetration_tol=0.0), "penetration_tol = 0.0"),
                      (dict(max_augmentations=-1), "max_augmentations = -1"),
                      (dict(max_augmentations=1.5), "max_augmentations = 1.5")]:
        with pytest.raises(ContactError, match=match):
            ContactPair("c", "a", "b", modulus=E, facing_a=UP, facing_b=DOWN, **kw)


def test_one_evaluation_per_state(pressed):
    """The residual and the tangent at one state share one search and projection; a new
    displacement or new multipliers evaluate again."""
    pr, _ = pressed
    cs = pr.contact
    cs.update()
    n = cs.evaluations
    cs.add_residual(np.zeros(pr.w.x.array.size))
    cs.coo_values()
    assert cs.evaluations == n and cs.reused >= 2
    pr.w.x.array[:] += 1e-12
    cs.update()
    assert cs.evaluations == n + 1
    cs._lam[0][0][0] += 1.0
    cs.update()
    assert cs.evaluations == n + 2
    cs._lam[0][0][0] -= 1.0
    pr.w.x.array[:] -= 1e-12


def test_edge_ramp_points_act_as_a_penalty(pressed):
    """A point in an edge ramp (0 < share < 1) gets no multiplier and does not count in
    the convergence test; its penetration is reported apart (max_penetration_edge_m)."""
    pr, _ = pressed
    cs = pr.contact
    saved = cs.save()
    cs.update()
    p = cs.state[0][0]
    j = int(np.flatnonzero(p["active"])[0])
    p["share"][j] = 0.5
    p["g"][j] = -1e-3  # deep below the other surface's edge line
    assert cs.violation(0) <= AL["penetration_tol"]
    assert cs.penetration(0, edge=True) == pytest.approx(1e-3)
    assert cs.penetration(0) < 1e-3
    cs.augment(0)
    assert cs._lam[0][0][j] == 0.0 and cs._lam[0][0].max() > 0
    cs.restore(saved)
    cs._key = None  # the state above was edited by hand: evaluate again
    cs.update()
    assert cs.results()["blocks"]["max_penetration_edge_m"] == 0.0


def test_re_solves_after_augmentations_keep_the_steps_increment_references():
    """With the increment tests, the re-solves after the multiplier updates resume the
    step (NewtonSolver.solve(resume=True)): their references stay the step's start and
    first work, so the augmented step takes fewer Newton iterations than re-solves that
    start their own references (the small correction measured against itself), and the
    force is the same to within the increment tolerance."""
    from lambdamuscle.solvers.newton import NewtonOptions

    opts = NewtonOptions(convergence="increment", dtol=1e-6, etol=1e-10, atol=1e-30)
    out = {}
    for resume in (True, False):
        pr = blocks_problem(2, 2, PUSH, newton=opts, method="augmented-lagrangian",
                            factor=10.0, penetration_tol=1e-9, max_augmentations=30)
        pr.build()
        if not resume:  # each re-solve a fresh solve
            plain = pr.solver.solve
            pr.solver.solve = lambda resume=False, plain=plain: plain()
        res = pr.solve()
        assert res.converged, res.reason
        r = pr.contact_results()["blocks"]
        assert r["augmentations"] >= 2
        out[resume] = (res.iterations, r["force_N"])
    assert out[True][0] < out[False][0], out
    assert abs(out[True][1] - out[False][1]) <= 1e-4 * abs(out[False][1]), out

