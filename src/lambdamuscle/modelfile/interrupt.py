"""SIGINT and SIGTERM during a run: finish the step, save it, stop.

While a run lives, both signals only set a flag (PETSc's own handler, which prints a crash
dump and calls MPI_Abort(59) on SIGTERM, is never installed: ``lambdamuscle._dolfinx``
initialises PETSc with ``-no_signal_handler``). After each step the ranks agree on the
flag (a MAX reduction: a signal that reached one rank stops all), and the run writes a
checkpoint of that step, the summary, and stops with the exit code of the signal (130 for
SIGINT, 143 for SIGTERM: 128 + the signal number). A second signal before the step ends
stops at once, as a user pressing Ctrl-C twice expects:

- on one rank by KeyboardInterrupt;
- on several ranks by ``MPI_Abort`` with that exit code, for all ranks at once. A
  KeyboardInterrupt on one rank would let it leave while the others wait in a collective
  call (a reduction, the factorisation) that it never joins: both then spin at 100 % CPU,
  MPICH's busy wait, until killed.

On several ranks, the same signal again within :data:`REPEAT_S` seconds of the first is
taken as the same request: ``mpiexec`` forwards a signal to every rank, and a rank may get
it directly as well (a terminal's Ctrl-C reaches the whole process group; a job scheduler
or ``kill`` may signal every process). After a run stopped by a signal, the handler stays
for the rest of the process on several ranks (the caller's collective post-processing, e.g.
a gesture's gathered final state, must not be cut short on one rank by a late copy of the
signal); a later, distinct signal stops all ranks at once as above. Once the process exits
(``atexit``), both signals are ignored: a late copy landing while the interpreter and MPI
finalise would otherwise kill the rank by the signal, and the run's exit code 143 / 130
would become the signal's.
"""

from __future__ import annotations

import atexit
import signal
import sys
import threading
import time

from lambdamuscle._dolfinx import MPI

__all__ = ["EXIT_CODES", "REPEAT_S", "StopRequests"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_CODES = {int(signal.SIGINT): 130, int(signal.SIGTERM): 143}
#: on several ranks: seconds within which the same signal again is the same request
REPEAT_S = 2.0


def _ignore_at_exit() -> None:
    for s in SIGNALS:
        signal.signal(s, signal.SIG_IGN)


_AT_EXIT: list = []


class StopRequests:
    """Context manager: catch SIGINT/SIGTERM (main thread only) and report them per step."""

    def __init__(self, comm=MPI.COMM_WORLD, repeat_s: float = REPEAT_S):
        self.comm = comm
        self.signum = 0
        self.repeat_s = float(repeat_s)
        self._at = 0.0  # time.monotonic() of the first signal
        self.agreed = 0  # the signal the ranks agreed to stop on (requested())
        self._old: dict = {}

    def _handler(self, signum, frame) -> None:
        now = time.monotonic()
        if not self.signum:
            self.signum, self._at = int(signum), now
            return
        if self.comm.size > 1 and int(signum) == self.signum and \
                now - self._at < self.repeat_s:
            return  # the same request again (forwarded by mpiexec and sent directly)
        self._stop_now(int(signum))

    def _stop_now(self, signum: int) -> None:
        """A second request: stop now; on several ranks all of them (MPI_Abort)."""
        if self.comm.size == 1:
            raise KeyboardInterrupt
        code = EXIT_CODES.get(signum, 130)
        try:
            name = signal.Signals(signum).name
        except ValueError:
            name = f"signal {signum}"
        sys.stderr.write(f"lambdamuscle: rank {self.comm.rank}: a second {name} before the "
                         f"step ended: stopping every rank now (exit {code})\n")
        sys.stderr.flush()
        # let mpiexec forward the line before the abort tears the ranks down (MPICH's
        # proxies drop what they have not yet forwarded: the message was lost ~1 run in 10)
        time.sleep(0.2)
        self.comm.Abort(code)

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._old[s] = signal.getsignal(s)
                signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if (self.signum or self.agreed) and self.comm.size > 1:
            self._old = {}  # keep catching: see the module docstring
            if not _AT_EXIT and threading.current_thread() is threading.main_thread():
                _AT_EXIT.append(atexit.register(_ignore_at_exit))
            return
        for s, old in self._old.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._old = {}

    def requested(self) -> int:
        """The signal number a rank received (0: none); collective."""
        if self.comm.size == 1:
            self.agreed = self.signum
        else:
            self.agreed = int(self.comm.allreduce(self.signum, op=MPI.MAX))
        return self.agreed
