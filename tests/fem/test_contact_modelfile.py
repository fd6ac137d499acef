"""The model file's ``[[contact]]``: two blocks in one mesh file pressed together through
``lambdamuscle run`` (the contact force carries the push; the XDMF holds contact_gap_m and
contact_pressure_Pa, read back with meshio), and its errors: an unknown surface set (with
the closest name), a set without boundary faces, surfaces that do not face each other, a
non-positive penalty, both or neither of penalty and modulus, a duplicate name."""

from __future__ import annotations

import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "modelfile"))

from contact_meshes import E, L, two_blocks  # noqa: E402
from modelfile_helpers import Runner  # noqa: E402

GAP = 0.05 * L
PUSH = GAP + 0.02 * L

MODEL = f"""\
title = "two blocks"

[mesh]
file = "blocks.vtu"

[mesh.cell_sets]
all = {{ all = true }}

[mesh.node_sets]
bottom = {{ where = "z < 1e-9" }}
top = {{ where = "z > {2 * L + GAP} - 1e-9" }}
x0 = {{ where = "x < 1e-9" }}
y0 = {{ where = "y < 1e-9" }}
lower_top = {{ where = "abs(z - {L}) < 1e-9" }}
upper_bottom = {{ where = "abs(z - {L + GAP}) < 1e-9" }}

[[materials]]
cell_set = "all"
law = "neo-hookean"
parameters = {{ mu = 5000.0, kappa = 1.0e6 }}

[[boundary]]
type = "fixed"
node_set = "bottom"
components = "z"

[[boundary]]
type = "fixed"
node_set = "x0"
components = "x"

[[boundary]]
type = "fixed"
node_set = "y0"
components = "y"

[[boundary]]
type = "displacement"
node_set = "top"
component = "z"
value = [[0.0, 0.0], [1.0, {-PUSH}]]

[[contact]]
name = "blocks"
surface_a = "lower_top"
surface_b = "upper_bottom"
method = "penalty"
modulus = {E}
factor = 100.0

[analysis]
type = "quasi-static"
t_end = 1.0
dt = 0.5

[output]
xdmf_every = 1

[[output.probes]]
name = "top"
type = "reaction"
node_set = "top"
"""


@pytest.fixture
def blocks(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    md = two_blocks(2, 2, GAP)
    meshio.write(tmp_path / "blocks.vtu", meshio.Mesh(md.points, [("hexahedron", md.cells)]))
    return Runner(tmp_path, capsys)


def test_contact_from_a_model_file(blocks):
    p = blocks.write(MODEL)
    rc, _, err = blocks.run(p, "--no-progress", "--out", blocks.tmp / "out")
    assert rc == 0, err
    import csv
    with open(blocks.tmp / "out" / "results.csv") as f:
        rows = list(csv.DictReader(f))
    reaction = -float(rows[-1]["top_Rz_N"])
    # 1 % strain of the column once the gap is closed: sigma ~ E 0.02 L / 2L
    assert reaction == pytest.approx(E * 0.01 * L * L, rel=0.05)
    with meshio.xdmf.TimeSeriesReader(blocks.tmp / "out" / "displacement.xdmf") as r:
        points, _ = r.read_points_cells()
        data = None
        for k in range(r.num_steps):
            _, data, _ = r.read_data(k)
    gap, pres = data["contact_gap_m"], data["contact_pressure_Pa"]
    iface = np.abs(points[:, 2] - L) < 1e-9
    assert np.all(pres[iface] > 0) and np.all(gap[iface] < 0)
    # uniform (matching meshes), and together the force on the interface
    assert np.ptp(pres[iface]) <= 1e-6 * pres[iface].mean()
    assert pres[iface].mean() * L * L == pytest.approx(reaction, rel=1e-6)
    assert np.all(pres[~(iface | (np.abs(points[:, 2] - L - GAP) < 1e-9))] == 0)


@pytest.mark.parametrize("old, new, fragment", [
    ('surface_b = "upper_bottom"', 'surface_b = "upper_botom"',
     "contact[0].surface_b = \"upper_botom\": unknown surface set"),
    ('surface_b = "upper_bottom"', 'surface_b = "upper_botom"', "did you mean 'upper_bottom'"),
    ('surface_b = "upper_bottom"', 'surface_b = "x0"', "contact[0]"),
    ('surface_b = "upper_bottom"', 'surface_b = "top"', "do not face each other"),
    ("modulus = ", "penalty = -1.0\nmodulus_unused = ", "contact[0]"),
    (f"modulus = {E}", "penalty = -1.0", "contact[0].penalty"),
    (f"modulus = {E}", "penalty = 0.0", "contact[0].penalty"),
    (f"modulus = {E}", f"modulus = {E}\npenalty = 1e9", "give one of penalty"),
    (f"modulus = {E}", "", "give one of penalty"),
    ('method = "penalty"', 'method = "mortar"', "contact[0].method"),
])
def test_contact_errors(blocks, old, new, fragment):
    blocks.fails(MODEL.replace(old, new), fragment)


def test_duplicate_contact_names(blocks):
    entry = MODEL[MODEL.index("[[contact]]"):MODEL.index("[analysis]")]
    text = MODEL.replace("[analysis]", entry + "[analysis]")
    blocks.fails(text, "two contacts are named 'blocks'")
