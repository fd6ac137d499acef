"""Fibre fields in the FE problem: per-cell vs per-quadrature-point sampling, fibres across
the load (compressed fibres bear nothing), per-point placement, and bad fibre vectors."""

from __future__ import annotations

import numpy as np
import pytest

from lambdamuscle import analytic
from lambdamuscle._dolfinx import dolfinx, ufl
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, ModelError, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L = 1e-3
TI = dict(c1=1e3, c2=150.0, c3=300.0, c4=9.0, c5=3e4, lam_max=1.3, kappa=1e7)
TIGHT = NewtonOptions(rtol=1e-12, atol=1e-20)
STRETCH = 1.25


def _constant(direction):
    d = np.asarray(direction, dtype=float)

    def f(x):
        x = np.asarray(x)
        assert x.ndim == 2 and x.shape[1] == 3, x.shape  # (n, 3) points
        return np.tile(d, (len(x), 1))

    return f


def _uniaxial(fibres, sampling="cell", n=1, stretch=STRETCH, lx=L, md=None):
    """Stretch along x with symmetry planes x = 0, y = 0, z = 0 (lateral faces free)."""
    md = box_mesh(lx, L, L, n, n, n) if md is None else md
    fm = create_fe_mesh(md)
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
           Dirichlet("xmax", 0, lambda t: t * (stretch - 1.0) * lx)]
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("trans-iso-mooney-rivlin", **TI))],
                      fibres=fibres, fibre_sampling=sampling, dirichlet=bcs, newton=TIGHT)
    run_steps(pr, StepControl(t_end=1.0, dt=0.25))
    return pr


def test_quadrature_fibres_match_cell_fibres_for_constant_field():
    by_cell = _uniaxial((1.0, 0.0, 0.0), "cell")
    by_point = _uniaxial(_constant((1.0, 0.0, 0.0)), "quadrature")
    ref = analytic.uniaxial("trans-iso-mooney-rivlin", TI, STRETCH)
    for pr in (by_cell, by_point):
        P = pr.average_first_piola()
        assert P[0, 0] == pytest.approx(ref.P11, rel=1e-6)
        assert pr.average_cauchy()[0, 0] == pytest.approx(ref.sigma11, rel=1e-6)
        assert pr.average_deformation_gradient()[1, 1] == pytest.approx(ref.lateral, rel=1e-6)
    np.testing.assert_allclose(by_point.average_first_piola(), by_cell.average_first_piola(),
                               rtol=1e-9, atol=1e-9 * abs(ref.P11))


