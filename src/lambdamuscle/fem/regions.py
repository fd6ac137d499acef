"""Material regions: a law on a named cell set, and the cell tags that tell each cell its
region (every cell exactly one)."""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np

from lambdamuscle._dolfinx import MPI, dolfinx
from lambdamuscle.fem.fe_mesh import FEMesh
from lambdamuscle.materials.base import UncoupledMaterial


class ModelError(ValueError):
    """The model is inconsistent: missing fibres, uncovered cells, unknown sets."""


@dataclass
class MaterialRegion:
    """A law on a named cell set of the mesh."""

    cell_set: str
    material: UncoupledMaterial


def tag_cells(fm: FEMesh, regions: list[MaterialRegion]):
    """(cell tags, cells per region): tag t on the local cells of ``regions[t]``.

    Raises :class:`ModelError` for an unknown or empty set, a cell in two regions, or a cell
    in none."""
    n = fm.num_local_cells
    owner = np.full(n, -1, dtype=np.int32)
    for tag, region in enumerate(regions):
        if region.cell_set not in fm.cell_sets:
            close = difflib.get_close_matches(region.cell_set, list(fm.cell_sets), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ModelError(
                f"material {region.material.name!r} is on unknown cell set "
                f"{region.cell_set!r}{hint}; known: {', '.join(sorted(fm.cell_sets))}"
            )
        cells = fm.cell_sets[region.cell_set]
        total = fm.comm.allreduce(len(cells), op=MPI.SUM)
        if total == 0:
            raise ModelError(f"material {region.material.name!r}: cell set "
                             f"{region.cell_set!r} is empty")
        clash = cells[owner[cells] >= 0]
        if len(clash):
            other_tag = owner[clash[0]]
            other = regions[other_tag].cell_set
            shared = int(np.sum(owner[clash] == other_tag))
            raise ModelError(
                f"cell sets {other!r} and {region.cell_set!r} both carry a material "
                f"({shared} cells in both); each cell takes exactly one material"
            )
        owner[cells] = tag
    missing = int(fm.comm.allreduce(int(np.sum(owner < 0)), op=MPI.SUM))
    if missing:
        raise ModelError(f"{missing} cells have no material; every cell needs one "
                         "(add a region on the remaining cells)")
    mesh = fm.mesh
    cells = np.arange(n, dtype=np.int32)
    tags = dolfinx.mesh.meshtags(mesh, mesh.topology.dim, cells, owner)
    region_cells = [np.flatnonzero(owner == t).astype(np.int32) for t in range(len(regions))]
    return tags, region_cells
