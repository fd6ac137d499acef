"""Finite element spaces of the two formulations.

``mixed`` (default): the three-field (u, p, J) Hu-Washizu element, free of volumetric locking
    hexahedron: u in Q1, p and J cell-wise constant (Q1/P0/P0, FEBio's and ANSYS's default)
    tetra10:    u in P2, p and J in continuous P1 (Taylor-Hood type, inf-sup stable)
    tetra:      u in P1 + cubic bubble (MINI), p and J in continuous P1 (inf-sup stable)
``displacement``: u only, of the mesh's geometric degree (locks when nearly incompressible;
    kept as the reference that shows it).
"""

from __future__ import annotations

from dataclasses import dataclass

from lambdamuscle._dolfinx import basix, dolfinx
from lambdamuscle.fem.fe_mesh import FEMesh

FORMULATIONS = ("mixed", "displacement")


@dataclass
class SpaceChoice:
    space: dolfinx.fem.FunctionSpace
    mixed: bool
    quadrature_degree: int
    #: output space for the displacement (Lagrange, geometry degree), for XDMF/VTX
    output_degree: int


def create_spaces(fm: FEMesh, formulation: str = "mixed", quadrature_degree: int | None = None
                  ) -> SpaceChoice:
    if formulation not in FORMULATIONS:
        raise ValueError(
            f"formulation = {formulation!r}: allowed are {', '.join(FORMULATIONS)}"
        )
    cell = fm.mesh.basix_cell()
    name = cell.name  # "hexahedron" | "tetrahedron"
    if fm.cell_type == "hexahedron":
        u_el = basix.ufl.element("Lagrange", name, 1, shape=(3,))
        pj = basix.ufl.element("DG", name, 0)
        qdeg = 2
    elif fm.cell_type == "tetra10":
        u_el = basix.ufl.element("Lagrange", name, 2, shape=(3,))
        pj = basix.ufl.element("Lagrange", name, 1)
        qdeg = 4
    else:
        p1 = basix.ufl.element("Lagrange", name, 1)
        if formulation == "mixed":
            bubble = basix.ufl.element("bubble", name, 4)
            u_el = basix.ufl.blocked_element(basix.ufl.enriched_element([p1, bubble]), shape=(3,))
            qdeg = 4
        else:
            u_el = basix.ufl.element("Lagrange", name, 1, shape=(3,))
            qdeg = 2
        pj = p1
    if quadrature_degree is not None:
        qdeg = int(quadrature_degree)
    if formulation == "mixed":
        W = dolfinx.fem.functionspace(fm.mesh, basix.ufl.mixed_element([u_el, pj, pj]))
        return SpaceChoice(W, True, qdeg, fm.geometry_degree)
    V = dolfinx.fem.functionspace(fm.mesh, u_el)
    return SpaceChoice(V, False, qdeg, fm.geometry_degree)
