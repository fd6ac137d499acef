"""The PETSc options a model file may give (``analysis.newton.petsc_options``): an
allow-list of linear-solver keys, each with the values it may take.

PETSc options are a small language of their own: ``pc_type = "python"`` with
``pc_python_type = "module.Class"`` imports and runs any Python module, ``*_view*`` and
``*_monitor*`` keys write to any file (``ascii:/path``, ``binary:/path``), ``options_file``
reads more options, and MUMPS's ``icntl_1..4`` send its output to Fortran units (files named
``fort.N``). None of these is a solver choice, so a model file (untrusted input) gets only
the keys below. A key outside the list, or a value outside the key's choices or range, is a
:class:`PetscOptionError` naming the key. The Python API (``NewtonOptions.petsc_options``) is
not filtered: code that builds a solver can run code anyway.

A model file's table ADDS to the default direct solve (:data:`DIRECT_DEFAULTS`, MUMPS LU)
rather than replacing it (:func:`merge_petsc_options`): its keys override the defaults', and
a key given the empty string ``""`` (:data:`REMOVE`) removes that key. When the merged
``pc_type`` is not a factorisation (``lu``, ``cholesky``), the defaults that belong to the
direct solve only (``ksp_type = "preonly"``, ``pc_factor_mat_solver_type``) are dropped
unless the file gives them, so ``{ pc_type = "gamg" }`` is PETSc's GMRES with GAMG, as it
was when a table replaced the defaults.
"""

from __future__ import annotations

import math
import re
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["ALLOWED_KEYS", "DIRECT_DEFAULTS", "KSP_TYPES", "PC_TYPES", "REMOVE",
           "PetscOptionError", "check_petsc_options", "clear_prefix", "clear_prefix_on_release",
           "merge_petsc_options"]

#: a model file's default linear solve (``NewtonOptions``' default too): MUMPS LU, one
#: application (no Krylov iterations)
DIRECT_DEFAULTS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
#: a model file's value that removes a default key (no allowed option takes "")
REMOVE = ""
#: preconditioners that are a factorisation: the direct defaults apply with them
FACTOR_PCS = ("lu", "cholesky")

#: Krylov methods (all in PETSc 3.25 without extra packages)
KSP_TYPES = ("preonly", "gmres", "fgmres", "lgmres", "cg", "minres", "bcgs", "bicg", "cgs",
             "tfqmr", "gcr", "richardson")
#: preconditioners (no "python", "shell" or "composite": they run user code)
PC_TYPES = ("lu", "cholesky", "ilu", "icc", "jacobi", "pbjacobi", "bjacobi", "asm", "sor",
            "eisenstat", "gamg", "none")
SOLVER_PACKAGES = ("mumps", "petsc")
ORDERINGS = ("natural", "nd", "1wd", "rcm", "qmd", "amd")
SHIFT_TYPES = ("none", "nonzero", "positive_definite", "inblocks")
NORM_TYPES = ("none", "preconditioned", "unpreconditioned", "natural")
#: MUMPS integer controls that choose the algorithm (not 1-4: output streams; not 22 and 40+:
#: out-of-core files and block low-rank outputs)
MUMPS_ICNTL = (6, 7, 8, 10, 11, 12, 13, 14, 18, 19, 23, 24, 25, 28, 29, 35, 36, 37, 38)
#: MUMPS real controls (pivot thresholds, null-pivot detection, BLR precision)
MUMPS_CNTL = (1, 2, 3, 4, 5, 7)


class PetscOptionError(ValueError):
    """A PETSc option a model file may not give: ``key``, ``value`` and what is allowed."""

    def __init__(self, key: str, value, problem: str):
        self.key = key
        self.value = value
        self.problem = problem
        super().__init__(f"petsc_options.{key} = {value!r}: {problem}")


