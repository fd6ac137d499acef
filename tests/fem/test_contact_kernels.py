"""The compiled contact kernels (fem/contact_kernels.py) against the NumPy reference
(``LAMBDAMUSCLE_CONTACT_KERNELS=0``): the per-point state (closest facet, gap, normal,
shape functions, share, pressures, forces), the residual and the tangent entries, from the
same kept search and warm-start record, on the two-block patch test, non-matching blocks
moved and slid (the search kept and redone, tangent entries outside the pattern), the
Hertz cylinder pressed into its block and the Badin face's lips at a closed state; the
same Newton iterates; the helpers; a non-finite state."""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest
from contact_meshes import L, blocks_problem

from lambdamuscle.fem import contact_kernels
from lambdamuscle.fem.contact_search import facet_reach, nodal_normals

sys.path.insert(0, str(Path(__file__).parents[1]))

KEYS = ("facet", "g", "N", "n", "share", "pressure", "raw", "force", "valid", "active")


def _evaluate(cs, monkeypatch, compiled: bool, record) -> tuple:
    """State, residual, tangent entries and dropped count at the current displacement,
    from ``record`` = (searches, warm-start record)."""
    monkeypatch.setenv(contact_kernels.ENV, "1" if compiled else "0")
    cs._searches, cs._last_proj = copy.deepcopy(record)
    cs._key = None
    b = np.zeros(len(cs.problem.w.x.array))
    cs.add_residual(b)
    K = cs.coo_values()
    state = [[{k: p[k].copy() for k in KEYS} for p in passes] for passes in cs.state]
    return state, b, K, cs.dropped


def _compare(cs, monkeypatch) -> tuple:
    """Both paths at the current state; asserts they agree (to the last bit on IEEE
    arithmetic, asserted to 1e-14 of each quantity's scale) and returns the compiled one."""
    record = copy.deepcopy((cs._searches, cs._last_proj))
    ref = _evaluate(cs, monkeypatch, False, record)
    got = _evaluate(cs, monkeypatch, True, record)
    h = cs._eps[0][1]
    for passes_r, passes_g in zip(ref[0], got[0], strict=True):
        for r, g in zip(passes_r, passes_g, strict=True):
            assert np.array_equal(r["valid"], g["valid"])
            assert np.array_equal(r["active"], g["active"])
            v = r["valid"]
            assert np.array_equal(r["facet"][v], g["facet"][v])
            for key in ("g", "N", "n", "share", "pressure", "raw", "force"):
                scale = {"g": h}.get(key, max(1.0, float(np.abs(r[key][v]).max(initial=0))))
                assert np.max(np.abs(r[key][v] - g[key][v]), initial=0.0) <= 1e-14 * scale, key
    for a, b in ((ref[1], got[1]), (ref[2], got[2])):
        assert np.max(np.abs(a - b), initial=0.0) <= 1e-14 * max(np.abs(a).max(initial=0), 1e-300)
    assert ref[3] == got[3]  # the tangent entries outside the pattern
    return got


def test_patch_test_state_residual_and_tangent(monkeypatch):
    pr = blocks_problem(2, 2, 0.02 * L)
    assert pr.solve().converged
    state, b, K, dropped = _compare(pr.contact, monkeypatch)
    assert sum(int(p["active"].sum()) for p in state[0]) == 18
    assert np.abs(b).max() > 0 and np.abs(K).max() > 0 and dropped == 0


