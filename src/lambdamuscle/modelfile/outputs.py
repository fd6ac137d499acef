"""Results written as a run goes, never half-written:

- ``results.csv``: step, time_s, dt_s, Newton iterations and the probes (node-set mean
  displacements ``NAME_ux_m..``, reaction forces ``NAME_Rx_N..``), SI units named in the
  columns, rewritten atomically;
- ``fields/step_NNNNNN.xdmf`` + ``.h5``: the mesh (input node and cell order, ids, cell
  sets, muscles) and the fields of one output step (:mod:`lambdamuscle.io.xdmf`), written in
  ``fields/.partial/`` and renamed into place when complete;
- ``displacement.xdmf``: a time series over those snapshots, rewritten atomically after
  each snapshot; ParaView, ``meshio.xdmf.TimeSeriesReader`` and ``pyvista.get_reader``
  read every field of every step of it (and of each snapshot).

A resumed run drops the rows and snapshots after its checkpoint and carries on.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.fields import FieldSampler
from lambdamuscle.io.output_mesh import OutputMesh
from lambdamuscle.io.xdmf import (
    field_specs,
    grid_element,
    sample,
    series_document,
    write_fields_h5,
    write_mesh_h5,
)

__all__ = ["FieldSeries", "Probes", "ResultsTable"]

_SNAP = re.compile(r"^step_(\d+)\.xdmf$")


class Probes:
    """Mean displacement over a node set, or its reaction force, per component."""

    def __init__(self, problem, specs):
        self.problem = problem
        self.items = []
        n_owned = problem.W.dofmap.index_map.size_local * problem.W.dofmap.index_map_bs
        for p in specs:
            if p.type == "displacement":
                dofs = []
                for i in range(3):
                    wd, _, _, _ = problem.locate_component_dofs(p.node_set, i)
                    dofs.append(wd[wd < n_owned])
                self.items.append((p, dofs))
            else:
                self.items.append((p, None))

    def columns(self) -> list[str]:
        cols = []
        for p, _ in self.items:
            kind, unit = ("u", "m") if p.type == "displacement" else ("R", "N")
            cols += [f"{p.name}_{kind}{c}_{unit}" for c in "xyz"]
        return cols

    def values(self) -> list[float]:
        comm = self.problem.mesh.comm
        arr = self.problem.w.x.array
        out: list[float] = []
        for p, dofs in self.items:
            if dofs is None:
                out += [float(v) for v in self.problem.reaction_force(p.node_set)]
            else:
                local = np.array([[arr[d].sum(), len(d)] for d in dofs], dtype=float)
                tot = comm.allreduce(local, op=MPI.SUM)
                out += [float(s / max(n, 1.0)) for s, n in tot]
        return out


class ResultsTable:
    """results.csv, written by rank 0 (atomically, after each row)."""

    #: residual_N, update_m, energy_J: the step's last Newton iteration (free residual norm,
    #: max |du| of its update, |du . R| of its update)
    BASE = ["step", "time_s", "dt_s", "iterations", "residual_N", "update_m", "energy_J"]

    def __init__(self, path: Path, probe_columns: list[str], comm, resume_step: int | None):
        self.comm = comm
        cols = self.BASE + probe_columns
        self.table = CsvTable(path if comm.rank == 0 else None, cols)
        if resume_step is not None and path.is_file():
            with open(path, newline="") as f:
                rows = list(csv.reader(f))
            if rows and rows[0] == cols:
                for r in rows[1:]:
                    try:
                        row = [int(r[0]), *(float(v) for v in r[1:])]
                    except (ValueError, IndexError):
                        continue
                    if len(row) == len(cols) and row[0] <= resume_step:
                        self.table.rows.append(row)

    def append(self, row: list, flush: bool = True) -> None:
        self.table.append(row, flush=flush and self.comm.rank == 0)

    def flush(self) -> None:
        if self.comm.rank == 0:
            self.table.flush()


class FieldSeries:
    """XDMF snapshots of the problem's fields and the series file over them."""

    def __init__(self, problem, out: Path, resume_step: int | None):
        self.problem = problem
        self.comm = problem.mesh.comm
        self.out = out
        self.folder = out / "fields"
        self.partial = self.folder / ".partial"
        self.series = out / "displacement.xdmf"
        self.sampler = FieldSampler(problem)
        self.layout = OutputMesh(problem, self.sampler)
        self.snapshots: list[tuple[int, float, Path]] = []
        if self.comm.rank == 0:
            self.folder.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(self.partial, ignore_errors=True)
            for f in sorted(self.folder.iterdir()):
                m = _SNAP.match(f.name)
                if not m:
                    continue
                step = int(m.group(1))
                if resume_step is None or step > resume_step:
                    f.unlink()
                    f.with_suffix(".h5").unlink(missing_ok=True)
                else:
                    t = _snapshot_time(f)
                    if t is not None and f.with_suffix(".h5").is_file():
                        self.snapshots.append((step, t, f))
            self._write_series()
        self.comm.Barrier()

    def write(self, step: int, t: float) -> None:
        name = f"step_{step:06d}"
        if self.comm.rank == 0:
            self.partial.mkdir(parents=True, exist_ok=True)
        fields = sample(self.layout, self.sampler)
        tmp = self.partial / f"{name}.xdmf"
        if self.comm.rank == 0:
            with h5py.File(tmp.with_suffix(".h5"), "w") as h5:
                write_mesh_h5(h5, self.layout)
                write_fields_h5(h5, "fields", fields)
            h5name = f"{name}.h5"
            grid = grid_element(self.layout, t, name, h5name, h5name, "fields",
                                field_specs(fields))
            atomic_write_text(tmp, series_document([grid], self.layout))
        self.comm.Barrier()
        if self.comm.rank == 0:
            final = self.folder / f"{name}.xdmf"
            os.replace(tmp.with_suffix(".h5"), final.with_suffix(".h5"))
            os.replace(tmp, final)
            self.snapshots = [s for s in self.snapshots if s[0] != step]
            self.snapshots.append((step, float(t), final))
            self._write_series()
        self.comm.Barrier()

    def _write_series(self) -> None:
        """One temporal collection of the snapshots' grids (HDF5 paths made relative to the
        series file)."""
        grids = []
        for step, t, path in sorted(self.snapshots):
            grid = _snapshot_grid(path)
            if grid is None:
                continue
            grid.set("Name", f"step_{step:06d}")
            for el in grid.iter("Time"):
                el.set("Value", repr(float(t)))
            for item in grid.iter("DataItem"):
                if item.get("Format") == "HDF" and item.text:
                    item.text = f"fields/{item.text.strip()}"
            grids.append(grid)
        atomic_write_text(self.series, series_document(grids, self.layout))


def _snapshot_time(path: Path) -> float | None:
    try:
        for el in ET.parse(path).iter("Time"):
            return float(el.get("Value"))
    except (ET.ParseError, OSError, TypeError, ValueError):
        return None
    return None


def _snapshot_grid(path: Path) -> ET.Element | None:
    """The (first) uniform grid of a snapshot file: mesh, time and every field."""
    try:
        tree = ET.parse(path)
    except (ET.ParseError, OSError):
        return None
    return next((g for g in tree.getroot().iter("Grid") if g.get("GridType") == "Uniform"),
                None)
