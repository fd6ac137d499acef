"""Muscles on any cell set, with fibre fields of their own: under a homogeneous deformation F
the first Piola stress in each cell is the tissue's plus, for every muscle m whose cells hold
it, s_m(lam_bar_m) dlam_bar_m/dF with lam_bar_m = J^(-1/3) |F a_m| and

    dlam_bar/dF = J^(-1/3) (F a) (x) a / |F a| - lam_bar / 3 F^-T

(computed here by hand in NumPy); overlapping muscles superpose, a muscle spanning two
material regions acts in both, the tangent matches finite differences and Newton converges
quadratically."""

from __future__ import annotations

import numpy as np
import pytest
from fd_tangent import tangent_fd_error

from lambdamuscle._dolfinx import basix, dolfinx
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.polyline_cells import PolylineFibres
from lambdamuscle.mesh.sets import cell_set_where
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.fe_muscle import Muscle, MuscleError
from lambdamuscle.muscle.params import DFMParams, HillParams

L = 1e-3
F_HOM = np.array([[1.12, 0.05, 0.0], [0.02, 0.93, 0.04], [0.0, -0.03, 0.97]])
A_X = np.array([1.0, 0.0, 0.0])
A_YZ = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)


def _mesh():
    md = box_mesh(L, L, L, 2, 2, 2)
    cell_set_where(md, lambda x: x[:, 0] < 0.5 * L, name="left")
    cell_set_where(md, lambda x: x[:, 0] > 0.5 * L, name="right")
    cell_set_where(md, lambda x: x[:, 2] < 0.5 * L, name="lower")
    return md


def _problem(md, muscles, regions=None):
    fm = create_fe_mesh(md)
    regions = regions or [MaterialRegion("all", make_material("neo-hookean", mu=100.0,
                                                              kappa=1e6))]
    return SolidProblem(fm, regions, muscles=muscles, formulation="displacement")


def _cell_piola(pr) -> tuple[np.ndarray, np.ndarray]:
    """(P per local cell at its centre (n, 3, 3), cell centroids (n, 3)) under F_HOM."""
    pr.interpolate_displacement(lambda x: (F_HOM - np.eye(3)) @ x)
    pr.set_time(0.0)
    for m in pr.muscles:
        m.on_time(0.0)
    n = pr.fm.num_local_cells
    # at the quadrature points (where the muscles' fibre fields live); F is homogeneous,
    # so every point of a cell has the same P
    qp, _ = basix.make_quadrature(pr.mesh.basix_cell(), pr.quadrature_degree)
    out = np.zeros((n, 3, 3))
    for tag, cells in enumerate(pr.region_cells):
        if len(cells) == 0:
            continue
        expr = compile_expression(pr.first_piola(tag, pr.kinematics()), qp)
        vals = np.asarray(expr.eval(pr.mesh, cells)).reshape(len(cells), len(qp), 3, 3)
        np.testing.assert_allclose(vals, np.broadcast_to(vals[:, :1], vals.shape),
                                   rtol=1e-11, atol=1e-6)
        out[cells] = vals[:, 0]
    mid = dolfinx.mesh.compute_midpoints(pr.mesh, 3, np.arange(n, dtype=np.int32))
    return out, mid


def _active_piola(F, a, s):
    """s dlam_bar/dF for the fibre a (closed form)."""
    J = np.linalg.det(F)
    Fa = F @ a
    lam = np.linalg.norm(Fa)
    lam_bar = J ** (-1 / 3) * lam
    d = J ** (-1 / 3) * np.outer(Fa, a) / lam - lam_bar / 3.0 * np.linalg.inv(F).T
    return s(lam_bar) * d


def _hill(a):
    return lambda lam: laws.hill_stress(lam, a, 2e4)


def test_overlapping_muscles_superpose():
    md = _mesh()
    base, mid = _cell_piola(_problem(md, []))
    muscles = [Muscle("mx", "left", HillParams(sigma_max=2e4, activation=0.7), fibres=A_X),
               Muscle("myz", "lower", HillParams(sigma_max=2e4, activation=0.4),
                      fibres=lambda x: np.tile(A_YZ, (len(x), 1)))]
    P, _ = _cell_piola(_problem(md, muscles))
    left, lower = mid[:, 0] < 0.5 * L, mid[:, 2] < 0.5 * L
    assert (left & lower).any() and (left & ~lower).any() and (~left & ~lower).any()
    for c in range(len(P)):
        want = base[c].copy()
        if left[c]:
            want += _active_piola(F_HOM, A_X, _hill(0.7))
        if lower[c]:
            want += _active_piola(F_HOM, A_YZ, _hill(0.4))
        np.testing.assert_allclose(P[c], want, rtol=1e-10, atol=1e-9 * 2e4)
    # the active part is not negligible: the test can fail
    assert np.abs(P[left & lower] - base[left & lower]).max() > 1e3


