"""A model file's ``petsc_options`` add to the default direct solve (MUMPS LU) instead of
replacing it: keys override, ``KEY = ""`` removes a default, a non-factorisation pc_type
drops the direct solve's ksp_type/factor package, and bad keys or values name the key."""

from __future__ import annotations

import pytest

from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS
from lambdamuscle.solvers.petsc_options import (
    DIRECT_DEFAULTS,
    REMOVE,
    PetscOptionError,
    check_petsc_options,
    merge_petsc_options,
)


def test_the_model_file_default_is_newtons_default():
    assert DIRECT_DEFAULTS == DEFAULT_PETSC_OPTIONS
    assert merge_petsc_options({}) == DIRECT_DEFAULTS


def test_a_key_is_added_and_a_default_overridden():
    out = merge_petsc_options({"mat_mumps_icntl_14": 50, "mat_mumps_cntl_7": 1e-8})
    assert out == {**DIRECT_DEFAULTS, "mat_mumps_icntl_14": 50, "mat_mumps_cntl_7": 1e-8}
    out = merge_petsc_options({"pc_type": "cholesky"})
    assert out == {"ksp_type": "preonly", "pc_type": "cholesky",
                   "pc_factor_mat_solver_type": "mumps"}
    out = merge_petsc_options({"pc_factor_mat_solver_type": "petsc"})
    assert out == {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "petsc"}


def test_an_empty_string_removes_a_default_key():
    out = merge_petsc_options({"pc_factor_mat_solver_type": REMOVE})
    assert out == {"ksp_type": "preonly", "pc_type": "lu"}
    # removing a key that is not set is no error: it is not set afterwards either
    assert merge_petsc_options({"ksp_rtol": ""}) == DIRECT_DEFAULTS
    # pc_type removed: PETSc's own default preconditioner, and no direct-solve leftovers
    assert merge_petsc_options({"pc_type": ""}) == {}


def test_a_non_factorisation_pc_drops_the_direct_solve_keys():
    # as when the table replaced the defaults: PETSc's GMRES with GAMG
    assert merge_petsc_options({"pc_type": "gamg"}) == {"pc_type": "gamg"}
    out = merge_petsc_options({"ksp_type": "preonly", "pc_type": "jacobi"})
    assert out == {"ksp_type": "preonly", "pc_type": "jacobi"}  # given: kept
    out = merge_petsc_options({"ksp_type": "cg", "pc_type": "icc", "ksp_rtol": 1e-10})
    assert out == {"ksp_type": "cg", "pc_type": "icc", "ksp_rtol": 1e-10}


@pytest.mark.parametrize("key, value, words", [
    ("ksp_view", "ascii:/tmp/x", ["petsc_options.ksp_view", "viewers and monitors"]),
    ("pc_type", "python", ["petsc_options.pc_type = 'python'", "allowed: one of lu",
                           'or "" to remove a default key']),
    ("ksp_rtol", -1.0, ["ksp_rtol = -1.0", "allowed: a number in [0, 1]", '""']),
    ("ksp_initial_guess_nonzero", "no", ["allowed: true or false"]),
    ("ksp_tpye", "", ["petsc_options.ksp_tpye", "not a linear-solver option"]),
    ("-pc_type", "lu", ["not a PETSc option key", "without the leading '-'"]),
])
def test_bad_keys_and_values_name_the_key(key, value, words):
    with pytest.raises(PetscOptionError) as info:
        merge_petsc_options({key: value})
    assert info.value.key == key
    for w in words:
        assert w in str(info.value), str(info.value)


def test_the_empty_string_is_only_a_removal_in_a_merge():
    with pytest.raises(PetscOptionError, match="allowed: one of"):
        check_petsc_options({"pc_type": ""})
    assert check_petsc_options({"pc_type": ""}, allow_remove=True) == {"pc_type": ""}