@dataclass(frozen=True)
class _Rule:
    kind: str                     # choice, int, float, bool
    choices: tuple = ()
    low: float = -math.inf        # inclusive limits of numbers
    high: float = math.inf

    def allowed(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        what = "an integer" if self.kind == "int" else "a number"
        return f"{what} in [{self.low:g}, {self.high:g}]"


_FIXED: dict[str, _Rule] = {
    "ksp_type": _Rule("choice", KSP_TYPES),
    "pc_type": _Rule("choice", PC_TYPES),
    "sub_ksp_type": _Rule("choice", KSP_TYPES),
    "sub_pc_type": _Rule("choice", PC_TYPES),
    "pc_factor_mat_solver_type": _Rule("choice", SOLVER_PACKAGES),
    "sub_pc_factor_mat_solver_type": _Rule("choice", SOLVER_PACKAGES),
    "pc_factor_mat_ordering_type": _Rule("choice", ORDERINGS),
    "pc_factor_shift_type": _Rule("choice", SHIFT_TYPES),
    "sub_pc_factor_shift_type": _Rule("choice", SHIFT_TYPES),
    "ksp_norm_type": _Rule("choice", NORM_TYPES),
    "ksp_rtol": _Rule("float", low=0.0, high=1.0),
    "ksp_atol": _Rule("float", low=0.0, high=1e300),
    "ksp_divtol": _Rule("float", low=1.0, high=1e300),
    "ksp_max_it": _Rule("int", low=1, high=1_000_000),
    "ksp_gmres_restart": _Rule("int", low=1, high=10_000),
    "ksp_initial_guess_nonzero": _Rule("bool"),
    "pc_factor_levels": _Rule("int", low=0, high=100),
    "sub_pc_factor_levels": _Rule("int", low=0, high=100),
    "pc_factor_shift_amount": _Rule("float", low=0.0, high=1e300),
    "pc_factor_pivot_in_blocks": _Rule("bool"),
    "pc_asm_overlap": _Rule("int", low=0, high=100),
    "pc_bjacobi_blocks": _Rule("int", low=1, high=1_000_000),
    "pc_sor_omega": _Rule("float", low=1e-6, high=2.0 - 1e-6),
    "pc_sor_its": _Rule("int", low=1, high=1000),
    "pc_gamg_threshold": _Rule("float", low=-1.0, high=1.0),
    "pc_gamg_agg_nsmooths": _Rule("int", low=0, high=10),
    "pc_gamg_levels": _Rule("int", low=1, high=50),
    "pc_jacobi_type": _Rule("choice", ("diagonal", "rowmax", "rowsum")),
    # the iterative path (solvers/krylov.py): GAMG, its smoothers, the Schur fieldsplit
    "ksp_pc_side": _Rule("choice", ("left", "right", "symmetric")),
    "pc_gamg_coarse_eq_limit": _Rule("int", low=1, high=10_000_000),
    "mg_levels_ksp_type": _Rule("choice", ("chebyshev", "richardson", "gmres", "cg")),
    "mg_levels_pc_type": _Rule("choice", ("jacobi", "sor", "pbjacobi", "none")),
    "mg_levels_ksp_max_it": _Rule("int", low=1, high=100),
    "pc_fieldsplit_schur_fact_type": _Rule("choice", ("diag", "lower", "upper", "full")),
    "pc_fieldsplit_schur_precondition": _Rule("choice", ("self", "selfp", "a11")),
    "fieldsplit_u_pc_gamg_threshold": _Rule("float", low=-1.0, high=1.0),
    "fieldsplit_u_pc_gamg_coarse_eq_limit": _Rule("int", low=1, high=10_000_000),
    "fieldsplit_u_mg_levels_ksp_type": _Rule("choice", ("chebyshev", "richardson", "gmres",
                                                        "cg")),
    "fieldsplit_u_mg_levels_pc_type": _Rule("choice", ("jacobi", "sor", "pbjacobi", "none")),
    "fieldsplit_u_mg_levels_ksp_max_it": _Rule("int", low=1, high=100),
    "fieldsplit_c_pc_type": _Rule("choice", ("pbjacobi", "jacobi", "bjacobi", "sor")),
}
_MUMPS = re.compile(r"^mat_mumps_(icntl|cntl)_(\d+)$")

#: every key a model file may give (MUMPS controls as mat_mumps_icntl_N / mat_mumps_cntl_N)
ALLOWED_KEYS = tuple(_FIXED) + tuple(f"mat_mumps_icntl_{i}" for i in MUMPS_ICNTL) + \
    tuple(f"mat_mumps_cntl_{i}" for i in MUMPS_CNTL)


def _rule(key: str) -> _Rule | None:
    if key in _FIXED:
        return _FIXED[key]
    m = _MUMPS.match(key)
    if m is None:
        return None
    n = int(m.group(2))
    if m.group(1) == "icntl":
        return _Rule("int", low=-1_000_000, high=1_000_000) if n in MUMPS_ICNTL else None
    return _Rule("float", low=-1e300, high=1e300) if n in MUMPS_CNTL else None


def _why_refused(key: str) -> str:
    k = key.lower()
    if "python" in k or "shell" in k:
        return "Python and shell types run code"
    if "view" in k or "monitor" in k or "log" in k or "draw" in k:
        return "viewers and monitors write files"
    if "options" in k:
        return "options files and prefixes are not solver settings"
    if _MUMPS.match(k):
        return ("this MUMPS control sets output streams or out-of-core files; allowed: "
                f"icntl {', '.join(map(str, MUMPS_ICNTL))}, cntl "
                f"{', '.join(map(str, MUMPS_CNTL))}")
    return "not a linear-solver option a model file may set"


def _value(key: str, value, rule: _Rule):
    if rule.kind == "choice":
        if not isinstance(value, str) or value not in rule.choices:
            raise PetscOptionError(key, value, f"allowed: {rule.allowed()}")
        return value
    if rule.kind == "bool":
        if not isinstance(value, bool):
            raise PetscOptionError(key, value, "allowed: true or false")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PetscOptionError(key, value, f"allowed: {rule.allowed()}")
    if rule.kind == "int" and (isinstance(value, float) and not value.is_integer()):
        raise PetscOptionError(key, value, f"allowed: {rule.allowed()}")
    if not (math.isfinite(value) and rule.low <= value <= rule.high):
        raise PetscOptionError(key, value, f"allowed: {rule.allowed()}")
    return int(value) if rule.kind == "int" else float(value)


def check_petsc_options(options: Mapping, *, allow_remove: bool = False) -> dict:
    """The options, checked against the allow-list (keys without a leading '-' or a
    prefix); a PetscOptionError names the first key or value that is not allowed.
    ``allow_remove``: an allowed key may also take :data:`REMOVE` (``""``)."""
    if not isinstance(options, Mapping):
        raise PetscOptionError("", options, "allowed: a table of KEY = VALUE")
    out = {}
    for key, value in options.items():
        if not isinstance(key, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", key):
            hint = " (write keys without the leading '-')" if str(key).startswith("-") else ""
            raise PetscOptionError(str(key), value, "not a PETSc option key (lower-case "
                                   f"letters, digits and underscores){hint}")
        rule = _rule(key)
        if rule is None:
            raise PetscOptionError(key, value, f"{_why_refused(key)}; allowed keys: "
                                   f"{', '.join(_FIXED)}, mat_mumps_icntl_N, mat_mumps_cntl_N")
        if allow_remove and isinstance(value, str) and value == REMOVE:
            out[key] = REMOVE
            continue
        try:
            out[key] = _value(key, value, rule)
        except PetscOptionError as exc:
            if not allow_remove:
                raise
            raise PetscOptionError(key, value, f"{exc.problem}; or \"\" to remove a "
                                   "default key") from None
    return out


def merge_petsc_options(user: Mapping, defaults: Mapping | None = None) -> dict:
    """A model file's ``petsc_options`` on top of ``defaults`` (:data:`DIRECT_DEFAULTS`):

    - each key of ``user`` overrides the default's value; ``KEY = ""`` removes KEY;
    - when the merged ``pc_type`` is not a factorisation (:data:`FACTOR_PCS`, or it was
      removed), ``ksp_type = "preonly"`` and ``pc_factor_mat_solver_type`` coming from the
      defaults are dropped (they belong to the direct solve), unless ``user`` gives them.

    Keys and values are checked first (:func:`check_petsc_options` with ``""`` allowed); a
    :class:`PetscOptionError` names the first one that is not allowed."""
    base = dict(DIRECT_DEFAULTS if defaults is None else defaults)
    given = check_petsc_options(user, allow_remove=True)
    out = dict(base)
    for key, value in given.items():
        if value == REMOVE:
            out.pop(key, None)
        else:
            out[key] = value
    if out.get("pc_type") not in FACTOR_PCS:
        if "ksp_type" not in given and base.get("ksp_type") == "preonly":
            out.pop("ksp_type", None)
        if "pc_factor_mat_solver_type" not in given:
            out.pop("pc_factor_mat_solver_type", None)
    return out


def clear_prefix(prefix: str) -> int:
    """Remove every option under ``prefix`` (``lm_newton_3_``) from PETSc's global options
    table; the number removed. A solver's options are read when its KSP and PC are set up;
    those of a solver never set up (a problem built and not solved: the fieldsplit blocks'
    options are read at the first solve) would otherwise stay in the table and PETSc would
    list them at exit as set and never used."""
    from lambdamuscle._dolfinx import PETSc

    opts = PETSc.Options()
    names = [k for k in opts.getAll() if k.startswith(prefix)]
    for k in names:
        opts.delValue(k)
    return len(names)


def clear_prefix_on_release(owner, prefix: str) -> weakref.finalize:
    """Clear ``prefix``'s options (:func:`clear_prefix`) when ``owner`` is garbage collected,
    or at interpreter exit (before PETSc finalises: ``weakref.finalize`` runs its exit hooks
    first, as it registers them after petsc4py's), whichever comes first. Calling the
    returned finaliser clears them now (once)."""
    return weakref.finalize(owner, clear_prefix, prefix)
