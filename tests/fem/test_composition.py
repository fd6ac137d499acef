"""The composed problem: parts passed in, numbers as constants, the public accessors."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import lambdamuscle as lm
from lambdamuscle.fem.parameters import Parameters, numeric_fields, symbolic_copy

L = 1e-3


def _cube(muscles=(), dynamics=None, material=None, n=1, stretch=1.1):
    mesh = lm.create_fe_mesh(lm.box_mesh(L, L, L, n, n, n))
    bcs = [lm.Dirichlet("xmin", 0), lm.Dirichlet("ymin", 1), lm.Dirichlet("zmin", 2),
           lm.Dirichlet("xmax", 0, lambda t: (stretch - 1.0) * L * t)]
    return lm.SolidProblem(mesh, [lm.MaterialRegion("all", material or lm.NeoHookean(
        mu=1e3, kappa=1e6))], fibres=(1, 0, 0), dirichlet=bcs, muscles=muscles,
        dynamics=dynamics)


@dataclass
class SelfReadingNeoHookean(lm.NeoHookean):
    """A neo-Hookean law written with ``self.mu`` (not the constants ``c``)."""

    def deviatoric_energy(self, kin, c):
        return 0.5 * self.mu * (kin.I1bar - 3.0)


def test_a_law_reading_self_reads_its_constant():
    """Forms are built on a symbolic copy: a law written with self.mu follows
    set_material_parameter like one written with c["mu"] (no number compiled in)."""
    pr = _cube(material=SelfReadingNeoHookean(mu=1e3, kappa=1e6))
    ref = _cube()
    forces = []
    for p in (pr, ref):
        p.set_time(1.0)
        assert p.solve().converged
        f1 = p.reaction_force("xmax")[0]
        p.set_material_parameter(0, "mu", 3e3)
        assert p.solve().converged
        forces.append((f1, p.reaction_force("xmax")[0]))
    np.testing.assert_allclose(forces[0], forces[1], rtol=1e-10)
    assert forces[0][1] > 2.5 * forces[0][0]  # the stiffer tissue carries more


def test_parameters_are_read_only_constants():
    law = lm.DFM(sigma_max=1e4, k=3.0)
    assert set(numeric_fields(law)) >= {"sigma_max", "k", "reflex_damping", "delay", "tau"}
    pr = _cube()
    p = Parameters(pr.mesh, numeric_fields(law))
    sym = symbolic_copy(law, p)
    assert sym.sigma_max is p.sigma_max and law.sigma_max == 1e4
    with pytest.raises(AttributeError, match="read-only"):
        p.sigma_max = 2.0
    with pytest.raises(AttributeError, match="no numeric parameter 'smax'"):
        _ = p.smax
    p.set("k", 5.0)
    assert float(p.k.value) == 5.0


def test_muscles_are_realised_by_the_problem():
    law = lm.DFM(sigma_max=1e4, k=3.0, lambda_star=0.9, delay=0.01)
    static = _cube(muscles=[lm.Muscle("m", "all", law)])
    assert [m.name for m in static.muscles] == ["m"] and not static.muscle("m").dynamic
    dyn = _cube(muscles=[lm.Muscle("m", "all", law)], dynamics=lm.Dynamics(1000.0))
    assert dyn.muscle("m").dynamic and dyn.dynamics.problem is dyn
    with pytest.raises(KeyError, match="no muscle 'x'"):
        dyn.muscle("x")
    with pytest.raises(TypeError, match="created by its problem"):
        lm.FEMuscle(static, lm.Muscle("m", "all", law))
    with pytest.raises(lm.MuscleError, match="does not implement"):
        _cube(muscles=[lm.Muscle("m", "all", object())])


def test_problem_u_and_points():
    pr = _cube(n=2)
    pr.set_time(1.0)
    assert pr.solve().converged
    u = pr.u
    assert u.name == "displacement" and u.function_space.num_sub_spaces == 3
    pts = np.array([[L, 0.5 * L, 0.5 * L], [0.5 * L, 0.25 * L, 0.75 * L], [2 * L, 0, 0]])
    vals = pr.displacement_at(pts)
    np.testing.assert_allclose(vals[0, 0], 0.1 * L, rtol=1e-12)
    np.testing.assert_allclose(vals[1, 0], 0.05 * L, rtol=1e-10)
    assert np.isnan(vals[2]).all()  # outside the mesh


def test_points_on_two_ranks(tmp_path):
    from mpi_script import run_on_ranks  # tests/

    one = run_on_ranks(Path(__file__), 1, tmp_path / "one.json")
    two = run_on_ranks(Path(__file__), 2, tmp_path / "two.json")
    np.testing.assert_allclose(two["u"], one["u"], rtol=1e-10)
    assert two["ranks"] == 2


if __name__ == "__main__":
    import json
    import sys

    from mpi4py import MPI

    pr = _cube(n=3, stretch=1.2)
    pr.set_time(1.0)
    assert pr.solve().converged
    pts = [[L, 0.5 * L, 0.5 * L], [0.3 * L, 0.2 * L, 0.9 * L], [0.9 * L, 0.95 * L, 0.1 * L]]
    u = pr.displacement_at(pts)
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps({"u": u.tolist(),
                                                 "ranks": MPI.COMM_WORLD.size}))
