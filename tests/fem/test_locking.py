"""Cook's membrane at nu = 0.4999: the mixed elements converge under refinement, the pure
displacement Q1 element locks."""

from __future__ import annotations

import pytest

from lambdamuscle.experiments.cook_membrane import run_cook


@pytest.fixture(scope="module")
def hex_mixed():
    return {n: run_cook(n).tip_uy for n in (4, 8, 16)}


def test_mixed_hexahedra_converge(hex_mixed):
    u4, u8, u16 = hex_mixed[4], hex_mixed[8], hex_mixed[16]
    assert u4 < u8 < u16  # monotone from below, as a compatible element should
    assert abs(u16 - u8) < 0.5 * abs(u8 - u4)  # the differences shrink
    assert 6.6e-3 < u16 < 7.2e-3  # the tip moves ~6.9 mm (converged value of this problem)


def test_displacement_q1_locks(hex_mixed):
    u16 = run_cook(16, formulation="displacement").tip_uy
    assert u16 < 0.45 * hex_mixed[16], (u16, hex_mixed[16])


def test_quadratic_tetrahedra_agree(hex_mixed):
    u = run_cook(8, cell_type="tetra10").tip_uy
    assert u == pytest.approx(hex_mixed[16], rel=0.02)


def test_mini_tetrahedra_do_not_lock(hex_mixed):
    u8 = run_cook(8, cell_type="tetra").tip_uy
    u16 = run_cook(16, cell_type="tetra").tip_uy
    assert u8 < u16 and u16 > 0.85 * hex_mixed[16]
