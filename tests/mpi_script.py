"""Run a test file as an MPI program: ``mpiexec -n N python FILE OUT.json``, the file's
``__main__`` part writing its result to OUT.json."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def mpiexec() -> str | None:
    """mpiexec beside the Python interpreter (the venv's), else on PATH."""
    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else shutil.which("mpiexec")


def _path_with_tests() -> str:
    """PYTHONPATH with this folder (tests/) first: a test file run as a script finds
    ``petsc_dense`` and ``mpi_script`` as it does under pytest."""
    here = str(Path(__file__).resolve().parent)
    rest = os.environ.get("PYTHONPATH", "")
    return here + (os.pathsep + rest if rest else "")


def run_on_ranks(script: str | Path, nranks: int, out: Path, timeout: float = 240) -> dict:
    """The JSON that ``script`` writes to ``out`` when run on ``nranks`` ranks (one
    OpenMP/BLAS thread each), with tests/ on its path (for the shared test helpers); skips the
    test where there is no mpiexec."""
    launcher = mpiexec()
    if launcher is None:
        pytest.skip("no mpiexec beside the Python interpreter or on PATH")
    proc = subprocess.run([launcher, "-n", str(nranks), sys.executable, str(script), str(out)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=_path_with_tests()))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(Path(out).read_text())
