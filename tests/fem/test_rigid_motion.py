"""A prescribed rigid motion (the jaw): Rodrigues' rotation against closed forms, the
displacement u = R (X - X0) + X0 + c - X, and on the FE solid: a body moved rigidly through
a large angle by a node set is stress-free and follows the exact rotation (a linearised
rotation, X + (theta e) x (X - X0), would stretch it by sqrt(1 + theta^2))."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lambdamuscle as lm
from lambdamuscle.fem.boundary import BoundaryError
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.rigid_motion import (
    BADIN_CONDYLES,
    BADIN_JAW_AXIS,
    RigidMotion,
    expand_rigid_motions,
    rotation_matrix,
)
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.modelfile.meshbuild import build_mesh
from lambdamuscle.modelfile.model import model_from_dict
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 2, -3)])
@pytest.mark.parametrize("theta", [0.3, 2.0, -1.1])
def test_rotation_is_orthogonal_keeps_axis(axis, theta):
    r = rotation_matrix(axis, theta)
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
    e = np.asarray(axis, float) / np.linalg.norm(axis)
    assert np.allclose(r @ e, e, atol=1e-14)
    # the rotation angle from the trace: 1 + 2 cos(theta)
    assert np.trace(r) == pytest.approx(1.0 + 2.0 * math.cos(theta), abs=1e-14)


def test_rotation_closed_form_about_z():
    th = 0.7
    c, s = math.cos(th), math.sin(th)
    assert np.allclose(rotation_matrix((0, 0, 2.0), th),
                       [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15)


def test_large_angle_exact_not_linearised():
    """A quarter turn about z through X0 maps X0 + (1, 0, 0) to X0 + (0, 1, 0) exactly."""
    x0 = np.array([0.1, -0.2, 0.3])
    m = RigidMotion("all", x0, (0, 0, 1), angle=math.pi / 2)
    X = (x0 + [1.0, 0.0, 0.0])[:, None]
    u = m.displacement(X, 0.0)
    assert np.allclose(X + u, (x0 + [0.0, 1.0, 0.0])[:, None], atol=1e-15)
    # distances to the axis point are kept
    pts = np.random.default_rng(0).normal(size=(3, 20))
    moved = pts + m.displacement(pts, 0.0)
    assert np.allclose(np.linalg.norm(moved - x0[:, None], axis=0),
                       np.linalg.norm(pts - x0[:, None], axis=0), rtol=1e-14)


def test_angle_and_translation_tables_are_piecewise_linear():
    m = RigidMotion("jaw", (0, 0, 0), (0, -1, 0), angle=[[0.0, 0.0], [1.0, 0.2]],
                    translation=[[0.0, 0, 0, 0], [2.0, 0.002, 0, -0.004]])
    assert m.theta(0.5) == pytest.approx(0.1)
    assert m.theta(5.0) == pytest.approx(0.2)       # constant after the last row
    assert m.theta(-1.0) == 0.0
    X = np.array([[0.0], [0.0], [0.0]])             # on the axis: moves by c only
    assert np.allclose(m.displacement(X, 1.0)[:, 0], [0.001, 0.0, -0.002])


def test_positive_angle_opens_the_badin_jaw():
    """x backwards, z up: a chin point in front of and below the condyles moves down."""
    m = RigidMotion("jaw", BADIN_CONDYLES, BADIN_JAW_AXIS, angle=math.radians(10))
    chin = np.array([[0.06], [0.0], [0.06]])
    u = m.displacement(chin, 0.0)[:, 0]
    assert u[2] < -1e-3            # down
    assert abs(u[1]) < 1e-15       # stays midsagittal


def test_badin_condyle_estimate_against_the_mandible_proportions():
    """Bonwill's triangle: condyle to lower incisal point ~10 cm (9-12 accepted); the
    Balkwill angle ~26 deg (15-35 accepted)."""
    incisal = np.array([0.055, 0.0, 0.095])
    condyle = np.array(BADIN_CONDYLES) + [0.0, 0.05, 0.0]
    d = np.linalg.norm(condyle - incisal)
    assert 0.09 <= d <= 0.12
    angle = math.degrees(math.atan2(condyle[2] - incisal[2],
                                    np.linalg.norm((condyle - incisal)[:2])))
    assert 15.0 <= angle <= 35.0


@pytest.mark.parametrize("axis", [(0, 0, 0), (0.0, 0.0, 0.0)])
def test_zero_axis_refused(axis):
    with pytest.raises(BoundaryError, match="zero length"):
        RigidMotion("jaw", (0, 0, 0), axis)


@pytest.mark.parametrize("kw", [{"point": (0, float("nan"), 0)},
                                {"angle": float("nan")},
                                {"angle": [[0.0, 0.0], [1.0, float("inf")]]},
                                {"translation": [[0.0, 0.0, float("nan"), 0.0]]}])
def test_nan_refused(kw):
    args = {"point": (0, 0, 0), "axis": (0, 1, 0)} | kw
    with pytest.raises(BoundaryError, match="finite"):
        RigidMotion("jaw", **args)


def test_decreasing_table_times_refused():
    with pytest.raises(BoundaryError, match="increase"):
        RigidMotion("jaw", (0, 0, 0), (0, 1, 0), angle=[[0.0, 0.0], [0.0, 0.1]])


def test_callable_angle_nan_at_run_time_refused():
    m = RigidMotion("jaw", (0, 0, 0), (0, 1, 0), angle=lambda t: float("nan"))
    with pytest.raises(BoundaryError, match="not finite"):
        m.theta(0.1)


def test_expands_to_three_component_conditions():
    m = RigidMotion("xmin", (0, 0, 0), (0, 0, 1), angle=0.4)
    d = expand_rigid_motions([lm.Dirichlet("xmax", 0), m])
    assert [x.component for x in d] == [0, 0, 1, 2]
    x = np.array([[1.0], [0.0], [0.0]])
    assert d[1].field(x, 0.0)[0] == pytest.approx(math.cos(0.4) - 1.0)


def test_unknown_node_set_refused_on_build():
    fm = create_fe_mesh(box_mesh(1e-3, 1e-3, 1e-3, 1, 1, 1))
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", mu=1e3,
                                                                kappa=1e6))],
                      dirichlet=[RigidMotion("jwa", (0, 0, 0), (0, 0, 1), angle=0.1)])
    with pytest.raises(BoundaryError, match="unknown node set 'jwa'"):
        pr.build()


def test_rigid_rotation_of_a_free_body_is_stress_free():
    """A 2 x 1 x 1 mm box, its x = 0 face turned through 60 deg about z (and shifted), the
    rest free: the whole body follows the rotation exactly and carries no stress."""
    L = 1e-3
    fm = create_fe_mesh(box_mesh(2 * L, L, L, 4, 2, 2))
    x0 = (0.0, 0.5 * L, 0.5 * L)
    theta = math.radians(60.0)
    shift = (0.2 * L, -0.1 * L, 0.3 * L)
    m = RigidMotion("xmin", x0, (0, 0, 1), angle=[[0.0, 0.0], [1.0, theta]],
                    translation=[[0.0, 0, 0, 0], [1.0, *shift]])
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", mu=1e3,
                                                                kappa=1e6))],
                      dirichlet=[m], newton=NewtonOptions(rtol=1e-12, atol=1e-18))
    run_steps(pr, StepControl(t_end=1.0, dt=0.125))
    x = fm.mesh.geometry.x.T
    u = pr.displacement_at(x.T)
    exact = m.displacement(x, 1.0).T
    assert np.max(np.abs(u - exact)) <= 1e-9 * L
    F = pr.average_deformation_gradient()
    assert np.allclose(F, rotation_matrix((0, 0, 1), theta), atol=1e-9)
    assert np.max(np.abs(pr.average_first_piola())) <= 1e-6   # Pa, against mu = 1 kPa
    assert np.max(np.abs(pr.reaction_force("xmin"))) <= 1e-14  # N


# ------------------------------------------------------------------ model files
BOX = """\
title = "rigid"

