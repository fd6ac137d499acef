"""Runs: outputs written as the run goes and never half-written, a SIGKILLed run resumed from
its checkpoint ending in the uninterrupted run's state, the report of a step that fails at
dt_min, resume errors, and checkpoints per MPI rank."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
from modelfile_helpers import BASE, edit

from lambdamuscle.io.checkpoint import latest_checkpoint, read_checkpoint
from lambdamuscle.modelfile import load_model, run_model
from shared_data import REPO

LIPS_DFM = REPO / "examples" / "lips_protrusion_dfm.toml"
SETTINGS = ["--set", "analysis.t_end=0.12", "--set", "output.checkpoint_every=4",
            "--set", "output.xdmf_every=6", "--no-progress"]
STEPS = 24


def _cmd(*argv) -> list[str]:
    return [sys.executable, "-m", "lambdamuscle.cli.run_cmd", *map(str, argv)]


def _env() -> dict:
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")


def check_outputs(out: Path, finished: bool = True) -> list[list[str]]:
    """Every output file complete: the CSV rows, the XDMF series and the HDF5 data it names,
    the checkpoint that latest.json names; after a finished run no temporary files either
    (a killed one may leave the temporary of an atomic write). Returns the CSV rows."""
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows and all(len(r) == len(rows[0]) for r in rows)
    steps = [int(r[0]) for r in rows[1:]]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)
    for r in rows[1:]:
        assert all(np.isfinite(float(v)) for v in r)
    series = out / "displacement.xdmf"
    if series.exists():
        root = ET.parse(series).getroot()
        items = [d for d in root.iter("DataItem") if d.get("Format") == "HDF"]
        assert items
        for d in items:
            fname, dset = d.text.strip().split(":")
            with h5py.File(out / fname, "r") as h5:
                shape = tuple(int(n) for n in d.get("Dimensions").split())
                assert h5[dset].shape == shape, (fname, dset)
    info = latest_checkpoint(out / "checkpoints")
    if info is not None:
        for f in info["files"]:
            assert (out / "checkpoints" / f).stat().st_size > 0
        if info["ranks"] == 1:
            read_checkpoint(out / "checkpoints")
    if finished:
        assert not list(out.glob(".*.tmp")) and not list((out / "checkpoints").glob(".*.tmp"))
        assert not list((out / "fields").glob(".partial/*"))
    return rows


def test_sigkill_then_resume_ends_in_the_same_state(tmp_path):
    full, killed = tmp_path / "full", tmp_path / "killed"
    proc = subprocess.run(_cmd(LIPS_DFM, *SETTINGS, "--out", full), capture_output=True,
                          text=True, env=_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr

    p = subprocess.Popen(_cmd(LIPS_DFM, *SETTINGS, "--out", killed), env=_env(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while not (killed / "checkpoints" / "latest.json").exists():
        assert p.poll() is None, "the run ended before its first checkpoint"
        assert time.monotonic() - t0 < 240
        time.sleep(0.005)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=60)
    p.stderr.close()
    assert p.returncode == -signal.SIGKILL
    rows = check_outputs(killed, finished=False)  # what the killed run left is readable
    at_kill = int(latest_checkpoint(killed / "checkpoints")["step"])
    assert at_kill < STEPS and int(rows[-1][0]) < STEPS

    proc = subprocess.run(_cmd(LIPS_DFM, *SETTINGS, "--resume", killed), capture_output=True,
                          text=True, env=_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    a, b = read_checkpoint(full / "checkpoints"), read_checkpoint(killed / "checkpoints")
    assert a.step == b.step == STEPS and a.time == b.time == pytest.approx(0.12)
    wa, wb = a.state[0], b.state[0]
    rel = np.abs(wa - wb).max() / np.abs(wa).max()
    print(f"SIGKILL at step {at_kill}: max relative difference of the final state {rel:.3e}")
    assert rel <= 1e-8
    muscle_a, dyn_a = a.state[1]
    muscle_b, dyn_b = b.state[1]
    for x, y in zip(dyn_a[:3], dyn_b[:3], strict=True):  # u_n, v_n, a_n
        np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-8 * np.abs(x).max())
    np.testing.assert_allclose(muscle_b["law"]["history"]["values"],
                               muscle_a["law"]["history"]["values"],
                               rtol=1e-8)
    rows_full, rows_resumed = check_outputs(full), check_outputs(killed)
    assert len(rows_full) == len(rows_resumed) == STEPS + 2
    np.testing.assert_allclose(np.array(rows_resumed[1:], float), np.array(rows_full[1:], float),
                               rtol=1e-8, atol=1e-15)
    snaps = sorted(p.name for p in (killed / "fields").glob("*.xdmf"))
    assert snaps == sorted(p.name for p in (full / "fields").glob("*.xdmf"))


FAILING = edit(edit(edit(BASE, "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n",
                         "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n\n"
                         "[[boundary]]\ntype = \"displacement\"\nnode_set = \"tip\"\n"
                         "component = \"x\"\nvalue = [[0, 0], [1, -6e-3]]\n"),
                    "type = \"dynamic\"\nt_end = 0.02\ndt = 0.005",
                    "type = \"quasi-static\"\nt_end = 1.0\ndt = 0.1\ndt_min = 0.02"),
               "[output]\nxdmf_every = 0", "[output]\nxdmf_every = 3\ncheckpoint_every = 2")
FAILING = edit(FAILING, "delay = 0.01", "delay = 0.0")


def test_failed_step_reports_and_keeps_the_results(runner):
    """Compressing a bar to beyond zero length: a step fails at dt_min; the report names the
    time, step, residuals, worst cells and what to try; the outputs up to the last converged
    step stay valid."""
    p = runner.write(FAILING)
    rc, _, err = runner.run(p, "--no-progress")
    assert rc == 3, err
    assert "Traceback" not in err
    out = runner.tmp / "out" / "model"
    rep = (out / "failure.txt").read_text()
    assert rep.strip() in err
    for fragment in ("failed at the minimum step size dt = ", "residual history",
                     "cells with the worst Jacobian", "cell index ", "min J = ",
                     "results up to the last converged step", "what to try"):
        assert fragment in rep, fragment
    import json
    data = json.loads((out / "failure.json").read_text())
    last = data["last_converged"]
    assert data["failed_step"] == last["step"] + 1 and data["time"] == last["time"]
    assert len(data["residual_history"]) >= 2 and len(data["worst_cells"]) == 4
    assert {c["cell_index"] for c in data["worst_cells"]} <= set(range(4))
    rows = check_outputs(out)
    assert int(rows[-1][0]) == last["step"] and float(rows[-1][1]) == pytest.approx(last["time"])
    ck = read_checkpoint(out / "checkpoints")
    assert ck.step == last["step"]
    snaps = sorted(f.name for f in (out / "fields").glob("*.xdmf"))
    assert snaps[-1] == f"step_{last['step']:06d}.xdmf"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["steps"] == last["step"]


def test_resume_errors(runner):
    p = runner.write(BASE)
    rc, _, err = runner.run(p, "--resume", runner.tmp / "nowhere")
    assert rc == 1 and "--resume = " in err and "no such folder" in err
    (runner.tmp / "empty").mkdir()
    rc, _, err = runner.run(p, "--resume", runner.tmp / "empty")
    assert rc == 1 and "no checkpoint in" in err
    rc, _, err = runner.run(p, "--no-progress", "--out", "o", "--set",
                            "output.checkpoint_every=2")
    assert rc == 0, err
    other = runner.write(edit(BASE, "sigma_max = 1.0e4", "sigma_max = 2.0e4"), "other.toml")
    rc, _, err = runner.run(other, "--resume", "o")
    assert rc == 1 and "written for a different model" in err
    rc, _, err = runner.run(p, "--resume", "o", "--out", "x")
    assert rc == 1 and "do not give --out too" in err


def test_resume_extends_the_end_time(runner):
    """A finished run continues to a later t_end (solver controls may change on resume) and
    matches a run straight to it."""
    p = runner.write(edit(BASE, "[output]\nxdmf_every = 0", "[output]\nxdmf_every = 2\n"
                          "checkpoint_every = 2"))
    assert runner.run(p, "--no-progress", "--out", "a")[0] == 0
    assert runner.run(p, "--no-progress", "--out", "b", "--set", "analysis.t_end=0.01")[0] == 0
    rc, _, err = runner.run(p, "--no-progress", "--resume", "b")
    assert rc == 0, err
    wa = read_checkpoint(runner.tmp / "a" / "checkpoints").state[0]
    wb = read_checkpoint(runner.tmp / "b" / "checkpoints").state[0]
    np.testing.assert_allclose(wb, wa, rtol=1e-10, atol=1e-14 * np.abs(wa).max())
    assert check_outputs(runner.tmp / "a") == check_outputs(runner.tmp / "b")


def test_fresh_run_clears_old_checkpoints(tmp_path):
    """--overwrite: the earlier run's checkpoints go (they were in its manifest)."""
    (tmp_path / "m.toml").write_text(BASE)
    model = load_model(tmp_path / "m.toml", ["output.checkpoint_every=1"])
    run_model(model, out=tmp_path / "o", progress=False)
    model = load_model(tmp_path / "m.toml", ["analysis.t_end=0.005"])
    res = run_model(model, out=tmp_path / "o", progress=False, overwrite=True)
    assert res.steps == 1 and not (tmp_path / "o" / "checkpoints").exists()
    assert len(check_outputs(tmp_path / "o")) == 3


