"""Bad input: every case exits 1 with one line on stderr naming the file, the field (its TOML
path), the value and what is allowed; no traceback unless --debug. Warnings do not stop."""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from modelfile_helpers import BASE, edit

from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.writers import write_mesh


def test_base_model_is_valid(runner):
    p = runner.write(BASE)
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err
    assert "valid (4 hexahedron cells" in err


# (old, new, fragments of the one error line)
CASES = {
    "unknown key": ("law = \"neo-hookean\"\nparameters = { mu = 1000.0",
                    "lw = \"neo-hookean\"\nparameters = { mu = 1000.0",
                    ["materials[0].lw", "unknown key 'lw'", "did you mean 'law'?",
                     "allowed keys here: cell_set, law"]),
    "unknown section key": ("[analysis]\ntype", "[analysis]\ntend = 1.0\ntype",
                            ["analysis.tend", "did you mean 't_end'?"]),
    "misspelt material law": ("law = \"neo-hookean\"", "law = \"neo-hokean\"",
                              ["materials[0].law = \"neo-hokean\"", "did you mean "
                               "'neo-hookean'?", "allowed: neo-hookean, mooney-rivlin"]),
    "misspelt muscle law": ("law = \"dfm\"", "law = \"dmf\"",
                            ["muscles[0].law = \"dmf\"", "did you mean 'dfm'?",
                             "allowed: dfm, hill"]),
    "unknown parameter": ("{ mu = 1000.0, kappa = 1.0e6 }\n\n[[muscles]]",
                          "{ mu = 1000.0, kapa = 1.0e6 }\n\n[[muscles]]",
                          ["materials[1].parameters.kapa", "did you mean 'kappa'?",
                           "allowed: mu, kappa, volumetric"]),
    "wrong type": ("{ mu = 1000.0, kappa = 1.0e6 }\n\n[[muscles]]",
                   "{ mu = \"soft\", kappa = 1.0e6 }\n\n[[muscles]]",
                   ["materials[1].parameters.mu = \"soft\"", "must be a number (a stress or "
                    "modulus in Pa)"]),
    "misspelt tangent differentiation": ("[analysis]\ntype", "[analysis]\nvariations = "
                                         "\"invariants\"\ntype",
                                         ["analysis.variations = \"invariants\"",
                                          "did you mean 'invariant'?",
                                          "allowed: invariant, automatic"]),
    "misspelt predictor": ("[analysis]\ntype", "[analysis]\npredictor = \"velocities\"\ntype",
                           ["analysis.predictor = \"velocities\"", "did you mean 'velocity'?",
                            "allowed: velocity, acceleration, none"]),
    "misspelt linear system": ("dt = 0.005\n", "dt = 0.005\n[analysis.newton]\n"
                               "linear_system = \"condenced\"\n",
                               ["analysis.newton.linear_system = \"condenced\"",
                                "did you mean 'condensed'?", "allowed: condensed, free, full"]),
    "wrong type of a count": ("nx = 4", "nx = 4.5",
                              ["mesh.parameters.nx = 4.5", "whole number from 1"]),
    "wrong unit": ("{ mu = 1000.0, kappa = 1.0e6 }\n\n[[muscles]]",
                   "{ mu = \"30 mm\", kappa = 1.0e6 }\n\n[[muscles]]",
                   ["materials[1].parameters.mu = \"30 mm\"", "wrong unit 'mm'",
                    "('mm' is a length)", "allowed units: Pa, kPa, MPa"]),
    "wrong unit of a time": ("t_end = 0.02", "t_end = \"20 kPa\"",
                             ["analysis.t_end = \"20 kPa\"", "a time in s",
                              "allowed units: s, ms"]),
    "negative modulus": ("{ mu = 1000.0, kappa", "{ mu = -1000.0, kappa",
                         ["materials[0].parameters.mu = -1000.0", "must be > 0"]),
    "zero bulk modulus": ("mu = 1000.0, kappa = 1.0e6 }\n\n[[materials]]",
                          "mu = 1000.0, kappa = 0.0 }\n\n[[materials]]",
                          ["materials[0].parameters.kappa = 0.0", "must be > 0"]),
    "zero muscle stress": ("sigma_max = 1.0e4", "sigma_max = 0",
                           ["muscles[0].parameters.sigma_max = 0", "must be > 0"]),
    "missing parameter": ("{ mu = 1000.0, kappa = 1.0e6 }\n\n[[muscles]]",
                          "{ mu = 1000.0 }\n\n[[muscles]]",
                          ["materials[1].parameters.kappa", "is required by material law "
                           "'neo-hookean'"]),
    "zero fibre vector": ("constant = [1.0, 0.0, 0.0]", "constant = [0.0, 0.0, 0.0]",
                          ["muscles[0].fibres.constant = [0.0, 0.0, 0.0]", "zero length"]),
    "muscle on unknown cell set": ("cell_set = \"right_half\"\nlaw = \"dfm\"",
                                   "cell_set = \"right_hlf\"\nlaw = \"dfm\"",
                                   ["muscles[0].cell_set = \"right_hlf\"",
                                    "did you mean 'right_half'?",
                                    "allowed: all, left_half, right_half"]),
    "set outside the mesh": ("wall = { where = \"x < 1e-9\" }", "wall = { ids = [1, 2, 999] }",
                             ["mesh.node_sets.wall.ids", "not in the mesh: [999]",
                              "ids run from 1 to 20"]),
    "set selecting nothing": ("wall = { where = \"x < 1e-9\" }",
                              "wall = { where = \"x < -1\" }",
                              ["mesh.node_sets.wall", "selects no nodes", "x in [0, 0.004]"]),
    "bad predicate": ("wall = { where = \"x < 1e-9\" }", "wall = { where = \"x << 1e-9\" }",
                      ["mesh.node_sets.wall.where = \"x << 1e-9\"", "column 4"]),
    "unknown node set": ("node_set = \"wall\"\n\n[analysis]", "node_set = \"wal\"\n\n[analysis]",
                         ["boundary[0].node_set = \"wal\"", "did you mean 'wall'?"]),
    "NaN": ("sigma_max = 1.0e4", "sigma_max = nan",
            ["muscles[0].parameters.sigma_max = nan", "NaN and infinity are not allowed"]),
    "infinity in a table": ("[1.0, 0.95]]", "[inf, 0.95]]",
                            ["muscles[0].command[1][0] = inf", "not allowed"]),
    "unsorted command table": ("[[0.0, 1.0], [1.0, 0.95]]",
                               "[[0.0, 1.0], [0.5, 0.97], [0.4, 0.95]]",
                               ["muscles[0].command[2] = [0.4, 0.95]", "increase strictly",
                                "t = 0.4 follows t = 0.5"]),
    "negative delay": ("delay = 0.01", "delay = -0.01",
                       ["muscles[0].parameters.delay = -0.01", "must be >= 0"]),
    "negative delay with a unit": ("delay = 0.01", "delay = \"-10 ms\"",
                                   ["muscles[0].parameters.delay = \"-10 ms\"",
                                    "must be >= 0"]),
    "two laws on one cell set": ("cell_set = \"right_half\"\nlaw = \"neo-hookean\"",
                                 "cell_set = \"left_half\"\nlaw = \"neo-hookean\"",
                                 ["materials[1].cell_set = \"left_half\"",
                                  "same cell set"]),
    "bad boundary type": ("type = \"fixed\"", "type = \"fixd\"",
                          ["boundary[0]", "unknown type 'fixd'", "did you mean 'fixed'?"]),
    "bad component": ("node_set = \"wall\"\n\n[analysis]",
                      "node_set = \"wall\"\ncomponents = \"w\"\n\n[analysis]",
                      ["boundary[0].components = \"w\"", "allowed: x, y, z"]),
    "step larger than the end": ("dt = 0.005", "dt = 0.5",
                                 ["analysis", "dt = 0.5 s exceeds t_end = 0.02 s"]),
    "bad TOML": ("[analysis]", "[analysis",
                 ["invalid TOML"]),
    "R/C command on a hill muscle": ("law = \"dfm\"\nparameters = { sigma_max = 1.0e4, k = 3.0, "
                                     "delay = 0.01 }\ncommand = [[0.0, 1.0], [1.0, 0.95]]",
                                     "law = \"hill\"\nparameters = { sigma_max = 1.0e4 }\n"
                                     "command = { r = 0.1, c = 0.0, role = \"agonist\" }",
                                     ["muscles[0].command", "R/C commands set the thresholds"]),
    "bad R/C role": ("command = [[0.0, 1.0], [1.0, 0.95]]",
                     "command = { r = 0.1, c = 0.0, role = \"agonst\" }",
                     ["muscles[0].command.role = \"agonst\"", "did you mean 'agonist'?"]),
    "bad fibre kind": ("fibres = { constant = [1.0, 0.0, 0.0] }", "fibres = \"rng\"",
                       ["muscles[0].fibres = \"rng\"", "did you mean 'ring'?"]),
    "fibres the mesh lacks": ("fibres = { constant = [1.0, 0.0, 0.0] }", "fibres = \"mesh\"",
                              ["muscles[0].fibres = \"mesh\"", "no fibre directions of its own"]),
    "density of an unknown set": ("t_end = 0.02", "t_end = 0.02\ndensity = { left_half = 1000, "
                                  "rght_half = 1000 }",
                                  ["analysis.density.rght_half = 1000", "did you mean "
                                   "'right_half'?"]),
    "negative density": ("t_end = 0.02", "t_end = 0.02\ndensity = -1000",
                         ["analysis.density = -1000", "must be > 0"]),
    "both k and c": ("k = 3.0,", "k = 3.0, c = 112.0, l0 = 0.03,",
                     ["muscles[0].parameters", "give k = l0/lc, or both c"]),
    "unknown generator": ("generator = \"box\"", "generator = \"bx\"",
                          ["mesh.generator = \"bx\"", "did you mean 'box'?"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_one_clear_line(runner, case):
    old, new, fragments = CASES[case]
    runner.fails(edit(BASE, old, new), *fragments)


def test_debug_shows_the_traceback(runner):
    p = runner.write(edit(BASE, "law = \"dfm\"", "law = \"dmf\""))
    rc, _, err = runner.run(p, "--check", "--debug")
    assert rc == 1 and "Traceback" in err and "did you mean 'dfm'?" in err


def test_several_problems_are_counted(runner):
    text = edit(edit(BASE, "t_end = 0.02", "t_end = -1"), "dt = 0.005", "dt = -1")
    runner.fails(text, "analysis.t_end = -1", "must be > 0", "(and 1 more problem)")


def test_missing_model_file(runner, tmp_path):
    rc, _, err = runner.run(tmp_path / "nope.toml")
    assert rc == 1 and "nope.toml: no such model file" in err and "Traceback" not in err


# ------------------------------------------------------------------------------ warnings
def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ": warning: " in ln]


def test_kappa_close_to_shear_modulus_warns(runner):
    p = runner.write(edit(BASE, "mu = 1000.0, kappa = 1.0e6 }\n\n[[materials]]",
                          "mu = 1000.0, kappa = 5.0e4 }\n\n[[materials]]"))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err
    (w,) = _warnings(err)
    assert str(p) in w and "materials[0].parameters.kappa = 50000.0" in w and "50 times" in w


def test_time_step_larger_than_delay_warns(runner):
    p = runner.write(edit(BASE, "delay = 0.01", "delay = \"2 ms\""))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err
    (w,) = _warnings(err)
    assert "muscles[0].parameters.delay = \"2 ms\"" in w and "larger than the reflex delay" in w


# ------------------------------------------------------------------------------ sets, files
def test_muscle_on_empty_cell_set(runner):
    text = edit(BASE, "right_half = { all = true, exclude = [\"left_half\"] }",
                "right_half = { all = true, exclude = [\"left_half\"] }\n"
                "nothing = { where = \"x > 1\" }")
    runner.fails(text, "mesh.cell_sets.nothing", "selects no cells")


def test_node_set_file_with_ids_outside_the_mesh(runner, tmp_path):
    (tmp_path / "wall.txt").write_text("1\n2\n3\n4000\n")
    text = edit(BASE, "wall = { where = \"x < 1e-9\" }", "wall = { file = \"wall.txt\" }")
    runner.fails(text, "mesh.node_sets.wall.file = \"wall.txt\"", "[4000]", "not in the mesh")


def test_node_set_file_that_is_not_a_list(runner, tmp_path):
    (tmp_path / "wall.txt").write_text("1 2 x3\n")
    text = edit(BASE, "wall = { where = \"x < 1e-9\" }", "wall = { file = \"wall.txt\" }")
    runner.fails(text, "mesh.node_sets.wall.file", "'x3' is not an integer id")


def _file_model(name: str, extra: str = "") -> str:
    return edit(edit(BASE, "generator = \"box\"\nparameters = { lx = 0.004, ly = 0.001, "
                     "lz = 0.001, nx = 4, ny = 1, nz = 1 }", f"file = \"{name}\"{extra}"),
                "wall = { where = \"x < 1e-9\" }", "wall = { where = \"x < 1e-9\" }")


def _write_box(path, mutate=None):
    md = box_mesh(0.004, 0.001, 0.001, 4, 1, 1)
    if mutate:
        mutate(md)
    write_mesh(md, path)


def test_mesh_file_round_trip_is_valid(runner, tmp_path):
    _write_box(tmp_path / "box.vtu")
    p = runner.write(_file_model("box.vtu"))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err


def test_twisted_cell(runner, tmp_path):
    def twist(md):
        c = md.cells[0]
        md.points[c[6]] = md.points[c[0]] + np.array([-0.0005, 0.0, 0.0])  # through a face
    _write_box(tmp_path / "box.vtu", twist)
    runner.fails(_file_model("box.vtu"), "mesh.file = \"box.vtu\"", "bad cells",
                 "mixed-sign", "cells [0]")


def test_degenerate_cell(runner, tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]], float) * 1e-3
    cells = [("tetra", np.array([[0, 1, 2, 4], [0, 1, 3, 2]]))]  # the second one is flat
    meshio.write(tmp_path / "tets.vtu", meshio.Mesh(pts, cells))
    text = _file_model("tets.vtu")
    text = edit(text, "left_half = { where = \"x < 0.002\" }", "left_half = { ids = [1] }")
    runner.fails(text, "mesh.file = \"tets.vtu\"", "bad cells", "flat", "cells [1]")


