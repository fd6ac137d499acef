"""XDMF 3 time series (HDF5 heavy data) that ParaView, meshio and pyvista read whole.

One temporal collection of uniform grids; each grid names the mesh (shared datasets) and
every field of its time, so every reader sees every field at every step (DOLFINx's own
``XDMFFile`` writes one collection per function, of which meshio reads only the last and
VTK's reader crashes on). The mesh keeps the input file's node and cell order and ids
(:mod:`lambdamuscle.io.output_mesh`). Fields, with their units in the name:

    displacement_m      (point) u, m
    J                   (cell)  det F
    von_mises_Pa        (cell)  sqrt(3/2 dev(sigma) : dev(sigma)), Pa
    fibre_stretch       (cell)  |F a0|; NaN on cells without fibres
    fibre_stress_Pa     (cell)  a . sigma a, Pa; NaN on cells without fibres
    contact_gap_m       (point) with contact pairs: the normal gap g_N of each contact
                        surface node, m (< 0: penetration; 0 elsewhere)
    contact_pressure_Pa (point) with contact pairs: eps <-g_N>, Pa (lambdamuscle.fem.contact)
    node_id, cell_id, region, set_NAME, muscle_NAME   (static, see output_mesh)

The XML is rewritten atomically after each step, so a running or killed job's file is
always whole; heavy data is appended to the HDF5 file, opened only while writing.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np

from lambdamuscle.fem.contact import contact_output_fields
from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.fields import FieldSampler
from lambdamuscle.io.output_mesh import OutputMesh

#: sampler field -> (name in the files, unit)
FIELDS = {"displacement": ("displacement_m", "m"), "J": ("J", "1"),
          "von_mises": ("von_mises_Pa", "Pa"), "fibre_stretch": ("fibre_stretch", "1"),
          "fibre_stress": ("fibre_stress_Pa", "Pa"),
          "contact_gap": ("contact_gap_m", "m"), "contact_pressure": ("contact_pressure_Pa", "Pa")}
STATIC_UNITS = {"node_id": "id", "cell_id": "id", "region": "index"}


def sample(layout: OutputMesh, sampler: FieldSampler) -> dict[str, tuple[str, np.ndarray]]:
    """The sampler's fields in input order: file name -> (centre, values) (rank 0; empty
    dict elsewhere). Collective."""
    sampler.update()
    out = {FIELDS["displacement"][0]: ("Node", layout.displacement(sampler))}
    for name in sampler.cell_fields:
        out[FIELDS[name][0]] = ("Cell", layout.cell_values(sampler, name))
    for name, values in contact_output_fields(sampler.problem, layout.points).items():
        out[name] = ("Node", values)
    return out if layout.comm.rank == 0 else {}


def write_mesh_h5(h5: h5py.File, layout: OutputMesh, group: str = "mesh") -> None:
    g = h5.require_group(group)
    g.create_dataset("geometry", data=np.asarray(layout.points, dtype=np.float64))
    g.create_dataset("topology", data=np.asarray(layout.cells, dtype=np.int64))
    g.create_dataset("node_id", data=np.asarray(layout.node_ids, dtype=np.int64))
    for name, dtype in layout.cell_field_types.items():
        g.create_dataset(name, data=np.asarray(layout.cell_fields[name], dtype=dtype))


def write_fields_h5(h5: h5py.File, group: str, fields: dict) -> None:
    g = h5.require_group(group)
    for name, (_, vals) in fields.items():
        if name in g:
            del g[name]
        g.create_dataset(name, data=vals)


def _item(parent: ET.Element, h5name: str, path: str, shape: tuple, dtype) -> None:
    dtype = np.dtype(dtype)
    number = {"f": "Float", "i": "Int", "u": "UInt"}[dtype.kind]
    ET.SubElement(parent, "DataItem", {
        "Dimensions": " ".join(str(int(n)) for n in shape), "NumberType": number,
        "Precision": str(dtype.itemsize), "Format": "HDF"}).text = f"{h5name}:{path}"


def _attribute(grid: ET.Element, name: str, centre: str, h5name: str, path: str,
               shape: tuple, dtype) -> None:
    kind_name = "Vector" if len(shape) == 2 and shape[1] == 3 else "Scalar"
    att = ET.SubElement(grid, "Attribute", {"Name": name, "AttributeType": kind_name,
                                            "Center": centre})
    _item(att, h5name, path, shape, dtype)


def grid_element(layout: OutputMesh, t: float, name: str, mesh_h5: str, fields_h5: str,
                 fields_group: str, fields: Iterable[tuple[str, str, tuple, str]],
                 mesh_group: str = "mesh") -> ET.Element:
    """One uniform grid at time t: the mesh in ``mesh_h5:/mesh_group``, the static fields
    and ``fields`` ((name, centre, shape, dtype)) in ``fields_h5:/fields_group``."""
    grid = ET.Element("Grid", {"Name": name, "GridType": "Uniform"})
    ET.SubElement(grid, "Time", {"Value": repr(float(t))})
    n, m = layout.num_nodes, layout.num_cells
    topo = ET.SubElement(grid, "Topology", {"TopologyType": layout.topology_type,
                                            "NumberOfElements": str(m)})
    _item(topo, mesh_h5, f"/{mesh_group}/topology", (m, layout.nodes_per_cell), np.int64)
    geom = ET.SubElement(grid, "Geometry", {"GeometryType": "XYZ"})
    _item(geom, mesh_h5, f"/{mesh_group}/geometry", (n, 3), np.float64)
    for fname, centre, shape, dtype in fields:
        _attribute(grid, fname, centre, fields_h5, f"/{fields_group}/{fname}", shape, dtype)
    _attribute(grid, "node_id", "Node", mesh_h5, f"/{mesh_group}/node_id", (n,), np.int64)
    for sname, dtype in layout.cell_field_types.items():
        _attribute(grid, sname, "Cell", mesh_h5, f"/{mesh_group}/{sname}", (m,), dtype)
    return grid


def field_specs(fields: dict) -> list[tuple[str, str, tuple, str]]:
    return [(n, c, v.shape, v.dtype) for n, (c, v) in fields.items()]


def series_document(grids: list[ET.Element], layout: OutputMesh) -> str:
    """The XDMF text of a temporal collection of ``grids``, with the units and the region
    and muscle names in an Information element of the domain."""
    root = ET.Element("Xdmf", {"Version": "3.0"})
    domain = ET.SubElement(root, "Domain")
    coll = ET.SubElement(domain, "Grid", {"Name": "results", "GridType": "Collection",
                                          "CollectionType": "Temporal"})
    coll.extend(grids)
    info = {"units": {n: u for n, u in FIELDS.values()} | STATIC_UNITS,
            "regions": layout.region_names, "muscles": layout.muscle_names,
            "fibre fields": "NaN on cells without fibres"}
    ET.SubElement(domain, "Information", {"Name": "lambdamuscle", "Value": json.dumps(info)})
    ET.indent(root)
    return ('<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


class XdmfSeries:
    """The fields of a problem at each written time: ``path`` (.xdmf) and its .h5."""

    def __init__(self, problem, path: str | Path):
        self.path = Path(path)
        self.h5_path = self.path.with_suffix(".h5")
        self.sampler = FieldSampler(problem)
        self.layout = OutputMesh(problem, self.sampler)
        self.comm = problem.mesh.comm
        self.grids: list[ET.Element] = []
        if self.comm.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with h5py.File(self.h5_path, "w") as h5:
                write_mesh_h5(h5, self.layout)

    def write(self, t: float) -> None:
        fields = sample(self.layout, self.sampler)
        if self.comm.rank != 0:
            return
        k = len(self.grids)
        group = f"step_{k:06d}"
        with h5py.File(self.h5_path, "a") as h5:
            write_fields_h5(h5, group, fields)
        h5name = self.h5_path.name
        self.grids.append(grid_element(self.layout, t, group, h5name, h5name, group,
                                       field_specs(fields)))
        atomic_write_text(self.path, series_document(self.grids, self.layout))

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
