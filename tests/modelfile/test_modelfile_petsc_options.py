"""``[analysis.newton.petsc_options]`` in a model file adds to the default MUMPS LU solve
(it used to replace it): in the file, through ``--set``, a removal with ``""``, the options
that reach PETSc's table, and errors that name the key and what is allowed."""

from __future__ import annotations

from modelfile_helpers import BASE, edit

from lambdamuscle.modelfile import load_model
from lambdamuscle.modelfile.build import newton_options
from lambdamuscle.solvers.petsc_options import DIRECT_DEFAULTS


def _petsc(text: str) -> str:
    return edit(BASE, "[output]\nxdmf_every = 0",
                f"[analysis.newton.petsc_options]\n{text}\n\n[output]\nxdmf_every = 0")


def test_a_table_adds_to_the_direct_defaults(runner):
    model = load_model(runner.write(_petsc("mat_mumps_icntl_14 = 50")))
    assert newton_options(model).petsc_options == {**DIRECT_DEFAULTS,
                                                   "mat_mumps_icntl_14": 50}
    plain = load_model(runner.write(BASE, "plain.toml"))
    assert newton_options(plain).petsc_options == DIRECT_DEFAULTS


def test_set_adds_one_key_and_an_empty_string_removes_one(runner):
    p = runner.write(BASE)
    model = load_model(p, ["analysis.newton.petsc_options.mat_mumps_cntl_7=1e-8"])
    assert newton_options(model).petsc_options == {**DIRECT_DEFAULTS, "mat_mumps_cntl_7": 1e-8}
    model = load_model(runner.write(_petsc('pc_factor_mat_solver_type = ""\n'
                                           'pc_type = "cholesky"')))
    assert newton_options(model).petsc_options == {"ksp_type": "preonly",
                                                   "pc_type": "cholesky"}
    model = load_model(runner.write(_petsc('pc_type = "gamg"')))
    assert newton_options(model).petsc_options == {"pc_type": "gamg"}


def test_the_merged_options_reach_petsc_and_the_run_finishes(runner):
    from lambdamuscle._dolfinx import MPI, PETSc
    from lambdamuscle.modelfile.runner import prepare

    model = load_model(runner.write(_petsc("mat_mumps_icntl_14 = 77")))
    sim = prepare(model, comm=MPI.COMM_SELF)
    table = PETSc.Options().getAll()
    prefixes = [k[: -len("mat_mumps_icntl_14")] for k, v in table.items()
                if k.endswith("mat_mumps_icntl_14") and str(v) == "77"]
    assert len(prefixes) == 1, table
    pre = prefixes[0]
    assert (table[pre + "ksp_type"], table[pre + "pc_type"],
            table[pre + "pc_factor_mat_solver_type"]) == ("preonly", "lu", "mumps")
    del sim
    rc, _, err = runner.run(runner.write(_petsc("mat_mumps_icntl_14 = 77"), "run.toml"),
                            "--out", "out", "--no-progress")
    assert rc == 0, err


def test_bad_values_name_the_key_and_the_removal(runner):
    runner.fails(_petsc('ksp_rtol = "tight"'), "analysis.newton.petsc_options.ksp_rtol",
                 "allowed: a number in [0, 1]", 'or "" to remove a default key')
    runner.fails(_petsc('pc_typ = ""'), "analysis.newton.petsc_options.pc_typ",
                 "did you mean 'pc_type'?")
