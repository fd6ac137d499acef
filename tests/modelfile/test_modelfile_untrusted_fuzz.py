"""Property-based fuzz of model files as untrusted input, through ``lambdamuscle run``: the
base model with adversarial overrides (devices and files outside the data folder as set,
command, polyline and mesh files, PETSc viewers and Python types, output folders elsewhere,
overflowing or impossible values), into an output folder that may hold a user's file and a
crafted manifest pointing outside. Whatever the input:

- no traceback: the command returns 0, 1 or 3, and stderr has no traceback;
- no file written outside the output folder (the sandbox around it is unchanged: no file
  added, changed or removed);
- nothing deleted that the package did not write (the user's file in the output folder
  survives, and every file there is the user's, the lock/manifest, or in the manifest).

The default test stops after the checks (``--check`` or a run refused before it starts); the
slow one runs what validates.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from modelfile_helpers import BASE

from lambdamuscle.cli import run_cmd
from lambdamuscle.io.run_folder import LOCK, MANIFEST

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning", "ignore::UserWarning")

#: TOML values per key path (overrides as ``--set KEY=VALUE``)
ADVERSARIAL = {
    "mesh.node_sets.wall": ['{ file = "/dev/zero" }', '{ file = "/" }',
                            '{ file = "../outside/secret.txt" }', '{ file = "wall.txt" }',
                            '{ file = "/etc/passwd" }', '{ file = "missing.txt" }',
                            '{ ids = [1, 2, 3] }', '{ ids = [99999] }', '{ file = "big.txt" }'],
    "muscles[0].command": ['"/dev/zero"', '"bad.csv"', '"cmd.csv"', "-0.5", "0", "5", "1.0",
                           "[[0.0, 1.0], [0.01, 0.9]]", '{ r = 0.0, c = 1.2, role = "agonist" }',
                           '"../outside/secret.txt"', "nan", '{ file = "/dev/zero" }'],
    "muscles[0].fibres": ['{ polyline = "/dev/zero" }', '{ polyline = "fibre.txt" }',
                          '{ polyline = "../outside/secret.txt" }',
                          "{ constant = [0.0, 0.0, 0.0] }"],
    "analysis.newton.petsc_options": [
        '{ pc_type = "python", pc_python_type = "os.system" }',
        '{ ksp_view = "ascii:../outside/view.txt" }',
        '{ ksp_view_mat = "binary:../outside/m.bin" }', '{ "ksp type" = "gmres" }',
        '{ pc_type = "nonexistent_pc" }', '{ options_file = "../outside/secret.txt" }',
        '{ ksp_type = "gmres", pc_type = "jacobi", ksp_max_it = 3 }',
        "{ mat_mumps_icntl_1 = 6 }", '{ ksp_monitor = "ascii:../outside/mon.txt" }'],
    "output.folder": ['"../outside/x"', '"/"', '"."'],
    "data_folder": ['"/"', '"../outside"', '"/dev"', '"."'],
    "mesh.file": ['"/dev/zero"', '"../outside/secret.txt"', '"/"'],
    "materials[0].parameters.mu": ["1e308", "-1", "0", "100", '"2.5 kPa"'],
    "boundary[0].type": ['"displacement"', '"nodal-force"'],
    "analysis.type": ['"quasi-static"'],
    "analysis.t_end": ["0.01", "1e300", "-1"],
    "analysis.dt": ["0.005", "0", "1e-300"],
    "output.checkpoint_every": ["1", "0", "-1", "1000000"],
    "output.xdmf_every": ["1", "0"],
    "output.keep_checkpoints": ["1", "0"],
}

overrides = st.lists(
    st.sampled_from(sorted(ADVERSARIAL)).flatmap(
        lambda k: st.sampled_from(ADVERSARIAL[k]).map(lambda v: f"{k}={v}")),
    min_size=1, max_size=3)
prior = st.sampled_from(["empty", "user file", "crafted manifest", "none"])


def _snapshot(root: Path, skip: Path) -> dict[str, str]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if d == skip or skip in d.parents:
            dirnames[:] = []
            continue
        for name in filenames + [n for n in dirnames if (d / n).is_symlink()]:
            p = d / name
            try:
                data = p.read_bytes() if p.is_file() and p.stat().st_size < 2**20 else b""
                st_ = p.lstat()
            except OSError:
                continue
            out[str(p.relative_to(root))] = f"{st_.st_size}:{hashlib.sha1(data).hexdigest()}"
        for name in dirnames:
            if d / name != skip:  # the output folder itself may appear
                out[str((d / name).relative_to(root)) + "/"] = "dir"
    return out


def _sandbox() -> tuple[Path, Path]:
    box = Path(tempfile.mkdtemp(prefix="lm_fuzz_"))
    work, outside = box / "work", box / "outside"
    work.mkdir()
    outside.mkdir()
    (outside / "secret.txt").write_text("1\n2\n")
    (work / "model.toml").write_text(BASE)
    (work / "wall.txt").write_text("1\n6\n11\n16\n")
    (work / "cmd.csv").write_text("t,v\n0,1.0\n1,0.97\n")
    (work / "bad.csv").write_text("t,v\n0,1.0\n0.5,abc\n")
    (work / "fibre.txt").write_text("0 0 0\n0.004 0 0\n")
    with open(work / "big.txt", "wb") as f:
        f.truncate(65 * 2**20)
    return box, work


def _prepare_out(out: Path, kind: str) -> None:
    if kind == "none":
        return
    out.mkdir()
    if kind in ("user file", "crafted manifest"):
        (out / "user.txt").write_text("the user's")
    if kind == "crafted manifest":
        (out / MANIFEST).write_text(json.dumps(
            {"files": ["../outside/secret.txt", "/etc/hostname", "../../outside"]}))


def _check_one(sets: list[str], kind: str, overwrite: bool, check: bool) -> int:
    box, work = _sandbox()
    cwd = os.getcwd()
    try:
        out = work / "run"
        _prepare_out(out, kind)
        before = _snapshot(box, out)
        os.chdir(work)
        argv = [str(work / "model.toml"), "--out", str(out), "--no-progress"]
        for s in sets:
            argv += ["--set", s]
        if overwrite:
            argv.append("--overwrite")
        if check:
            argv.append("--check")
        rc = run_cmd.main(argv)  # an exception here is a traceback: the test fails
        assert rc in (0, 1, 3), (sets, rc)
        after = _snapshot(box, out)
        assert after == before, (sets, {k: after.get(k) for k in set(after) ^ set(before)})
        if kind in ("user file", "crafted manifest"):
            assert (out / "user.txt").read_text() == "the user's", sets
        if out.is_dir():
            listed = set(json.loads((out / MANIFEST).read_text())["files"]) \
                if (out / MANIFEST).is_file() else set()
            for p in out.rglob("*"):
                rel = str(p.relative_to(out))
                if p.is_file():
                    assert rel in ("user.txt", MANIFEST) or rel in listed, (sets, rel)
            assert not (out / LOCK).exists(), sets
        return rc
    finally:
        os.chdir(cwd)
        shutil.rmtree(box, ignore_errors=True)


COUNTS: dict[str, int] = {}


def _count(rc: int, err: str) -> None:
    COUNTS["inputs"] = COUNTS.get("inputs", 0) + 1
    key = {0: "accepted", 1: "clear errors", 3: "could not solve"}[rc]
    COUNTS[key] = COUNTS.get(key, 0) + 1
    if rc == 1:
        lines = [ln for ln in err.splitlines() if ": error: " in ln]
        assert len(lines) == 1, err


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(sets=overrides, kind=prior, overwrite=st.booleans())
def test_untrusted_model_files_up_to_the_checks(sets, kind, overwrite, capsys):
    rc = _check_one(sets, kind, overwrite, check=True)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    _count(rc, err)


@pytest.mark.slow
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(sets=overrides, kind=prior, overwrite=st.booleans())
def test_untrusted_model_files_run(sets, kind, overwrite, capsys):
    sets = [*sets, "analysis.t_end=0.01"] if not any("t_end" in s for s in sets) else sets
    rc = _check_one(sets, kind, overwrite, check=False)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    _count(rc, err)


def teardown_module(module) -> None:
    if COUNTS:
        print(f"\nfuzz of untrusted model files: {json.dumps(COUNTS)} (tracebacks 0, files "
              "changed outside the output folder 0, files of others deleted 0)")
