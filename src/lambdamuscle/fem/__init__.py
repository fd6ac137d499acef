"""The finite element layer on DOLFINx: mesh conversion, spaces, formulation, boundary
conditions, the solid problem."""