def test_inverted_cell_checked_or_repaired(runner, tmp_path):
    def invert(md):
        md.cells[2] = md.cells[2][[4, 5, 6, 7, 0, 1, 2, 3]]
    _write_box(tmp_path / "box.vtu", invert)
    runner.fails(_file_model("box.vtu", "\norientation = \"check\""), "mesh.file = \"box.vtu\"",
                 "inverted", "cells [2]", "mesh.orientation = \"repair\"")
    p = runner.write(_file_model("box.vtu"))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0 and "1 of 4 cells were inverted and have been reversed" in err, err


@pytest.mark.parametrize("name, content, fragment", [
    ("bad.msh", "$MeshFormat\n4.1 0 8\ngarbage\n", "does not read"),
    ("bad.vtu", "<VTKFile><nonsense", "does not read"),
    ("bad.node", "", "ANSYS mesh needs bad.node and bad.elem"),
    ("missing.vtu", None, "no such mesh file"),
])
def test_mesh_files_that_do_not_parse(runner, tmp_path, name, content, fragment):
    if content is not None:
        (tmp_path / name).write_text(content)
    runner.fails(_file_model(name), f"mesh.file = \"{name}\"", fragment)


def test_mesh_file_without_cells(runner, tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    meshio.write(tmp_path / "surface.vtu", meshio.Mesh(pts, [("triangle", np.array([[0, 1,
                                                                                     2]]))]))
    runner.fails(_file_model("surface.vtu"), "mesh.file = \"surface.vtu\"", "no 3D cells")
    (tmp_path / "empty.node").write_text("")
    (tmp_path / "empty.elem").write_text("")
    runner.fails(_file_model("empty.node"), "mesh.file = \"empty.node\"", "no nodes")


def test_command_file_unsorted(runner, tmp_path):
    (tmp_path / "cmd.csv").write_text("t,lambda\n0,1\n0.5,0.9\n0.2,0.9\n")
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]", "command = \"cmd.csv\"")
    runner.fails(text, "muscles[0].command = \"cmd.csv\"", "times must increase strictly")


