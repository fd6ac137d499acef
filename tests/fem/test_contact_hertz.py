"""Hertz's cylinder in plane strain: an indenter with the parabolic profile z = x^2 / (2R)
(the cylinder of radius R near its contact line) pressed on a block, both in one mesh (a
slab one element thick, u_y = 0 everywhere; the half x >= 0 with the symmetry plane x = 0).

For a load P per unit length (Johnson, "Contact Mechanics", 1985, sec. 4.2; Hertz 1882):

    a  = sqrt(4 P R / (pi E*))      contact half-width
    p(x) = p0 sqrt(1 - x^2 / a^2),  p0 = 2 P / (pi a)
    1 / E* = (1 - nu1^2) / E1 + (1 - nu2^2) / E2

The FE pressures at the contact nodes give a and p0 by a straight-line fit of p^2 against
x^2 (p^2 = p0^2 - (p0 / a)^2 x^2), P from the contact force. Deformable-deformable: the
lip-lip pair (lm.ContactPair, both bodies E, nu); against a rigid plane: the indenter on
lm.UnilateralSupport (E* = E / (1 - nu^2)). Mesh: 24 x 24 hexahedra per body graded
towards the contact (the element at x = a is ~ a / 8), small load (a / R = 0.05,
p0 / E ~ 1 %), neo-Hookean with nu = 0.3."""

from __future__ import annotations

import numpy as np
import pytest
from contact_meshes import graded, structured

from lambdamuscle.fem.boundary import Dirichlet, UnilateralSupport
from lambdamuscle.fem.contact import ContactPair
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.meshdata import MeshData
from lambdamuscle.solvers.newton import NewtonOptions

# nu = 0.3 (compressible, as in Hertz theory): kappa is meant to be a few times mu
pytestmark = pytest.mark.filterwarnings("ignore:neo-hookean. kappa:UserWarning")

R = 10e-3        # cylinder radius (m)
W = 5e-3         # half-width of both bodies (m)
H = 5e-3         # height of each body (m)
T = 0.05e-3      # slab thickness (m)
E, NU = 1e4, 0.3
MU, KAPPA = E / (2 * (1 + NU)), E / (3 * (1 - 2 * NU))
N = 24
RATIO = 25.0
TOL = 1e-9 * W


def _indenter(gap: float) -> MeshData:
    xs = graded(N, W, RATIO)
    zs = graded(N, H, RATIO)
    md = structured(xs, zs, T)
    p = md.points
    prof = p[:, 0] ** 2 / (2 * R) + gap
    p[:, 2] = prof + p[:, 2] * (H - prof) / H  # bottom on the profile, top at z = H
    return md


def _block() -> MeshData:
    xs = graded(N, W, RATIO)
    zs = -graded(N, H, RATIO)[::-1]  # fine at z = 0
    return structured(xs, zs, T)


def _sets(md: MeshData, bodies: dict[str, np.ndarray]) -> None:
    p = md.points
    sets = {"x0": np.flatnonzero(np.abs(p[:, 0]) < TOL), "all_nodes": np.arange(len(p))}
    for name, nodes in bodies.items():
        sets[name] = nodes
    md.node_sets = sets


def _top(md: MeshData) -> np.ndarray:
    return np.flatnonzero(np.abs(md.points[:, 2] - H) < TOL)


def _problem(md: MeshData, dirichlet, contacts=(), supports=()):
    fm = create_fe_mesh(md)
    law = make_material("neo-hookean", mu=MU, kappa=KAPPA)
    return SolidProblem(fm, [MaterialRegion("all", law)],
                        dirichlet=[Dirichlet("x0", 0), Dirichlet("all_nodes", 1), *dirichlet],
                        contacts=contacts, supports=supports,
                        newton=NewtonOptions(rtol=1e-10, atol=1e-14))


