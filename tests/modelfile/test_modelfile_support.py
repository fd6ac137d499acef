"""The model file's ``support`` boundary: a one-sided penalty support from TOML, its checks,
and that it acts like the API's UnilateralSupport (a block pushed onto it stops, pulled away
it moves freely)."""

from __future__ import annotations

import csv

import pytest
from modelfile_helpers import BASE, edit

# a quasi-static block (no muscle) clamped at x = 0; its x = 4 mm face rests on a support
# normal to x (the facet normal) and carries a traction TX: > 0 pushes it into the support,
# < 0 pulls it away
BLOCK = edit(edit(edit(BASE, '''[[muscles]]
name = "m"
cell_set = "right_half"
law = "dfm"
parameters = { sigma_max = 1.0e4, k = 3.0, delay = 0.01 }
command = [[0.0, 1.0], [1.0, 0.95]]
fibres = { constant = [1.0, 0.0, 0.0] }
''', ""), '''[[boundary]]
type = "fixed"
node_set = "wall"
''', '''[[boundary]]
type = "fixed"
node_set = "wall"

[[boundary]]
type = "traction"
node_set = "tip"
traction = [TX, 0.0, 0.0]

[[boundary]]
type = "support"
node_set = "tip"
normal = "facet"
penalty = 1.0e9
'''), '''[analysis]
type = "dynamic"
t_end = 0.02
dt = 0.005''', '''[analysis]
type = "quasi-static"
t_end = 1.0
dt = 0.5''')


def _last_tip_ux(runner, text):
    p = runner.write(text)
    rc, _, err = runner.run(p, "--no-progress", "--out", runner.tmp / "out", "--overwrite")
    assert rc == 0, err
    with open(runner.tmp / "out" / "results.csv") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["tip_ux_m"])


def test_support_stops_a_pushed_block(runner):
    # 100 Pa pushes into the support: penetration = 100 Pa / 1e9 Pa/m (the block, E A / L =
    # 0.75 N/m against k A = 1000 N/m, carries 0.1 % of it)
    ux = _last_tip_ux(runner, BLOCK.replace("TX", "100.0"))
    assert ux == pytest.approx(100.0 / 1e9, rel=0.01)


def test_support_lets_a_pulled_block_go(runner):
    # pulled away: the block shortens as if the support were not there (-T L / E ~ -0.13 mm)
    ux = _last_tip_ux(runner, BLOCK.replace("TX", "-100.0"))
    free = _last_tip_ux(runner, BLOCK.replace("TX", "-100.0").replace("penalty = 1.0e9",
                                                                     "penalty = 1.0e-6"))
    assert ux < -1e-5
    assert ux == pytest.approx(free, rel=1e-9)


@pytest.mark.parametrize("old, new, fragment", [
    ("penalty = 1.0e9", "penalty = 1.0e9\nmodulus = 1.0e4", "give one of penalty"),
    ("penalty = 1.0e9", "", "give one of penalty"),
    ("penalty = 1.0e9", "penalty = -1.0", "boundary[2].penalty"),
    ('normal = "facet"', 'normal = "facet"\norigin = [0.0, 0.0, 0.0]', "fixed normal"),
    ('normal = "facet"', 'normal = "sideways"', "boundary[2].normal"),
    ("penalty = 1.0e9", "penalty = 1.0e9\nfacing = { direction = [1.0, 0.0] }", "facing"),
])
def test_support_errors(runner, old, new, fragment):
    runner.fails(edit(BLOCK.replace("TX", "1.0"), old, new), fragment)


# the wall follows a rigid translation of D in x instead of being held
MOVING = edit(BLOCK, '''[[boundary]]
type = "fixed"
node_set = "wall"
''', '''[[boundary]]
type = "rigid-motion"
node_set = "wall"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
translation = [[0.0, 0.0, 0.0, 0.0], [1.0, 2.0e-4, 0.0, 0.0]]
''')


def test_support_carried_by_the_rigid_motion(runner):
    # the support moves with the wall (moves_with): the block translates with both and the
    # tip stops 100 Pa / 1e9 Pa/m into the moved support
    carried = MOVING.replace("TX", "100.0").replace("penalty = 1.0e9",
                                                   'penalty = 1.0e9\nmoves_with = "wall"')
    assert _last_tip_ux(runner, carried) == pytest.approx(2.0e-4 + 100.0 / 1e9, rel=1e-4)
    # a fixed support holds the tip at its rest place while the wall moves 0.2 mm
    held = _last_tip_ux(runner, MOVING.replace("TX", "100.0"))
    assert abs(held) < 1e-6


@pytest.mark.parametrize("moves_with, fragment", [
    ('"tip"', "no rigid-motion boundary has node_set 'tip'"),
    ('"wal"', "did you mean 'wall'"),
    ('""', "moves_with"),
])
def test_support_moves_with_errors(runner, moves_with, fragment):
    text = MOVING.replace("TX", "1.0").replace("penalty = 1.0e9",
                                               f"penalty = 1.0e9\nmoves_with = {moves_with}")
    runner.fails(text, fragment)