def test_output_folder_that_cannot_be_written(runner, tmp_path):
    (tmp_path / "a_file").write_text("x")
    text = edit(BASE, "[output]\n", "[output]\nfolder = \"a_file/out\"\n")
    runner.fails(text, "output.folder = \"a_file/out\"", "cannot be written", argv=())
    runner.fails(BASE, "--out = \"a_file/sub\"", "cannot be written",
                 argv=("--out", "a_file/sub"))


def test_override_paths(runner):
    p = runner.write(BASE)
    rc, _, err = runner.run(p, "--check", "--set", "materials[0].parameters.mu=-5")
    assert rc == 1 and "materials[0].parameters.mu = -5: must be > 0" in err
    rc, _, err = runner.run(p, "--check", "--set", "materials[7].law=x")
    assert rc == 1 and "--set: materials[7] does not exist" in err


# ------------------------------------------------------------------------------ registration
def test_through_the_main_command(runner):
    from lambdamuscle.cli.main import main
    p = runner.write(BASE)
    assert main(["run", str(p), "--check"]) == 0
    bad = runner.write(edit(BASE, "law = \"dfm\"", "law = \"dmf\""), "bad.toml")
    assert main(["run", str(bad), "--check"]) == 1
    err = runner.capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err and "did you mean 'dfm'?" in err
    for argv in (["--debug", "run", str(bad), "--check"], ["run", str(bad), "--check",
                                                            "--debug"]):
        assert main(argv) == 1
        assert "Traceback" in runner.capsys.readouterr().err
