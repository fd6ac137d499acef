"""SIGINT and SIGTERM during a run: finish the step, save it, stop.

While a run lives, both signals only set a flag (PETSc's own handler, which prints a crash
dump and calls MPI_Abort on SIGTERM, is replaced). After each step the ranks agree on the
flag (a MAX reduction: a signal that reached one rank stops all), and the run writes a
checkpoint of that step, the summary, and stops with the exit code of the signal (130 for
SIGINT, 143 for SIGTERM: 128 + the signal number). A second signal before the step ends
stops at once (KeyboardInterrupt), as a user pressing Ctrl-C twice expects.
"""

from __future__ import annotations

import signal
import threading

from lambdamuscle._dolfinx import MPI

__all__ = ["EXIT_CODES", "StopRequests"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_CODES = {int(signal.SIGINT): 130, int(signal.SIGTERM): 143}


class StopRequests:
    """Context manager: catch SIGINT/SIGTERM (main thread only) and report them per step."""

    def __init__(self, comm=MPI.COMM_WORLD):
        self.comm = comm
        self.signum = 0
        self._old: dict = {}

    def _handler(self, signum, frame) -> None:
        if self.signum:
            raise KeyboardInterrupt
        self.signum = int(signum)

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._old[s] = signal.getsignal(s)
                signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for s, old in self._old.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._old = {}

    def requested(self) -> int:
        """The signal number a rank received (0: none); collective."""
        if self.comm.size == 1:
            return self.signum
        return int(self.comm.allreduce(self.signum, op=MPI.MAX))
