"""``lambdamuscle demo`` (fig3 on the built-in lips) on 2 MPI ranks ends as on one: the final
states gathered on rank 0 (final_state.npz of every displacement dof, once), fig3.json, the
curves and the pictures written by rank 0; the answers those of the 1-rank run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from mpi_script import mpiexec

ARGS = ["-m", "lambdamuscle.cli.main", "demo", "--t-end", "0.01", "--no-progress"]


def _demo(out, ranks: int) -> subprocess.CompletedProcess:
    cmd = [sys.executable, *ARGS, "--out", str(out)]
    if ranks > 1:
        launcher = mpiexec()
        if launcher is None:
            pytest.skip("no mpiexec beside the Python interpreter or on PATH")
        cmd = [launcher, "-n", str(ranks), *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _state(folder):
    """final_state.npz's rows in a fixed order (by coordinates): the order of the dofs
    depends on the partition."""
    s = np.load(folder / "final_state.npz")
    x, u = s["points"], s["displacement"]
    order = np.lexsort(np.round(x, 12).T[::-1])
    return x[order], u[order]


@pytest.mark.mpi
@pytest.mark.slow
def test_demo_on_two_ranks_as_on_one(tmp_path):
    _demo(tmp_path / "one", 1)
    two = _demo(tmp_path / "two", 2)
    assert two.stdout.count("demo: orbicularis oris") == 1  # the summary once, from rank 0
    a = json.loads((tmp_path / "one" / "fig3.json").read_text())
    b = json.loads((tmp_path / "two" / "fig3.json").read_text())
    for key in ("dfm_final_protrusion_m", "hill_final_protrusion_m", "max_shape_distance_m"):
        assert b[key] == pytest.approx(a[key], rel=1e-6, abs=1e-12), key
    for law in ("dfm", "hill"):
        x1, u1 = _state(tmp_path / "one" / law)
        x2, u2 = _state(tmp_path / "two" / law)
        assert x2.shape == x1.shape  # every dof once: owned dofs only, no ghost twice
        np.testing.assert_allclose(x2, x1, atol=1e-12)
        np.testing.assert_allclose(u2, u1, atol=1e-6 * np.abs(u1).max())
        img = iio.imread(tmp_path / "two" / law / "final.png")
        assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 1.0  # not blank
    for name in ("fig3.png", "fig3_shapes.png", "fig3_profile.png"):
        img = iio.imread(tmp_path / "two" / name)
        assert img.ndim == 3 and img.std() > 1.0, name
