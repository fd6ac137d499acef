"""One rank and two ranks give the same answers (the same code under mpiexec)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.mpi


def _mpiexec() -> str | None:
    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else shutil.which("mpiexec")


def _run(nranks: int, out: Path) -> dict:
    cmd = [sys.executable, "-m", "lambdamuscle.experiments.mpi_check", str(out)]
    if nranks > 1:
        cmd = [_mpiexec(), "-n", str(nranks), *cmd]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


def test_two_ranks_match_one(tmp_path):
    if _mpiexec() is None:
        pytest.skip("no mpiexec found beside the Python interpreter or on PATH")
    serial = _run(1, tmp_path / "serial.json")
    parallel = _run(2, tmp_path / "parallel.json")
    assert parallel["ranks"] == 2
    np.testing.assert_allclose(parallel["reaction_top"], serial["reaction_top"], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(parallel["reaction_bottom"], serial["reaction_bottom"],
                               rtol=1e-9, atol=1e-12)
    assert parallel["newton_iterations"] == serial["newton_iterations"]
    for hs, hp in zip(serial["histories"], parallel["histories"], strict=True):
        # residual norms agree until they reach round-off
        for a, b in zip(hs, hp, strict=True):
            if a > 1e-8 * max(hs):
                assert b == pytest.approx(a, rel=1e-6)
