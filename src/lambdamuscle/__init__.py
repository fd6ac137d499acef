"""lambdamuscle: 3D finite element muscle mechanics on DOLFINx.

The Distributed Feldman (lambda) Model and a Hill-type active stress in parallel with nearly
incompressible, transversely isotropic hyperelastic tissue, solved with a large-deformation
implicit finite element method (DOLFINx / PETSc). SI units throughout.
"""

__version__ = "0.1.0"