[mesh]
generator = "box"
parameters = { lx = 0.002, ly = 0.001, lz = 0.001, nx = 2, ny = 1, nz = 1 }

[mesh.node_sets]
wall = { where = "x < 1e-9" }
tip = { where = "x > 0.002 - 1e-9" }

[[materials]]
cell_set = "all"
law = "neo-hookean"
parameters = { mu = 1000.0, kappa = 1.0e6 }

[[boundary]]
type = "rigid-motion"
node_set = "wall"
point = [0.0, 0.0005, 0.0005]
axis = [0.0, 0.0, 1.0]
angle = [[0.0, 0.0], [1.0, 30.0]]
translation = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0001, 0.0, 0.0]]

[analysis]
type = "quasi-static"
t_end = 1.0
dt = 0.25
newton = { rtol = 1e-12, atol = 1e-16 }

[output]
xdmf_every = 0

[[output.probes]]
name = "tip"
type = "displacement"
node_set = "tip"
"""


def test_model_file_rigid_motion_moves_the_body_rigidly(tmp_path):
    """The wall turned 30 deg about z (degrees in the file): the free tip follows."""
    import pandas as pd

    model = model_from_dict(_toml(BOX), tmp_path / "m.toml")
    res = lm.run_model(model, tmp_path / "out", progress=False)
    assert res.status == "finished"
    tab = pd.read_csv(tmp_path / "out" / "results.csv")
    m = RigidMotion("tip", (0.0, 0.0005, 0.0005), (0, 0, 1), angle=math.radians(30.0),
                    translation=(0.0001, 0.0, 0.0))
    tip = np.array([0.002, 0.0005, 0.0005])[:, None]   # the probe: the mean over its nodes
    exact = m.displacement(tip, 1.0)[:, 0]
    assert tab["tip_ux_m"].iloc[-1] == pytest.approx(exact[0], abs=1e-12)
    assert tab["tip_uy_m"].iloc[-1] == pytest.approx(exact[1], abs=1e-12)


def _toml(text: str) -> dict:
    import tomllib
    return tomllib.loads(text)


@pytest.mark.parametrize("old, new, match", [
    ("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 0.0]", "zero length"),
    ('node_set = "wall"', 'node_set = "wal"', "wall"),
    ("angle = [[0.0, 0.0], [1.0, 30.0]]", "angle = [[0.0, 0.0], [1.0, nan]]", "NaN|finite"),
    ("point = [0.0, 0.0005, 0.0005]", 'point = "badin-condyle"', "badin-condyles"),
    ("point = [0.0, 0.0005, 0.0005]", "point = [0.0, nan, 0.0005]", "finite"),
    ("translation = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0001, 0.0, 0.0]]",
     "translation = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0001, 0.0, 0.0]]", "increase"),
])
def test_model_file_rigid_motion_errors(tmp_path, old, new, match):
    assert old in BOX
    with pytest.raises(lm.ModelFileError, match=match) as info:
        model = model_from_dict(_toml(BOX.replace(old, new)), tmp_path / "m.toml")
        build_mesh(model)
    assert "boundary" in str(info.value)


def test_model_file_rigid_motion_conflicts_with_fixed(tmp_path):
    text = BOX.replace("[analysis]", '[[boundary]]\ntype = "fixed"\nnode_set = "wall"\n'
                       'components = "x"\n\n[analysis]')
    model = model_from_dict(_toml(text), tmp_path / "m.toml")
    with pytest.raises(lm.ModelFileError, match="one kinematic condition"):
        build_mesh(model)


def test_model_file_rigid_motion_holds_the_rigid_modes(tmp_path):
    """A quasi-static model held only by a rigid motion passes the free-mode check; with the
    motion on one node only, rotations stay free and it is refused."""
    model = model_from_dict(_toml(BOX), tmp_path / "m.toml")
    assert len(build_mesh(model).node_sets["wall"]) == 4
    one = BOX.replace('wall = { where = "x < 1e-9" }',
                      'wall = { where = "x < 1e-9 and y < 1e-9 and z < 1e-9" }')
    with pytest.raises(lm.ModelFileError, match="rigid-body mode"):
        build_mesh(model_from_dict(_toml(one), tmp_path / "m.toml"))
