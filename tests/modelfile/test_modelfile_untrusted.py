"""Model files as untrusted input: PETSc options through the allow-list, input files checked
to be regular files of bounded size before they are read, conditions that cannot be meant
(two on one dof, free rigid-body modes, non-numeric command rows) and implausible values
refused with one line naming the field; warnings for likely unit mistakes."""

from __future__ import annotations

import pytest
from modelfile_helpers import BASE, edit

from lambdamuscle.modelfile.constraints import free_rigid_modes

WALL = "wall = { where = \"x < 1e-9\" }"
QUASI = ("type = \"dynamic\"\nt_end = 0.02\ndt = 0.005",
         "type = \"quasi-static\"\nt_end = 0.02\ndt = 0.005")


def _petsc(text: str) -> str:
    return edit(BASE, "[output]\nxdmf_every = 0",
                f"[analysis.newton.petsc_options]\n{text}\n\n[output]\nxdmf_every = 0")


# ------------------------------------------------------------------------------ PETSc
@pytest.mark.parametrize("options, fragments", [
    ('pc_type = "python"\npc_python_type = "evil.Class"',
     ["analysis.newton.petsc_options.pc_type = \"python\"", "allowed: one of lu"]),
    ('ksp_view = "ascii:/tmp/anything"',
     ["petsc_options.ksp_view", "viewers and monitors write files"]),
    ('ksp_view_mat = "binary:/tmp/anything"', ["petsc_options.ksp_view_mat", "viewers"]),
    ('ksp_monitor = true', ["petsc_options.ksp_monitor", "viewers and monitors"]),
    ('options_file = "/etc/petscrc"', ["petsc_options.options_file", "options files"]),
    ('"ksp type" = "gmres"', ["petsc_options.ksp type", "not a PETSc option key"]),
    ('ksp_tpye = "gmres"', ["petsc_options.ksp_tpye", "did you mean 'ksp_type'?"]),
    ('pc_type = "nonexistent_pc"', ["pc_type = \"nonexistent_pc\"", "allowed: one of"]),
    ('mat_mumps_icntl_4 = 4', ["mat_mumps_icntl_4", "output streams"]),
    ('ksp_rtol = -1.0', ["ksp_rtol = -1.0", "allowed: a number in [0, 1]"]),
])
def test_petsc_options_outside_the_allow_list(runner, options, fragments):
    runner.fails(_petsc(options), *fragments)


def test_allowed_petsc_options_pass(runner):
    p = runner.write(_petsc('ksp_type = "preonly"\npc_type = "lu"\n'
                            'pc_factor_mat_solver_type = "mumps"\nmat_mumps_icntl_14 = 50'))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err


# ------------------------------------------------------------------------------ input files
@pytest.mark.parametrize("target, fragment", [
    ("/dev/zero", "not a regular file"), (".", "is a folder"), ("missing.txt", "no such file"),
])
def test_set_files_must_be_regular(runner, target, fragment):
    text = edit(BASE, WALL, f"wall = {{ file = \"{target}\" }}")
    runner.fails(text, "mesh.node_sets.wall.file", fragment)


def test_an_oversized_set_file_is_not_read(runner, tmp_path):
    big = tmp_path / "big.txt"
    with open(big, "wb") as f:
        f.truncate(65 * 2**20)  # sparse: 65 MiB on paper, nothing on disk
    text = edit(BASE, WALL, "wall = { file = \"big.txt\" }")
    runner.fails(text, "mesh.node_sets.wall.file", "larger than the 64 MiB allowed")


def test_model_file_that_is_a_device_or_folder(runner, tmp_path):
    for target, fragment in (("/dev/zero", "not a regular file"), (tmp_path, "is a folder")):
        rc, _, err = runner.run(target, "--check")
        assert rc == 1 and fragment in err and "Traceback" not in err, err


def test_command_and_polyline_files_must_be_regular(runner):
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]", "command = \"/dev/zero\"")
    runner.fails(text, "muscles[0].command", "not a regular file")
    text = edit(BASE, "fibres = { constant = [1.0, 0.0, 0.0] }",
                "fibres = { polyline = \"/dev/zero\" }")
    runner.fails(text, "muscles[0].fibres", "not a regular file")


def test_a_command_row_that_is_not_a_number(runner, tmp_path):
    (tmp_path / "cmd.csv").write_text("t,lambda\n0.0,1.0\n0.5,abc\n1.0,0.95\n")
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]", "command = \"cmd.csv\"")
    runner.fails(text, "muscles[0].command = \"cmd.csv\"", "line 3", "'abc' is not a number")
    (tmp_path / "cmd.csv").write_text("t,lambda\n0.0,1.0\n1.0,0.95\n")
    rc, _, err = runner.run(runner.write(text), "--check")
    assert rc == 0, err


# ------------------------------------------------------------------------------ conditions
def test_fixed_and_displaced_on_one_node_set(runner):
    text = edit(BASE, "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n",
                "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n\n[[boundary]]\n"
                "type = \"displacement\"\nnode_set = \"wall\"\ncomponent = \"x\"\n"
                "value = 1e-4\n")
    runner.fails(text, "boundary[1].node_set = \"wall\"", "component x of 4 node(s)",
                 "also held by boundary[0] (fixed on 'wall')")