def _mpiexec() -> str | None:
    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else shutil.which("mpiexec")


@pytest.mark.mpi
def test_two_ranks_checkpoint_per_rank_and_resume(tmp_path):
    """2 ranks: one checkpoint file per rank; the run resumed (on 2 ranks) to a later t_end
    matches a serial run straight to it."""
    mpi = _mpiexec()
    if mpi is None:
        pytest.skip("no mpiexec")
    model = tmp_path / "m.toml"
    model.write_text(edit(edit(BASE, "nx = 4", "nx = 8"), "[output]\nxdmf_every = 0",
                          "[output]\nxdmf_every = 2\ncheckpoint_every = 2"))

    def run(*argv):
        proc = subprocess.run([mpi, "-n", "2", *_cmd(model, "--no-progress", *argv)],
                              capture_output=True, text=True, env=_env(), timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]

    run("--out", tmp_path / "b", "--set", "analysis.t_end=0.01")
    names = sorted(f.name for f in (tmp_path / "b" / "checkpoints").glob("*.npz"))
    assert names == ["ckpt_000002.rank0of2.npz", "ckpt_000002.rank1of2.npz"]
    run("--resume", tmp_path / "b")
    assert latest_checkpoint(tmp_path / "b" / "checkpoints")["step"] == 4
    run_model(load_model(model), out=tmp_path / "a", progress=False)
    ra, rb = check_outputs(tmp_path / "a"), check_outputs(tmp_path / "b")
    np.testing.assert_allclose(np.array(rb[1:], float), np.array(ra[1:], float), rtol=1e-9,
                               atol=1e-15)
