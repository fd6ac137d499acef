"""One run per output folder, results never overwritten silently, --overwrite removing only
what the package wrote, SIGTERM / SIGINT stopping with the last step saved (1 and 2 ranks),
and a step that cannot be solved ending with report, summary and checkpoint."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from modelfile_helpers import BASE, edit
from test_modelfile_runner import check_outputs

from lambdamuscle.io.checkpoint import read_checkpoint
from lambdamuscle.io.run_folder import LOCK, MANIFEST, RunFolder
from lambdamuscle.modelfile import load_model, run_model
from lambdamuscle.modelfile.errors import ModelFileError
from mpi_script import mpiexec

#: the base model, longer (many short steps): a run that lives long enough to be signalled
LONG = edit(edit(edit(BASE, "t_end = 0.02\ndt = 0.005", "t_end = 2.0\ndt = 0.005"),
                 "[output]\nxdmf_every = 0", "[output]\nxdmf_every = 0\ncheckpoint_every = 100"),
            "sigma_max = 1.0e4", "sigma_max = 1.0e3")


def _cmd(*argv) -> list[str]:
    return [sys.executable, "-m", "lambdamuscle.cli.run_cmd", *map(str, argv)]


def _env() -> dict:
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")


def test_a_folder_with_results_is_refused_and_overwrite_removes_only_ours(runner):
    p = runner.write(BASE)
    assert runner.run(p, "--no-progress", "--out", "o")[0] == 0
    out = runner.tmp / "o"
    before = (out / "results.csv").read_bytes()
    rc, _, err = runner.run(p, "--no-progress", "--out", "o")
    assert rc == 1 and "--out = \"o\"" in err and "not empty" in err and "--overwrite" in err
    assert (out / "results.csv").read_bytes() == before  # nothing touched
    (out / "notes.txt").write_text("mine")
    (out / "fields").mkdir()
    (out / "fields" / "keep.dat").write_text("mine too")
    rc, _, err = runner.run(p, "--no-progress", "--out", "o", "--overwrite", "--set",
                            "analysis.t_end=0.01")
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "fields" / "keep.dat").read_text() == "mine too"
    rows = check_outputs(out)
    assert len(rows) == 4  # header, step 0 and the 2 steps of the second run only
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert "notes.txt" not in files and "results.csv" in files
    assert not (out / LOCK).exists()


def test_a_result_not_in_the_manifest_is_never_removed(runner):
    """A results.csv of unknown origin (no manifest entry) stops --overwrite."""
    p = runner.write(BASE)
    out = runner.tmp / "o"
    out.mkdir()
    (out / "results.csv").write_text("someone else's\n")
    rc, _, err = runner.run(p, "--no-progress", "--out", "o", "--overwrite")
    assert rc == 1 and "did not record writing" in err
    assert (out / "results.csv").read_text() == "someone else's\n"


def test_a_live_lock_names_its_holder_and_a_stale_one_is_taken_over(runner):
    p = runner.write(BASE)
    out = runner.tmp / "o"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / LOCK).write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(),
                                            "started": time.time(), "command": "other run"}))
        rc, _, err = runner.run(p, "--no-progress", "--out", "o")
        assert rc == 1 and f"pid {holder.pid}" in err and "in use by another run" in err
        assert not (out / "results.csv").exists()
    finally:
        holder.kill()
        holder.wait()
    rc, _, err = runner.run(p, "--no-progress", "--out", "o")  # the holder is gone now
    assert rc == 0, err
    assert "took over the lock of a run that is gone" in err
    assert not (out / LOCK).exists()


def test_two_runs_started_together_get_one_folder(tmp_path):
    """Only one of two simultaneous runs into one folder runs; the other stops with exit 1."""
    model = tmp_path / "m.toml"
    model.write_text(BASE)
    procs = [subprocess.Popen(_cmd(model, "--no-progress", "--out", tmp_path / "o"),
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              env=_env()) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for p in procs:
        p.stderr.close()
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 1], results
    err = next(e for rc, e in results if rc == 1)
    assert "in use by another run" in err or "not empty" in err
    check_outputs(tmp_path / "o")


def test_run_folder_manifest_paths_stay_inside(tmp_path):
    rf = RunFolder(tmp_path / "o")
    rf.acquire("test")
    (tmp_path / "outside.txt").write_text("x")
    rf.add("a.txt", "../outside.txt", str(tmp_path / "o" / "b.txt"), "/etc/passwd")
    (tmp_path / "o" / "a.txt").write_text("1")
    (tmp_path / "o" / "b.txt").write_text("2")
    assert rf.load_manifest() == {"a.txt", "b.txt"}
    # a manifest edited to point outside is ignored for those entries
    (tmp_path / "o" / MANIFEST).write_text(json.dumps({"files": ["../outside.txt", "a.txt"]}))
    assert rf.remove_written() == ["a.txt"]
    assert (tmp_path / "outside.txt").exists() and (tmp_path / "o" / "b.txt").exists()
    rf.release()
    assert not (tmp_path / "o" / LOCK).exists()


def _wait_for_steps(out: Path, proc, steps: int, limit: float = 240) -> None:
    t0 = time.monotonic()
    while True:
        assert proc.poll() is None, "the run ended before it was signalled"
        assert time.monotonic() - t0 < limit
        try:
            rows = (out / "results.csv").read_text().splitlines()
        except FileNotFoundError:
            rows = []
        if len(rows) > steps + 1:
            return
        time.sleep(0.05)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_with_the_last_step_saved(tmp_path, sig, code):
    """SIGTERM and SIGINT: exit 143 / 130, no traceback or PETSc dump, a checkpoint of the
    last step (also between the checkpoint_every steps), the summary, and a resume that
    ends where an uninterrupted run ends."""
    model = tmp_path / "m.toml"
    model.write_text(LONG)
    out = tmp_path / "o"
    proc = subprocess.Popen(_cmd(model, "--no-progress", "--out", out, "--set",
                                 "analysis.t_end=0.5"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=_env())
    _wait_for_steps(out, proc, 5)
    proc.send_signal(sig)
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    proc.stderr.close()
    assert rc == code, err
    assert "Traceback" not in err and "PETSC ERROR" not in err and "MPI_Abort" not in err
    assert f"stopped by {signal.Signals(sig).name}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == signal.Signals(sig).name
    ck = read_checkpoint(out / "checkpoints")
    rows = check_outputs(out)
    assert ck.step == summary["steps"] == int(rows[-1][0]) >= 5
    assert not (out / LOCK).exists()
    if sig == signal.SIGTERM:
        rc, _ = subprocess.run(_cmd(model, "--no-progress", "--resume", out, "--set",
                                    "analysis.t_end=0.5"), capture_output=True, text=True,
                               env=_env(), timeout=300).returncode, None
        assert rc == 0
        full = tmp_path / "full"
        run_model(load_model(model, ["analysis.t_end=0.5"]), out=full, progress=False)
        a, b = read_checkpoint(full / "checkpoints"), read_checkpoint(out / "checkpoints")
        assert a.step == b.step
        np.testing.assert_allclose(b.state[0], a.state[0], rtol=1e-8,
                                   atol=1e-8 * np.abs(a.state[0]).max())


@pytest.mark.mpi
def test_sigterm_on_two_ranks(tmp_path):
    """mpiexec -n 2: SIGTERM to the launcher stops both ranks after a common step, with
    one checkpoint file per rank, the summary and exit code 143."""
    mpi = mpiexec()
    if mpi is None:
        pytest.skip("no mpiexec")
    model = tmp_path / "m.toml"
    model.write_text(edit(LONG, "nx = 4", "nx = 8"))
    out = tmp_path / "o"
    proc = subprocess.Popen([mpi, "-n", "2", *_cmd(model, "--no-progress", "--out", out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=_env())
    _wait_for_steps(out, proc, 5)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    proc.stderr.close()
    assert rc == 143, err[-3000:]
    assert "Traceback" not in err and "PETSC ERROR" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["ranks"] == 2
    names = sorted(f.name for f in (out / "checkpoints").glob("*.npz"))
    step = summary["steps"]
    assert f"ckpt_{step:06d}.rank0of2.npz" in names and f"ckpt_{step:06d}.rank1of2.npz" in names


CRUSH = edit(edit(BASE, "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n",
                  "[[boundary]]\ntype = \"fixed\"\nnode_set = \"wall\"\n\n"
                  "[[boundary]]\ntype = \"displacement\"\nnode_set = \"tip\"\n"
                  "component = \"x\"\nvalue = [[0, 0], [1, -8e-3]]\n"),
             "type = \"dynamic\"\nt_end = 0.02\ndt = 0.005",
             "type = \"quasi-static\"\nt_end = 1.0\ndt = 0.25\ndt_min = 0.01")
CRUSH = edit(CRUSH, "delay = 0.01", "delay = 0.0")


def test_could_not_solve_keeps_a_checkpoint_without_checkpoint_every(runner):
    """Crushing the 4 mm bar by 8 mm: exit 3, the report says what was seen (det F range),
    summary.json says failed, and the last converged step is checkpointed although
    checkpoint_every = 0."""
    p = runner.write(CRUSH)
    rc, _, err = runner.run(p, "--no-progress", "--out", "o")
    assert rc == 3, err
    assert "Traceback" not in err
    out = runner.tmp / "o"
    rep = json.loads((out / "failure.json").read_text())
    assert len(rep["det_F_range"]) == 2
    assert "det F over all cells" in (out / "failure.txt").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    ck = read_checkpoint(out / "checkpoints")
    assert ck.step == rep["last_converged"]["step"] == summary["steps"]


def test_resume_refuses_a_damaged_step_size(runner, tmp_path):
    p = runner.write(BASE)
    assert runner.run(p, "--no-progress", "--out", "o", "--set",
                      "output.checkpoint_every=2")[0] == 0
    import lambdamuscle.io.checkpoint as ckm
    ck_dir = tmp_path / "o" / "checkpoints"
    ck = read_checkpoint(ck_dir)
    ckm.write_checkpoint(ck_dir, ck.step, ck.time, ck.state, dict(ck.meta, dt_next=-5.0))
    model = load_model(p)
    with pytest.raises(ModelFileError, match="dt_next = -5.0"):
        run_model(model, resume=tmp_path / "o", progress=False)
