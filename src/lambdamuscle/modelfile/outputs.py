"""Results written as a run goes, never half-written:

- ``results.csv``: step, time, dt, Newton iterations and the probes (node-set mean
  displacements ``NAME_ux..``, reaction forces ``NAME_Rx..``), rewritten atomically;
- ``fields/step_NNNNNN.xdmf`` + ``.h5``: the fields of one output step, written in
  ``fields/.partial/`` and renamed into place when complete;
- ``displacement.xdmf``: a time series over those snapshots (for ParaView), rewritten
  atomically after each snapshot.

A resumed run drops the rows and snapshots after its checkpoint and carries on.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI, dolfinx
from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.fields import FieldSampler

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
            kind = "u" if p.type == "displacement" else "R"
            cols += [f"{p.name}_{kind}{c}" for c in "xyz"]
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
    BASE = ["step", "time", "dt", "iterations", "residual_N", "update_m", "energy_J"]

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
        self.comm.Barrier()
        self.sampler.update()
        tmp = self.partial / f"{name}.xdmf"
        with dolfinx.io.XDMFFile(self.comm, str(tmp), "w") as f:
            f.write_mesh(self.problem.mesh)
            for fn in self.sampler.functions():
                f.write_function(fn, t)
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
        """One temporal collection of grids, each with the snapshot's topology, geometry and
        attributes (HDF5 paths made relative to the series file)."""
        root = ET.Element("Xdmf", {"Version": "3.0"})
        domain = ET.SubElement(root, "Domain")
        coll = ET.SubElement(domain, "Grid", {"Name": "results", "GridType": "Collection",
                                              "CollectionType": "Temporal"})
        for step, t, path in sorted(self.snapshots):
            parts = _snapshot_parts(path)
            if parts is None:
                continue
            grid = ET.SubElement(coll, "Grid", {"Name": f"step_{step:06d}",
                                                "GridType": "Uniform"})
            ET.SubElement(grid, "Time", {"Value": repr(float(t))})
            for el in parts:
                for item in el.iter("DataItem"):
                    if item.get("Format") == "HDF" and item.text:
                        item.text = f"fields/{item.text.strip()}"
                grid.append(el)
        ET.indent(root)
        text = '<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n' + \
            ET.tostring(root, encoding="unicode") + "\n"
        atomic_write_text(self.series, text)


def _snapshot_time(path: Path) -> float | None:
    try:
        for el in ET.parse(path).iter("Time"):
            return float(el.get("Value"))
    except (ET.ParseError, OSError, TypeError, ValueError):
        return None
    return None


def _snapshot_parts(path: Path) -> list | None:
    """Topology, Geometry (of the mesh grid) and every Attribute of a DOLFINx XDMF file."""
    try:
        tree = ET.parse(path)
    except (ET.ParseError, OSError):
        return None
    dom = tree.getroot().find("Domain")
    if dom is None:
        return None
    mesh = next((g for g in dom.findall("Grid") if g.get("GridType") == "Uniform"), None)
    if mesh is None:
        return None
    parts = [el for el in mesh if el.tag in ("Topology", "Geometry")]
    parts += list(dom.iter("Attribute"))
    return parts