def test_two_fixed_conditions_agree(runner):
    text = edit(BASE, "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n",
                "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n\n[[boundary]]\n"
                "type = \"fixed\"\nnode_set = \"wall\"\ncomponents = \"x\"\n")
    rc, _, err = runner.run(runner.write(text), "--check")
    assert rc == 0, err


def test_free_rigid_modes_are_refused_before_solving(runner):
    no_bc = edit(edit(BASE, "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n",
                      "[[boundary]]\ntype = \"nodal-force\"\nnode_set = \"tip\"\n"
                      "force = [1e-3, 0, 0]\n"), *QUASI)
    line = runner.fails(no_bc, "boundary", "6 rigid-body mode(s) free", "quasi-static")
    assert "translation along x" in line
    # only x held on the wall: y, z translations and the rotation about x stay free
    x_only = edit(edit(BASE, "node_set = \"wall\"\n", "node_set = \"wall\"\ncomponents = \"x\"\n"),
                  *QUASI)
    runner.fails(x_only, "boundary", "3 rigid-body mode(s) free")
    # dynamic: a warning, not an error
    p = runner.write(edit(no_bc, *reversed(QUASI)))
    rc, _, err = runner.run(p, "--check")
    assert rc == 0 and "rigid-body mode(s) free" in err and "warning" in err, err


def test_free_rigid_modes_of_symmetry_planes():
    """Three symmetry planes hold all six modes; two leave one translation free."""
    import numpy as np
    pts = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    eye = np.eye(3)

    def plane(axis):
        on = pts[pts[:, axis] == 0]
        return on, np.tile(eye[axis], (len(on), 1))

    assert free_rigid_modes(pts, [plane(0), plane(1), plane(2)]) == []
    assert free_rigid_modes(pts, [plane(0), plane(1)]) == ["translation along z"]
    assert len(free_rigid_modes(pts, [])) == 6


# ------------------------------------------------------------------------------ plausibility
@pytest.mark.parametrize("command, fragment", [
    ("-0.5", "lambda* reaches -0.5"), ("0", "lambda* reaches 0"), ("5", "reaches 5"),
    ("[[0.0, 1.0], [0.01, 0.1]]", "reaches 0.1"),
])
def test_impossible_thresholds(runner, command, fragment):
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]", f"command = {command}")
    runner.fails(text, "muscles[0].command", fragment, "allowed: 0.25 <= lambda* <= 2.5")


def test_an_rc_command_is_checked_as_its_threshold(runner):
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]",
                "command = { r = 0.0, c = 1.2, role = \"agonist\" }")
    runner.fails(text, "muscles[0].command", "lambda* reaches -0.2")


HILL = edit(edit(BASE, "law = \"dfm\"", "law = \"hill\""),
            "parameters = { sigma_max = 1.0e4, k = 3.0, delay = 0.01 }",
            "parameters = { sigma_max = 1.0e5 }")


@pytest.mark.parametrize("kind", ["excitation", "activation"])
def test_excitation_outside_zero_one_is_refused_not_clipped(runner, kind):
    text = edit(HILL, "command = [[0.0, 1.0], [1.0, 0.95]]",
                f"command = 2.0\ncommand_is = \"{kind}\"")
    runner.fails(text, "muscles[0].command", f"the {kind} reaches 2", "it is not clipped")
    text = edit(HILL, "command = [[0.0, 1.0], [1.0, 0.95]]", "command = [[0, 0], [0.01, -0.1]]")
    runner.fails(text, "muscles[0].command", "reaches -0.1")


def test_unit_mistakes_warn_with_the_likely_fix(runner):
    text = edit(edit(BASE, "sigma_max = 1.0e4", "sigma_max = 100"),
                "lx = 0.004, ly = 0.001, lz = 0.001", "lx = 30, ly = 1, lz = 1")
    text = edit(text, "x < 0.002", "x < 15")
    text = edit(text, "x > 0.004 - 1e-9", "x > 30 - 1e-9")
    p = runner.write(text)
    rc, _, err = runner.run(p, "--check")
    assert rc == 0, err
    assert "muscles[0].parameters.sigma_max = 100.0: sigma_max = 100 Pa is below 1000 Pa" in err
    assert "write 100e3 or \"100 kPa\"" in err
    assert "the mesh is 30 m across" in err and "mesh.scale = 0.001" in err


def test_lambda_star_outside_the_usual_range_warns(runner):
    text = edit(BASE, "command = [[0.0, 1.0], [1.0, 0.95]]", "command = 1.8")
    rc, _, err = runner.run(runner.write(text), "--check")
    assert rc == 0 and "muscles[0].command" in err and "usually reach" in err, err


@pytest.mark.parametrize(("law", "old", "new"), [("hill", "smax", "sigma_max"),
                                                 ("dfm", "mu", "reflex_damping")])
def test_renamed_muscle_parameters_name_their_new_name(runner, law, old, new):
    """Hill's smax and the DFM's mu were renamed (one name, one meaning): a model file that
    still uses the old name is told the new one."""
    params = ("{ smax = 1.0e5 }" if law == "hill"
              else "{ sigma_max = 1.0e4, k = 3.0, mu = 0.01 }")
    text = edit(edit(BASE, "law = \"dfm\"", f"law = \"{law}\""),
                "parameters = { sigma_max = 1.0e4, k = 3.0, delay = 0.01 }",
                f"parameters = {params}")
    runner.fails(text, f"muscles[0].parameters.{old}", f"'{old}' is now '{new}'")