def test_fibres_along_y_stretched_along_x_give_matrix_only():
    """Fibres across the pull are shortened by the lateral contraction (lam~ < 1): the
    piecewise fibre law gives no stress there, so the response is the matrix alone, which is
    the same law with c3 = c5 = 0, and isotropic (equal lateral contractions)."""
    pr = _uniaxial((0.0, 1.0, 0.0))
    matrix = dict(TI, c3=0.0, c5=0.0)
    ref = analytic.uniaxial("trans-iso-mooney-rivlin", matrix, STRETCH)
    full = analytic.uniaxial("trans-iso-mooney-rivlin", TI, STRETCH)
    assert full.P11 > 1.5 * ref.P11  # the fibres along x would matter a lot
    F = pr.average_deformation_gradient()
    assert F[1, 1] < 1.0 and F[1, 1] * np.linalg.det(F) ** (-1.0 / 3.0) < 1.0  # lam~ < 1
    assert F[1, 1] == pytest.approx(F[2, 2], rel=1e-9)
    assert F[1, 1] == pytest.approx(ref.lateral, rel=1e-6)
    assert pr.average_first_piola()[0, 0] == pytest.approx(ref.P11, rel=1e-6)
    assert pr.average_cauchy()[0, 0] == pytest.approx(ref.sigma11, rel=1e-6)
    # and the closed form with a0 = e_y at the FE state is the same stress
    sigma_y = analytic.cauchy_stress("trans-iso-mooney-rivlin", TI, F, a0=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(pr.average_cauchy(), sigma_y, atol=1e-6 * abs(ref.sigma11))
    # the fibre stress output is zero (DG0 field of the sampler)
    from lambdamuscle.io.fields import FieldSampler
    fs = FieldSampler(pr)
    fs.update()
    stretch = fs.cell_values("fibre_stretch")
    assert np.all(stretch < 1.0)
    fibre_stress = fs.cell_values("fibre_stress")
    # a . sigma a of the matrix-only state: the lateral Cauchy stress, ~0 (traction-free)
    assert np.abs(fibre_stress).max() <= 1e-6 * abs(ref.sigma11)


def test_fibres_along_y_in_simple_compression_are_stretched():
    """Compressing along x lengthens fibres along y (lam~ > 1): now they do carry stress,
    and the closed form with a0 = e_y at the FE's F gives the FE's stress."""
    pr = _uniaxial((0.0, 1.0, 0.0), stretch=0.8)
    F = pr.average_deformation_gradient()
    assert F[1, 1] * np.linalg.det(F) ** (-1.0 / 3.0) > 1.0
    assert F[1, 1] != pytest.approx(F[2, 2], rel=1e-4)  # anisotropic lateral response
    sigma = pr.average_cauchy()
    ref = analytic.cauchy_stress("trans-iso-mooney-rivlin", TI, F, a0=(0.0, 1.0, 0.0))
    scale = abs(sigma[0, 0])
    np.testing.assert_allclose(sigma, ref, atol=1e-6 * scale)
    assert abs(sigma[1, 1]) <= 1e-6 * scale and abs(sigma[2, 2]) <= 1e-6 * scale


def _split_field(lx):
    """e_x for x < lx/2, e_y beyond (constant on each cell of an even nx)."""
    def f(x):
        x = np.asarray(x)
        out = np.zeros((len(x), 3))
        left = x[:, 0] < 0.5 * lx
        out[left, 0] = 1.0
        out[~left, 1] = 1.0
        return out
    return f


def test_quadrature_fibres_of_a_varying_field_match_cell_fibres():
    """A field that differs from cell to cell (constant within each cell): sampling at the
    quadrature points must give the per-cell answer (the values land on their own cells)."""
    lx = 4e-3
    md = box_mesh(lx, L, L, 4, 1, 1)
    by_cell = _uniaxial(_split_field(lx), "cell", lx=lx, md=md)
    by_point = _uniaxial(_split_field(lx), "quadrature", lx=lx, md=box_mesh(lx, L, L, 4, 1, 1))
    np.testing.assert_allclose(by_point.reaction_force("xmin"), by_cell.reaction_force("xmin"),
                               rtol=1e-9, atol=1e-12 * abs(by_cell.reaction_force("xmin")[0]))
    np.testing.assert_allclose(by_point.w.x.array, by_cell.w.x.array, rtol=1e-8,
                               atol=1e-10 * np.abs(by_cell.w.x.array).max())


def test_quadrature_fibre_values_sit_at_their_points():
    """Each cell's quadrature values of a0 equal the field at that cell's quadrature points."""
    md = box_mesh(3e-3, 2e-3, L, 3, 2, 1)
    fm = create_fe_mesh(md)

    def field(x):
        x = np.asarray(x)
        v = np.column_stack([1.0 + 0.0 * x[:, 0], 1e3 * x[:, 1], 1e3 * x[:, 0] * x[:, 2] * 1e3])
        return v / np.linalg.norm(v, axis=1)[:, None]

    pr = SolidProblem(fm, [MaterialRegion("all", make_material("trans-iso-mooney-rivlin", **TI))],
                      fibres=field, fibre_sampling="quadrature")
    Q = pr.a0.function_space
    pts = Q.element.interpolation_points
    ncell = fm.num_local_cells
    cells = np.arange(ncell, dtype=np.int32)
    xq = dolfinx.fem.Expression(ufl.SpatialCoordinate(fm.mesh), pts).eval(fm.mesh, cells)
    xq = xq.reshape(ncell, -1, 3)
    bs = Q.dofmap.bs
    vals = pr.a0.x.array
    for c in cells:
        dofs = Q.dofmap.cell_dofs(c)
        got = np.concatenate([vals[bs * d: bs * d + bs] for d in dofs]).reshape(-1, 3)
        np.testing.assert_allclose(got, field(xq[c]), atol=1e-12)


def test_quadrature_sampling_needs_a_function():
    md = box_mesh(L, L, L, 1, 1, 1)
    md.cell_fibres = np.tile([1.0, 0.0, 0.0], (1, 1))
    fm = create_fe_mesh(md)
    mat = make_material("trans-iso-mooney-rivlin", **TI)
    with pytest.raises(ModelError, match="quadrature"):
        SolidProblem(fm, [MaterialRegion("all", mat)], fibre_sampling="quadrature")


def test_unknown_fibre_sampling():
    fm = create_fe_mesh(box_mesh(L, L, L, 1, 1, 1))
    mat = make_material("trans-iso-mooney-rivlin", **TI)
    with pytest.raises(ModelError, match="'cell', 'quadrature'"):
        SolidProblem(fm, [MaterialRegion("all", mat)], fibres=(1.0, 0.0, 0.0),
                     fibre_sampling="vertex")


# ---------------------------------------------------------------- bad fibre vectors


def _ti_region():
    return [MaterialRegion("all", make_material("trans-iso-mooney-rivlin", **TI))]


def test_zero_constant_fibre_raises():
    fm = create_fe_mesh(box_mesh(L, L, L, 1, 1, 1))
    with pytest.raises(ModelError, match=r"zero or non-finite length .*index 0"):
        SolidProblem(fm, _ti_region(), fibres=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("sampling", ["cell", "quadrature"])
def test_zero_fibre_from_function_names_the_index(sampling):
    fm = create_fe_mesh(box_mesh(2e-3, L, L, 2, 1, 1))

    def field(x):
        x = np.asarray(x)
        out = np.tile([1.0, 0.0, 0.0], (len(x), 1))
        out[x[:, 0] > 1e-3] = 0.0  # the right cell
        return out

    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, _ti_region(), fibres=field, fibre_sampling=sampling)
    msg = str(ei.value)
    assert "index" in msg and "zero or non-finite length" in msg, msg
    # the named index really is a zero vector of the sampled field
    assert "[0.0, 0.0, 0.0]" in msg, msg


def test_nan_fibre_raises():
    fm = create_fe_mesh(box_mesh(L, L, L, 1, 1, 1))
    with pytest.raises(ModelError, match="non-finite"):
        SolidProblem(fm, _ti_region(), fibres=(np.nan, 1.0, 0.0))


def test_zero_mesh_cell_fibre_names_the_mesh_cell_index():
    """A zero vector in MeshData.cell_fibres at cell k: the message names k, the index the
    user gave it at (not DOLFINx's reordered local cell index)."""
    md = box_mesh(4e-3, 2e-3, 2e-3, 4, 2, 2)
    k = 1  # DOLFINx puts original cell 1 elsewhere in its local order
    fib = np.tile([1.0, 0.0, 0.0], (md.num_cells, 1))
    fib[k] = 0.0
    md.cell_fibres = fib
    fm = create_fe_mesh(md)
    local = int(np.flatnonzero(fm.original_cell_index == k)[0])
    assert local != k  # the check below can tell the two numberings apart
    with pytest.raises(ModelError) as ei:
        SolidProblem(fm, _ti_region())
    msg = str(ei.value)
    assert f"index {k}" in msg, msg


def _cell_a0(pr: SolidProblem) -> np.ndarray:
    V0 = pr.a0.function_space
    return pr.a0.x.array.reshape(-1, 3)[V0.dofmap.list[:, 0]]


def test_per_cell_fibre_array_follows_mesh_cell_order():
    """fibres = an (n_cells, 3) array in MeshData cell order: cell k of the mesh gets row k,
    as with MeshData.cell_fibres (DOLFINx reorders cells locally)."""
    md = box_mesh(4e-3, 2e-3, 2e-3, 4, 2, 2)
    arr = np.tile([1.0, 0.0, 0.0], (md.num_cells, 1))
    arr[md.cell_centroids()[:, 0] > 2e-3] = [0.0, 1.0, 0.0]
    fm = create_fe_mesh(md)
    assert np.any(fm.original_cell_index != np.arange(md.num_cells))
    via_mesh = create_fe_mesh(md)
    via_mesh.cell_fibres = arr[via_mesh.original_cell_index]
    expected = _cell_a0(SolidProblem(via_mesh, _ti_region()))
    np.testing.assert_allclose(expected, arr[via_mesh.original_cell_index])
    got = _cell_a0(SolidProblem(fm, _ti_region(), fibres=arr))
    np.testing.assert_allclose(got, arr[fm.original_cell_index],
                               err_msg="per-cell fibres= rows land on the wrong cells")


def test_fibre_array_of_wrong_length_is_a_model_error():
    fm = create_fe_mesh(box_mesh(4e-3, L, L, 4, 1, 1))
    with pytest.raises(ModelError, match="fibre"):
        SolidProblem(fm, _ti_region(), fibres=np.tile([1.0, 0.0, 0.0], (3, 1)))