def test_moved_and_slid_blocks(monkeypatch):
    """Non-matching blocks under smooth random deformations and slides of 0.4 h: the
    search is kept for some states and redone for others; with every other entry of the
    extra tangent pattern taken out, entries fall outside it (counted alike)."""
    from lambdamuscle.fem.contact_search import FacetSearch

    pr = blocks_problem(2, 3, 0.02 * L)
    assert pr.solve().converged
    cs = pr.contact
    cs._keys = cs._keys[::2].copy()
    h = cs._eps[0][1]
    cs._searches = [[FacetSearch(k=1, kept=4, move=0.25 * h) for _ in p] for p in cs._searches]
    V, mapping = pr.displacement_space()
    X = V.tabulate_dof_coordinates()
    upper = X[:, 2] > L * (1 + 1e-9)
    rng = np.random.default_rng(7)
    dropped = 0
    for step in range(9):
        du = np.zeros((len(X), 3))
        for c in range(3):
            k = rng.standard_normal(3) * 2 * np.pi / L
            du[:, c] = 0.02 * h * np.sin(X @ k + rng.uniform(0, 2 * np.pi))
        pr.w.x.array[mapping] += du.ravel()
        if step % 3 == 2:
            slide = 0.4 * h * np.array([1.0, 0.3, 0.0])
            pr.w.x.array[mapping.reshape(-1, 3)[upper]] += slide
            pr.w.x.array[cs.surfaces[0][1].gdofs - cs._r0] += slide  # its interface too
        pr.w.x.scatter_forward()
        state, *_, d = _compare(cs, monkeypatch)
        assert any(p["active"].any() for p in state[0])
        dropped += d
    searches = [s for p in cs._searches for s in p]
    assert sum(s.reused for s in searches) > 0
    assert sum(s.searches for s in searches) > len(searches)
    assert dropped > 0


@pytest.mark.filterwarnings("ignore:neo-hookean. kappa:UserWarning")
def test_hertz_cylinder_pressed_into_its_block(monkeypatch):
    """The graded Hertz meshes (a curved indenter on a block, 24 x 24 cells each), the
    indenter's surface moved into the block (no solve): many points active."""
    import test_contact_hertz as hz

    from lambdamuscle.fem.boundary import Dirichlet
    from lambdamuscle.fem.contact import ContactPair

    block, ind = hz._block(), hz._indenter(0.0)
    md, n = hz._merge(block, ind)
    p = md.points
    top_block = np.flatnonzero(np.abs(block.points[:, 2]) < hz.TOL)
    bottom_ind = n + np.flatnonzero(
        np.abs(ind.points[:, 2] - ind.points[:, 0] ** 2 / (2 * hz.R)) < hz.TOL)
    hz._sets(md, {"block_top": top_block, "indenter_bottom": bottom_ind,
                  "bottom": np.flatnonzero(np.abs(p[:, 2] + hz.H) < hz.TOL),
                  "top": n + hz._top(ind)})
    pair = ContactPair("hertz", "block_top", "indenter_bottom", modulus=hz.E,
                       facing_a=((0, 0, 1), 0.5), facing_b=((0, 0, -1), 0.5))
    pr = hz._problem(md, [Dirichlet("bottom", 2), Dirichlet("top", 2, -hz.PUSH)],
                     contacts=[pair])
    pr.build()
    cs = pr.contact
    # the indenter's surface moved into the block, the block's surface waved a little
    # (the contact sees the surfaces' displacements only)
    block_s, ind_s = cs.surfaces[0]
    w = pr.w.x.array
    w[ind_s.gdofs[:, 2] - cs._r0] -= 4 * hz.PUSH
    w[block_s.gdofs[:, 2] - cs._r0] += 1e-2 * hz.PUSH * np.sin(block_s.X[:, 0] / hz.W * 7)
    pr.w.x.scatter_forward()
    state, b, K, _ = _compare(pr.contact, monkeypatch)
    assert sum(int(p["active"].sum()) for p in state[0]) > 20


def test_same_newton_iterates():
    """The augmented-Lagrangian blocks solved with either path: the same residual history
    and multipliers."""
    import os

    al = dict(method="augmented-lagrangian", factor=10.0, penetration_tol=1e-12,
              max_augmentations=30)
    out = []
    for flag in ("0", "1"):
        os.environ[contact_kernels.ENV] = flag
        try:
            pr = blocks_problem(2, 3, 0.02 * L, **al)
            res = pr.solve()
        finally:
            os.environ.pop(contact_kernels.ENV)
        assert res.converged
        out.append((np.array(res.residual_norms), pr.contact.multipliers()["blocks"]))
    (n0, l0), (n1, l1) = out
    assert len(n0) == len(n1) > 3
    assert np.allclose(n0, n1, rtol=1e-9, atol=1e-14 * n0[0])
    for a, b in zip(l0, l1, strict=True):
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * max(a.max(), 1.0))