def _fit(x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(a, p0) of p^2 = p0^2 - (p0 / a)^2 x^2 over the loaded points (the outermost left
    out: it straddles the edge)."""
    keep = p > 0
    order = np.argsort(x[keep])
    xk, pk = x[keep][order][:-1], p[keep][order][:-1]
    slope, icpt = np.polyfit(xk**2, pk**2, 1)
    p0 = np.sqrt(icpt)
    return float(p0 / np.sqrt(-slope)), float(p0)


def _hertz(load: float, e_star: float) -> tuple[float, float]:
    a = np.sqrt(4 * load * R / (np.pi * e_star))
    return float(a), float(2 * load / (np.pi * a))


def _merge(lower: MeshData, upper: MeshData) -> tuple[MeshData, int]:
    n = len(lower.points)
    md = MeshData(np.vstack([lower.points, upper.points]),
                  np.vstack([lower.cells, upper.cells + n]), "hexahedron",
                  cell_sets={"all": np.arange(len(lower.cells) + len(upper.cells))})
    return md, n


PUSH = 2.6e-5  # the indenter's top moves down by this (m): a / R ~ 0.05


@pytest.mark.parametrize("method", [
    dict(method="penalty", factor=100.0),
    # a tenth of the penalty, the multipliers updated until the penetration is 1e-3 PUSH
    dict(method="augmented-lagrangian", factor=10.0, penetration_tol=1e-3 * PUSH,
         max_augmentations=20)], ids=["penalty", "augmented-lagrangian"])
def test_hertz_cylinder_on_block_deformable_deformable(method):
    block, ind = _block(), _indenter(0.0)
    md, n = _merge(block, ind)
    p = md.points
    top_block = np.flatnonzero(np.abs(block.points[:, 2]) < TOL)
    bottom_ind = n + np.flatnonzero(np.abs(ind.points[:, 2] - ind.points[:, 0] ** 2 / (2 * R))
                                    < TOL)
    _sets(md, {"block_top": top_block, "indenter_bottom": bottom_ind,
               "bottom": np.flatnonzero(np.abs(p[:, 2] + H) < TOL),
               "top": n + _top(ind)})
    pair = ContactPair("hertz", "block_top", "indenter_bottom", modulus=E,
                       facing_a=((0, 0, 1), 0.5), facing_b=((0, 0, -1), 0.5), **method)
    pr = _problem(md, [Dirichlet("bottom", 2), Dirichlet("top", 2, -PUSH)], contacts=[pair])
    res = pr.solve()
    assert res.converged
    r = pr.contact_results()["hertz"]
    load = 2 * r["force_N"] / T  # both halves, per unit length
    # force_N sums the normal forces; on the curved surface their z parts, to 1e-3
    assert load == pytest.approx(-2 * pr.reaction_force("top")[2] / T, rel=1e-3)
    a_h, p0_h = _hertz(load, E / (2 * (1 - NU**2)))
    # the pressure at the block's nodes (pass block -> indenter; two passes: weight 1/2 each,
    # the pressure itself is the full eps <-g>)
    ps = pr.contact.state[0][0]
    a, p0 = _fit(ps["slave"].X[:, 0], ps["pressure"])
    print(f"deformable: P = {load:.4g} N/m, a = {a:.4g} (Hertz {a_h:.4g}) m, p0 = {p0:.4g} "
          f"(Hertz {p0_h:.4g}) Pa, a/R = {a_h / R:.3g}, penetration "
          f"{r['max_penetration_m']:.3g} m, {r['augmentations']} augmentations "
          f"({method['method']})")
    assert a_h / R == pytest.approx(0.05, rel=0.3)  # the regime the test is for
    assert a == pytest.approx(a_h, rel=0.05)
    assert p0 == pytest.approx(p0_h, rel=0.05)
    assert r["max_penetration_m"] < 0.02 * PUSH
    if method["method"] == "augmented-lagrangian":
        assert r["max_penetration_m"] <= method["penetration_tol"]
        assert r["augmentations"] >= 1


def test_hertz_cylinder_on_rigid_plane():
    ind = _indenter(0.0)
    md = MeshData(ind.points, ind.cells, "hexahedron",
                  cell_sets={"all": np.arange(len(ind.cells))})
    p = md.points
    bottom = np.flatnonzero(np.abs(p[:, 2] - p[:, 0] ** 2 / (2 * R)) < TOL)
    _sets(md, {"bottom_face": bottom, "top": _top(md)})
    sup = UnilateralSupport("bottom_face", normal=(0.0, 0.0, -1.0), origin=(0.0, 0.0, 0.0),
                            modulus=E, factor=100.0, facing=((0, 0, -1), 0.5))
    push = 0.6 * PUSH  # the rigid plane: the same a with about half the approach
    pr = _problem(md, [Dirichlet("top", 2, -push)], supports=[sup])
    assert pr.solve().converged
    load = 2 * pr.support_force(0) / T
    a_h, p0_h = _hertz(load, E / (1 - NU**2))
    k = pr.support_info[0]["penalty"]
    u = pr._geometry_displacement()
    X = pr.mesh.geometry.x
    on = np.abs(X[:, 2] - X[:, 0] ** 2 / (2 * R)) < TOL
    # the vertex rule: the nodal pressure is k times the node's penetration
    pen = -(X[on, 2] + u[on, 2])
    a, p0 = _fit(X[on, 0], k * np.maximum(pen, 0.0))
    print(f"rigid: P = {load:.4g} N/m, a = {a:.4g} (Hertz {a_h:.4g}) m, p0 = {p0:.4g} "
          f"(Hertz {p0_h:.4g}) Pa")
    assert a == pytest.approx(a_h, rel=0.05)
    assert p0 == pytest.approx(p0_h, rel=0.05)
