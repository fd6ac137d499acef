"""A SIGTERM before a run's own handler is in place: while PETSc initialises and while the
command line loads its subcommands."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=ENV, timeout=120)


def test_petsc_is_initialised_without_its_signal_handler():
    # PETSc's handler turns a SIGTERM into a crash dump and MPI_Abort(59); without it the
    # process ends by the signal, as any process that has not asked for it
    out = _python("import os, signal\n"
                  "import lambdamuscle._dolfinx\n"
                  "from petsc4py import PETSc\n"
                  "assert PETSc.Options().hasName('no_signal_handler')\n"
                  "os.kill(os.getpid(), signal.SIGTERM)\n")
    assert out.returncode == -signal.SIGTERM, (out.returncode, out.stderr)
    assert "PETSC ERROR" not in out.stderr


def test_no_unused_petsc_option_warning():
    out = _python("import lambdamuscle._dolfinx\n")
    assert out.returncode == 0, out.stderr
    assert "WARNING" not in out.stdout + out.stderr


def test_sigterm_while_the_subcommands_load_exits_143():
    out = _python("import os, signal\n"
                  "from lambdamuscle.cli import main as m\n"
                  "load = m.build_parser\n"
                  "def build():\n"
                  "    os.kill(os.getpid(), signal.SIGTERM)\n"
                  "    return load()\n"
                  "m.build_parser = build\n"
                  "raise SystemExit(m.main(['run', '--help']))\n")
    assert out.returncode == 143, (out.returncode, out.stderr)
    assert "terminated (SIGTERM)" in out.stderr
    assert "Traceback" not in out.stderr
