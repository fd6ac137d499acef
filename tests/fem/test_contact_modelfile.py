"""The model file's ``[[contact]]``: two blocks in one mesh file pressed together through
``lambdamuscle run`` (the contact force carries the push; the XDMF holds contact_gap_m and
contact_pressure_Pa, read back with meshio), and its errors: an unknown surface set (with
the closest name), a set without boundary faces, surfaces that do not face each other, a
non-positive penalty, both or neither of penalty and modulus, a duplicate name; the
augmented Lagrangian's multipliers through a checkpoint and ``--resume``."""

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


AL_MODEL = (MODEL.replace('method = "penalty"\nmodulus = ' + f"{E}\nfactor = 100.0\n",
                          'method = "augmented-lagrangian"\nmodulus = ' + f"{E}\n"
                          'factor = 10.0\npenetration_tol = 1e-12\nmax_augmentations = 30\n')
            .replace(f"value = [[0.0, 0.0], [1.0, {-PUSH}]]",
                     f"value = [[0.0, 0.0], [0.5, {-PUSH}], [1.0, {-2 * PUSH}]]")
            .replace("dt = 0.5", "dt = 0.25")
            .replace("xdmf_every = 1", "xdmf_every = 1\ncheckpoint_every = 1\n"
                     "keep_checkpoints = 10"))


def test_augmented_lagrangian_multipliers_checkpointed_and_resumed(blocks):
    """The multipliers are in the checkpoints: a run stopped at t = 0.5 (in contact) and
    resumed to t = 1 ends where the run straight to t = 1 ends, multipliers included;
    without them the resumed run would start its first step from lambda_N = 0."""
    from lambdamuscle.io.checkpoint import read_checkpoint

    assert 'method = "augmented-lagrangian"' in AL_MODEL and "[0.5, " in AL_MODEL
    p = blocks.write(AL_MODEL)
    rc, _, err = blocks.run(p, "--no-progress", "--out", blocks.tmp / "full")
    assert rc == 0, err
    rc, _, err = blocks.run(p, "--no-progress", "--out", blocks.tmp / "part",
                            "--set", "analysis.t_end=0.5")
    assert rc == 0, err
    half = read_checkpoint(blocks.tmp / "part" / "checkpoints")
    assert half.time == 0.5
    lam_half = np.concatenate(half.state[1][0][0])  # the contact holder: pair 0, passes
    assert lam_half.max() > 0  # in contact at t = 0.5, multipliers updated
    full_half = read_checkpoint(blocks.tmp / "full" / "checkpoints", step=half.step)
    np.testing.assert_array_equal(np.concatenate(full_half.state[1][0][0]), lam_half)
    rc, _, err = blocks.run(p, "--no-progress", "--resume", blocks.tmp / "part")
    assert rc == 0, err
    a = read_checkpoint(blocks.tmp / "full" / "checkpoints")
    b = read_checkpoint(blocks.tmp / "part" / "checkpoints")
    assert a.step == b.step and a.time == b.time == 1.0
    np.testing.assert_allclose(b.state[0], a.state[0], rtol=0,
                               atol=1e-12 * np.abs(a.state[0]).max())
    np.testing.assert_allclose(np.concatenate(b.state[1][0][0]),
                               np.concatenate(a.state[1][0][0]), rtol=1e-10)
