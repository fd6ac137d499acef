"""Import DOLFINx safely.

The PyPI wheel of DOLFINx loads ``libmpi.so.12`` through ``mpi4py``: ``mpi4py.MPI`` has to be
imported before ``dolfinx``. Every module of this package imports DOLFINx through here.
"""

import mpi4py.MPI as MPI  # noqa: F401  (must come first)
import basix  # noqa: E402
import basix.ufl  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import dolfinx.mesh  # noqa: E402
import ufl  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["MPI", "PETSc", "basix", "dolfinx", "ufl"]
