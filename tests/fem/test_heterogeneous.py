"""Two materials on two cell sets of a bar in series along x (split at x = L/2), and the
model errors for regions that do not cover the mesh, overlap, or lack fibres.

Series bar, exact: with the lateral displacements held (uniaxial strain, F = diag(l_i, 1, 1)
in each half) every half is homogeneous, the Q1/P0 element represents the kinked u_x exactly,
and the nominal stress P11 is the same in both halves. Each half's stretch is the inverse of
the closed form P11(l) = analytic.first_piola(diag(l, 1, 1))[0, 0] at the common P11.

Series bar, laterally free: the halves want different lateral contractions at the same force,
so the interface is not a homogeneous state (Saint-Venant boundary layer) and the closed-form
series rule holds only approximately; but the average of P11 over each half still equals the
end force / A exactly (test the weak form with a v_x that is linear over one half and
constant over the other).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from lambdamuscle import analytic
from lambdamuscle._dolfinx import dolfinx, ufl
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, ModelError, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.sets import cell_set_where
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

H = 1e-3  # cross-section H x H
TIGHT = NewtonOptions(rtol=1e-12, atol=1e-20)


def _bar(length: float, nx: int):
    md = box_mesh(length, H, H, nx, 1, 1)
    cell_set_where(md, lambda c: c[:, 0] < 0.5 * length, "left")
    cell_set_where(md, lambda c: c[:, 0] > 0.5 * length, "right")
    return md


def _half_averages(pr: SolidProblem, tag: int) -> tuple[float, float]:
    """(average F11, average P11) over the cells of region ``tag`` (reference volume)."""
    V0 = dolfinx.fem.functionspace(pr.mesh, ("DG", 0))
    ind = dolfinx.fem.Function(V0)
    dofs = V0.dofmap.list[pr.region_cells[tag], 0]
    ind.x.array[dofs] = 1.0
    u, p, _ = pr.fields()
    kin = pr.kinematics(u)
    dx = ufl.dx(domain=pr.mesh, metadata={"quadrature_degree": pr.quadrature_degree})
    P = pr.first_piola(tag, kin, p if pr.mixed else None)

    def integral(e):
        return dolfinx.fem.assemble_scalar(dolfinx.fem.form(ind * e * dx))

    vol = integral(1.0)
    return integral(kin.F[0, 0]) / vol, integral(P[0, 0]) / vol


def _solve(pr: SolidProblem) -> None:
    run_steps(pr, StepControl(t_end=1.0, dt=0.25))


@pytest.mark.parametrize("order", ["soft-first", "stiff-first"])
def test_series_bar_uniaxial_strain_exact(order):
    L = 2e-3
    soft = dict(mu=1e3, kappa=1e6)
    stiff = dict(mu=4e3, kappa=4e6)
    md = _bar(L, 2)
    fm = create_fe_mesh(md)
    regions = [MaterialRegion("left", make_material("neo-hookean", **soft)),
               MaterialRegion("right", make_material("neo-hookean", **stiff))]
    if order == "stiff-first":
        regions.reverse()
    d = 0.2 * L
    bcs = [Dirichlet("xmin", 0), Dirichlet("xmax", 0, lambda t: t * d),
           Dirichlet("ymin", 1), Dirichlet("ymax", 1), Dirichlet("zmin", 2), Dirichlet("zmax", 2)]
    pr = SolidProblem(fm, regions, dirichlet=bcs, newton=TIGHT)
    _solve(pr)
    force = -pr.reaction_force("xmin")[0]
    assert pr.reaction_force("xmax")[0] == pytest.approx(force, rel=1e-9)
    P_common = force / H**2

    def stretch(prm):
        return brentq(
            lambda s: analytic.first_piola("neo-hookean", prm, np.diag([s, 1.0, 1.0]))[0, 0]
            - P_common, 0.5, 3.0, xtol=1e-15, rtol=1e-14)

    lam_soft, lam_stiff = stretch(soft), stretch(stiff)
    assert lam_soft - 1.0 > 2.0 * (lam_stiff - 1.0)  # the split is really heterogeneous
    # total elongation: the sum of the halves' closed-form elongations
    elong = 0.5 * L * (lam_soft - 1.0) + 0.5 * L * (lam_stiff - 1.0)
    assert elong == pytest.approx(d, rel=1e-6)
    # each half's stretch and stress
    tag_left = 0 if order == "soft-first" else 1
    F_left, P_left = _half_averages(pr, tag_left)
    F_right, P_right = _half_averages(pr, 1 - tag_left)
    assert F_left == pytest.approx(lam_soft, rel=1e-9)
    assert F_right == pytest.approx(lam_stiff, rel=1e-9)
    assert P_left == pytest.approx(P_common, rel=1e-8)
    assert P_right == pytest.approx(P_common, rel=1e-8)


def test_series_bar_laterally_free():
    L, nx = 8e-3, 8
    soft = dict(mu=1e3, kappa=1e7)
    stiff = dict(mu=4e3, kappa=1e7)
    fm = create_fe_mesh(_bar(L, nx))
    d = 0.2 * L
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
           Dirichlet("xmax", 0, lambda t: t * d)]
    pr = SolidProblem(fm, [MaterialRegion("left", make_material("neo-hookean", **soft)),
                           MaterialRegion("right", make_material("neo-hookean", **stiff))],
                      dirichlet=bcs, newton=TIGHT)
    _solve(pr)
    force = -pr.reaction_force("xmin")[0]
    assert pr.reaction_force("xmax")[0] == pytest.approx(force, rel=1e-9)
    P_common = force / H**2
    # the same force in both halves: exact, whatever the lateral boundary layer
    (F_left, P_left), (F_right, P_right) = _half_averages(pr, 0), _half_averages(pr, 1)
    assert P_left == pytest.approx(P_common, rel=1e-8)
    assert P_right == pytest.approx(P_common, rel=1e-8)
    # the halves' mean stretches add up to the prescribed elongation (exact kinematics)
    assert 0.5 * L * (F_left + F_right - 2.0) == pytest.approx(d, rel=1e-9)

    # series rule from the closed form: approximate (boundary layer of width ~H at the
    # interface on a bar of length 8 H: a few per cent)
    def stretch(prm, P):
        return brentq(lambda s: analytic.uniaxial("neo-hookean", prm, s).P11 - P, 0.5, 3.0,
                      xtol=1e-15)

    assert F_left == pytest.approx(stretch(soft, P_common), rel=0.05)
    assert F_right == pytest.approx(stretch(stiff, P_common), rel=0.05)
    P_series = brentq(lambda P: 0.5 * L * (stretch(soft, P) + stretch(stiff, P) - 2.0) - d,
                      10.0, 2e3, xtol=1e-12)
    assert force / H**2 == pytest.approx(P_series, rel=0.05)
    assert F_left > F_right  # the soft half stretches more


# ---------------------------------------------------------------- model errors


def _two_set_mesh():
    md = _bar(2e-3, 2)
    return create_fe_mesh(md)


def test_cell_in_no_region():
    fm = _two_set_mesh()
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, [MaterialRegion("left", make_material("neo-hookean", mu=1e3,
                                                                  kappa=1e6))])
    msg = str(ei.value)
    assert "1 cells have no material" in msg, msg


def test_overlapping_regions_name_both_sets():
    fm = _two_set_mesh()
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    mr = make_material("mooney-rivlin", c10=500.0, kappa=1e6)
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, [MaterialRegion("left", nh), MaterialRegion("right", nh),
                          MaterialRegion("all", mr)])
    msg = str(ei.value)
    assert "'left'" in msg and "'all'" in msg, msg


def test_overlap_count_refers_to_the_named_sets():
    """'left' and 'all' share one cell ('right' and 'all' the other): the count in the
    message is of the cells in both *named* sets."""
    fm = _two_set_mesh()
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, [MaterialRegion("left", nh), MaterialRegion("right", nh),
                          MaterialRegion("all", nh)])
    msg = str(ei.value)
    assert "'left' and 'all'" in msg and "(1 cells in both)" in msg, msg


def test_unknown_cell_set_suggests_close_name():
    fm = _two_set_mesh()
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, [MaterialRegion("left", nh), MaterialRegion("rigth", nh)])
    msg = str(ei.value)
    assert "'rigth'" in msg and "did you mean 'right'" in msg and "neo-hookean" in msg, msg


def test_empty_cell_set_is_named():
    md = _bar(2e-3, 2)
    md.cell_sets["nothing"] = np.zeros(0, dtype=np.int64)
    fm = create_fe_mesh(md)
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    with pytest.raises(ModelError, match="'nothing' is empty"):
        SolidProblem(fm, [MaterialRegion("all", nh), MaterialRegion("nothing", nh)])


def test_fibre_law_without_fibres_names_material_and_set():
    fm = _two_set_mesh()
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    ti = make_material("trans-iso-mooney-rivlin", c1=1e3, c2=150.0, c3=300.0, c4=9.0,
                       c5=3e4, lam_max=1.3, kappa=1e7)
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, [MaterialRegion("left", nh), MaterialRegion("right", ti)])
    msg = str(ei.value)
    assert "'trans-iso-mooney-rivlin'" in msg and "'right'" in msg and "fibre" in msg, msg


def test_isotropic_regions_need_no_fibres():
    fm = _two_set_mesh()
    nh = make_material("neo-hookean", mu=1e3, kappa=1e6)
    pr = SolidProblem(fm, [MaterialRegion("left", nh), MaterialRegion("right", nh)])
    assert pr.a0 is None
    assert [len(c) for c in pr.region_cells] == [1, 1]
