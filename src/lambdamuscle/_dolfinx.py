# ruff: noqa: I001  (import order matters here)
"""Import DOLFINx safely (and initialise PETSc without its signal handler).

The PyPI wheel of DOLFINx (``dolfinx-solver-real``) needs ``mpi4py.MPI`` to load its MPI
library before any compiled binding; ``dolfinx_solver`` does that ordering (and works even
when SciPy or other extension modules were imported before). Every module of this package
imports DOLFINx through here.
"""

import sys  # noqa: E402

import dolfinx_solver  # noqa: F401  (must come first: orders mpi4py.MPI ahead of the bindings)
import mpi4py.MPI as MPI  # noqa: E402
import petsc4py  # noqa: E402

if "petsc4py.PETSc" not in sys.modules:
    # PETSc without its signal handler: it would turn a SIGTERM or SIGINT that arrives while
    # PETSc initialises (before a run's own handler, modelfile/interrupt.py, is in place)
    # into a crash dump and MPI_Abort(59). Python's handlers stay: the command line's
    # SIGTERM handler (cli/main.py) exits 143, Ctrl-C 130. PETSC_OPTIONS still applies.
    petsc4py.init(["-no_signal_handler"])  # petsc4py puts the program's name first
import basix  # noqa: E402
import basix.ufl  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import dolfinx.mesh  # noqa: E402
import ufl  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["MPI", "PETSc", "basix", "dolfinx", "ufl"]