def test_helpers_equal_numpy():
    """Nodal normals and facet centres / reach of random quadrilaterals and triangles (a
    repeated node) equal the NumPy functions."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal((60, 3))
    facets = np.array([rng.choice(60, 4, replace=False) for _ in range(40)], dtype=np.int64)
    facets[::5, 3] = facets[::5, 2]  # triangles
    assert np.array_equal(contact_kernels.nodal_normals(facets, x),
                          nodal_normals(facets, x, len(x)))
    c, reach = contact_kernels.facet_centres(facets, x)
    assert np.array_equal(c, x[facets].mean(axis=1))
    assert reach == facet_reach(x[facets])


@pytest.mark.parametrize("value, on", [("1", True), ("0", False), ("off", False),
                                       ("no", False), (" OFF ", False), ("yes", True)])
def test_switch(monkeypatch, value, on):
    monkeypatch.setenv(contact_kernels.ENV, value)
    assert contact_kernels.enabled() is on


def test_pointer_needs_contiguous_known_dtypes():
    ffi = contact_kernels.kernels().ffi
    with pytest.raises(TypeError, match="C-contiguous"):
        contact_kernels.ptr(ffi, np.zeros((4, 3))[:, 0])
    with pytest.raises(TypeError, match="float32"):
        contact_kernels.ptr(ffi, np.zeros(3, dtype=np.float32))


@pytest.mark.parametrize("flag", ["0", "1"])
def test_non_finite_state_is_a_nan_residual(monkeypatch, flag):
    """A NaN displacement at a surface node: no evaluation (no kd-tree error), a NaN
    residual at the surfaces' rows (Newton's line search treats it as any NaN), no
    tangent entries; a finite state afterwards evaluates as before."""
    monkeypatch.setenv(contact_kernels.ENV, flag)
    pr = blocks_problem(2, 2, 0.02 * L)
    assert pr.solve().converged
    cs = pr.contact
    good = cs.results()
    dof = cs.surfaces[0][0].gdofs[0, 2] - cs._r0
    keep = pr.w.x.array[dof]
    pr.w.x.array[dof] = np.nan
    b = np.zeros(len(pr.w.x.array))
    cs.add_residual(b)
    assert cs.nonfinite and np.isnan(b).any()
    assert not np.any(cs.coo_values())
    pr.w.x.array[dof] = keep
    cs.add_residual(np.zeros(len(pr.w.x.array)))
    assert not cs.nonfinite
    assert cs.results()["blocks"]["force_N"] == pytest.approx(good["blocks"]["force_N"],
                                                               rel=1e-12)


def test_badin_face_lips_closed(monkeypatch):
    """The closure gesture's lip-lip pair on the Badin face (surfaces of ~300 nodes): the
    lower lip's surface raised past the upper one (penetrations up to a few tenths of a mm)
    and waved, with multipliers on part of the points."""
    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.experiments.gestures import gesture_model_dict, gesture_model_path
    from lambdamuscle.modelfile import prepare
    from lambdamuscle.modelfile.model import model_from_dict
    from shared_data import require_badin

    raw = gesture_model_dict("closure", "dfm", require_badin(), t_end=0.01, progress=False)
    raw["muscles"] = []  # the contact alone
    model = model_from_dict(raw, gesture_model_path("closure", "dfm"))
    pr = prepare(model, MPI.COMM_WORLD).problem
    cs = pr.contact
    upper, lower = cs.surfaces[0]
    h = cs._eps[0][1]
    # the lower surface raised by the 30th percentile of the vertical distances to the
    # upper one, plus a smooth wave of 0.1 h
    from scipy.spatial import cKDTree

    _, near = cKDTree(upper.X[:, [0, 1]]).query(lower.X[:, [0, 1]])
    lift = np.percentile(upper.X[near, 2] - lower.X[:, 2], 30)
    w = pr.w.x.array
    w[lower.gdofs[:, 2] - cs._r0] += lift + 0.1 * h * np.sin(lower.X[:, 1] / h)
    w[upper.gdofs[:, 0] - cs._r0] += 0.1 * h * np.cos(upper.X[:, 1] / h)
    pr.w.x.scatter_forward()
    cs._key = None
    cs.update()
    lam = [np.where(p["active"], p["raw"] * 0.5, 0.0) for p in cs.state[0]]
    cs.restore([lam])
    for _ in range(2):  # the second time from the first's warm starts and kept search
        state, b, K, _ = _compare(cs, monkeypatch)
    active = sum(int(p["active"].sum()) for p in state[0])
    assert active > 50
    assert max(-p["g"][p["valid"]].min() for p in state[0]) > 0.5 * h / 10
