# ruff: noqa: I001  (import order matters here)
"""Import DOLFINx safely.

The PyPI wheel of DOLFINx (``dolfinx-solver-real``) needs ``mpi4py.MPI`` to load its MPI
library before any compiled binding; ``dolfinx_solver`` does that ordering (and works even
when SciPy or other extension modules were imported before). Every module of this package
imports DOLFINx through here.
"""

import dolfinx_solver  # noqa: F401  (must come first: orders mpi4py.MPI ahead of the bindings)
import mpi4py.MPI as MPI  # noqa: E402
import basix  # noqa: E402
import basix.ufl  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import dolfinx.mesh  # noqa: E402
import ufl  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["MPI", "PETSc", "basix", "dolfinx", "ufl"]