def test_muscle_spanning_two_regions_and_union():
    md = _mesh()
    regions = [MaterialRegion("left", make_material("neo-hookean", mu=100.0, kappa=1e6)),
               MaterialRegion("right", make_material("neo-hookean", mu=300.0, kappa=1e6))]
    base, mid = _cell_piola(_problem(md, [], regions))
    law = HillParams(sigma_max=2e4, activation=0.5)
    P, _ = _cell_piola(_problem(md, [Muscle("m", "lower", law, fibres=A_YZ)], regions))
    lower = mid[:, 2] < 0.5 * L
    assert (lower & (mid[:, 0] < 0.5 * L)).any() and (lower & (mid[:, 0] > 0.5 * L)).any()
    for c in range(len(P)):
        want = base[c] + (_active_piola(F_HOM, A_YZ, _hill(0.5)) if lower[c] else 0.0)
        np.testing.assert_allclose(P[c], want, rtol=1e-10, atol=1e-9 * 2e4)
    # a union "A+B" of two sets with the problem's fibres (x)
    pr = SolidProblem(create_fe_mesh(md), regions, fibres=A_X, formulation="displacement",
                      muscles=[Muscle("u", "left+lower", law)])
    Pu, _ = _cell_piola(pr)
    inside = (mid[:, 0] < 0.5 * L) | lower
    for c in range(len(Pu)):
        want = base[c] + (_active_piola(F_HOM, A_X, _hill(0.5)) if inside[c] else 0.0)
        np.testing.assert_allclose(Pu[c], want, rtol=1e-10, atol=1e-9 * 2e4)


def test_own_fibres_give_the_muscles_stretch():
    md = _mesh()
    pts = np.array([[0.0, 0.0, 0.0], [0.0, L, L]])  # a polyline along (0, 1, 1)
    law = DFMParams(sigma_max=1e4, lambda_star=0.9, k=5.0)
    pr = _problem(md, [Muscle("m", "lower", law, fibres=PolylineFibres([pts]))])
    pr.interpolate_displacement(lambda x: (F_HOM - np.eye(3)) @ x)
    lam = pr.muscles[0].current_stretch()
    J = np.linalg.det(F_HOM)
    np.testing.assert_allclose(lam, J ** (-1 / 3) * np.linalg.norm(F_HOM @ A_YZ), rtol=1e-12)
    assert pr.muscles[0].region is None and pr.muscles[0].regions == [0]


def test_tangent_and_newton_with_overlapping_muscles():
    md = _mesh()
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2)]
    muscles = [Muscle("mx", "left", HillParams(sigma_max=2e4, activation=0.6), fibres=A_X),
               Muscle("myz", "lower", DFMParams(sigma_max=2e4, lambda_star=0.9, k=5.0),
                      fibres=A_YZ)]
    pr = SolidProblem(create_fe_mesh(md),
                      [MaterialRegion("all", make_material("neo-hookean", mu=1e3, kappa=1e6))],
                      muscles=muscles, dirichlet=bcs)
    pr.interpolate_displacement(lambda x: np.vstack([0.05 * x[0] + 0.02 * x[1],
                                                     -0.03 * x[1] + 0.01 * x[2],
                                                     -0.02 * x[2] + 0.01 * x[0] ** 2 / L]))
    assert tangent_fd_error(pr, seed=3) < 1e-6
    pr.w.x.array[:] = 0.0
    pr.interpolate_displacement(lambda x: 0.0 * x)
    pr.w.x.array[pr._j_map] = 1.0
    res = pr.solve()
    assert res.converged, res
    r = np.asarray(res.residual_norms)
    assert r[-1] < 1e-8 * r[0]
    # quadratic convergence at the end: e_{k+1} <= C e_k^2 (relative residuals)
    e = r / r[0]
    assert e[-2] < 100.0 * e[-3] ** 2, e


def test_muscle_errors():
    md = _mesh()
    with pytest.raises(MuscleError, match=r"unknown cell set 'lowr' \(did you mean 'lower'"):
        _problem(md, [Muscle("m", "lowr", HillParams(sigma_max=1e4, activation=0.5),
                             fibres=A_X)])
    with pytest.raises(MuscleError, match="missing fibre directions"):
        _problem(md, [Muscle("m", "lower", HillParams(sigma_max=1e4, activation=0.5))])


def _mpi_problem():
    md = box_mesh(2 * L, L, L, 6, 3, 3)
    cell_set_where(md, lambda x: x[:, 0] < L, name="left")
    cell_set_where(md, lambda x: x[:, 0] > L, name="right")
    cell_set_where(md, lambda x: x[:, 2] < 0.5 * L, name="lower")
    fibre = PolylineFibres([np.array([[0.0, 0.0, 0.0], [2 * L, L, 0.5 * L]])])
    muscles = [Muscle("mx", "left", HillParams(sigma_max=2e4, activation=0.1), fibres=A_X),
               Muscle("md", "lower", HillParams(sigma_max=2e4, activation=0.15), fibres=fibre)]
    regions = [MaterialRegion("left", make_material("neo-hookean", mu=1e4, kappa=1e7)),
               MaterialRegion("right", make_material("neo-hookean", mu=3e4, kappa=1e7))]
    bcs = [Dirichlet("xmin", c) for c in range(3)]
    return SolidProblem(create_fe_mesh(md), regions, muscles=muscles, dirichlet=bcs)


def test_two_ranks_match_one(tmp_path):
    from pathlib import Path

    from mpi_script import run_on_ranks  # tests/

    one = run_on_ranks(Path(__file__), 1, tmp_path / "one.json")
    two = run_on_ranks(Path(__file__), 2, tmp_path / "two.json")
    assert two["ranks"] == 2
    np.testing.assert_allclose(two["u"], one["u"], rtol=1e-9, atol=1e-15)
    assert np.abs(one["u"]).max() > 1e-5   # the muscles moved it


if __name__ == "__main__":
    import json
    import sys
    from pathlib import Path

    from mpi4py import MPI

    pr = _mpi_problem()
    pr.set_time(1.0)
    assert pr.solve().converged
    pts = [[2 * L, 0.5 * L, 0.5 * L], [1.5 * L, L, 0.0], [0.7 * L, 0.2 * L, 0.9 * L]]
    u = pr.displacement_at(pts)
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps({"u": u.tolist(),
                                                 "ranks": MPI.COMM_WORLD.size}))
