"""Signals on two ranks never leave one rank alone in a collective call (which spun both
at 100 % CPU until killed): a signal that reaches a rank twice (mpiexec forwards it, and
``kill`` or a terminal may send it directly too) still stops the run after the step with
its checkpoint, summary and exit code 143; a distinct second signal stops every rank at
once (MPI_Abort with the signal's exit code).

Run as a script (``mpiexec -n 2 python FILE REPEAT_S GAP``), rank 0 signals itself twice,
GAP seconds apart, while rank 1 waits in the collective ``requested()``."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve()


def _ranks(proc, marker: str) -> list[int]:
    import psutil

    found = []
    for p in psutil.Process(proc.pid).children(recursive=True):
        try:
            if marker in " ".join(p.cmdline()):
                found.append(p.pid)
        except psutil.Error:
            continue
    return sorted(found)


def _wait(proc, timeout: float) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        import psutil

        for p in psutil.Process(proc.pid).children(recursive=True):
            p.kill()
        proc.kill()
        proc.wait()
        pytest.fail(f"the ranks did not stop within {timeout} s (spinning)")


@pytest.mark.mpi
def test_a_signal_sent_twice_to_one_rank_stops_after_the_step(tmp_path):
    from modelfile_helpers import edit
    from test_modelfile_run_folder import LONG, _cmd, _env, _wait_for_steps

    from mpi_script import mpiexec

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
    ranks = _ranks(proc, "lambdamuscle.cli.run_cmd")
    assert len(ranks) == 2, ranks
    os.kill(ranks[0], signal.SIGTERM)
    time.sleep(0.05)
    # the rank may already have saved its step and left (a fast step): then nothing is
    # left to receive the copy, and the run must still have stopped as asked
    with contextlib.suppress(ProcessLookupError):
        os.kill(ranks[0], signal.SIGTERM)
    rc = _wait(proc, 120)
    err = proc.stderr.read()
    proc.stderr.close()
    assert rc == 143, err[-3000:]
    assert "Traceback" not in err and "PETSC ERROR" not in err
    assert "stopped by SIGTERM" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    step = summary["steps"]
    names = {f.name for f in (out / "checkpoints").glob("*.npz")}
    assert {f"ckpt_{step:06d}.rank0of2.npz", f"ckpt_{step:06d}.rank1of2.npz"} <= names


@pytest.mark.mpi
@pytest.mark.parametrize("repeat_s, gap, aborted", [(30.0, 0.3, False), (0.2, 1.0, True)])
def test_a_second_signal_on_two_ranks(repeat_s, gap, aborted):
    """Within repeat_s: the same request (both ranks agree on SIGTERM and exit 143 on
    their own); later: MPI_Abort(143) of both ranks, not one rank leaving alone."""
    from mpi_script import mpiexec

    mpi = mpiexec()
    if mpi is None:
        pytest.skip("no mpiexec")
    proc = subprocess.Popen([mpi, "-n", "2", sys.executable, str(HERE), str(repeat_s),
                             str(gap)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    rc = _wait(proc, 120)
    out, err = proc.stdout.read(), proc.stderr.read()
    proc.stdout.close()
    proc.stderr.close()
    assert rc == 143, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert ("stopping every rank now (exit 143)" in err) == aborted, err[-3000:]
    assert (out.count("agreed 15") == 2) != aborted, out


if __name__ == "__main__":
    from lambdamuscle._dolfinx import MPI
    from lambdamuscle.modelfile.interrupt import StopRequests

    comm = MPI.COMM_WORLD
    with StopRequests(comm, repeat_s=float(sys.argv[1])) as stop:
        if comm.rank == 0:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(float(sys.argv[2]))
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)  # the handler runs here
        agreed = stop.requested()
    print(f"rank {comm.rank} agreed {agreed}", flush=True)
    sys.exit(143 if agreed else 0)
