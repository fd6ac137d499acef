"""Decisions taken on all ranks alike.

On several MPI ranks every branch that is followed by a collective operation (an assembly
with ghost updates, a factorisation, a reduction) must go the same way on every rank, or
the ranks wait for each other forever. A flag seen on one rank only (a PETSc error raised
there, a singular cell block among its cells, a non-finite value in its part of a vector)
is first reduced:

    any_rank(flag) = OR_r flag_r,   all_ranks(flag) = AND_r flag_r

(one ``MPI_Allreduce`` of one integer; nothing on one rank or without a communicator).
"""

from __future__ import annotations

from lambdamuscle._dolfinx import MPI

__all__ = ["all_ranks", "any_rank", "min_over_ranks"]


def _mpi(comm):
    """An mpi4py communicator from an mpi4py or a petsc4py one (None: one rank)."""
    return comm.tompi4py() if hasattr(comm, "tompi4py") else comm


def any_rank(comm, flag: bool) -> bool:
    """True on every rank when ``flag`` is true on at least one (collective)."""
    comm = _mpi(comm)
    if comm is None or comm.size == 1:
        return bool(flag)
    return bool(comm.allreduce(int(bool(flag)), op=MPI.MAX))


def all_ranks(comm, flag: bool) -> bool:
    """True on every rank when ``flag`` is true on all of them (collective)."""
    return not any_rank(comm, not flag)


def min_over_ranks(comm, value: int) -> int:
    """The smallest of the ranks' integers, on every rank (collective): e.g. a failure code
    (negative) seen on one rank becomes every rank's."""
    comm = _mpi(comm)
    if comm is None or comm.size == 1:
        return int(value)
    return int(comm.allreduce(int(value), op=MPI.MIN))
