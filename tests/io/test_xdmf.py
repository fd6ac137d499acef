"""Output: the XDMF time series (XML structure and HDF5 values) and CSV tables written
atomically after each append."""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from lambdamuscle import analytic
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.io import atomic
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L = 1e-3
TI = dict(c1=1e3, c2=150.0, c3=300.0, c4=9.0, c5=3e4, lam_max=1.3, kappa=1e7)
STRETCH_PER_STEP = 0.1
FIELDS = ("displacement", "J", "fibre_stretch", "fibre_stress", "von_mises")


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    """3 steps of a uniaxial stretch of a 2x1x1 trans-iso bar (fibres along x), written at
    each step; returns (folder, per-step records)."""
    out = tmp_path_factory.mktemp("xdmf")
    fm = create_fe_mesh(box_mesh(2 * L, L, L, 2, 1, 1))
    lx = 2 * L
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
           Dirichlet("xmax", 0, lambda t: STRETCH_PER_STEP * t * lx)]
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("trans-iso-mooney-rivlin", **TI))],
                      fibres=(1.0, 0.0, 0.0), dirichlet=bcs,
                      newton=NewtonOptions(rtol=1e-12, atol=1e-20))
    V0 = pr.reference_volume()
    records = []
    csv_table = CsvTable(out / "curve.csv", ["time", "J", "P11"])
    csv_checks = []

    with XdmfSeries(pr, out / "run.xdmf") as xs:
        def on_step(rec):
            xs.write(rec.time)
            J = pr.integrate(lambda tag, kin, p: kin.J) / V0
            records.append(dict(time=rec.time, J=J, F=pr.average_deformation_gradient(),
                                sigma=pr.average_cauchy()))
            csv_table.append([rec.time, J, float(pr.average_first_piola()[0, 0])])
            csv_checks.append(((out / "curve.csv").read_text(),
                               sorted(p.name for p in out.iterdir())))

        run_steps(pr, StepControl(t_end=3.0, dt=1.0, grow=1.0), on_step=on_step)
    return out, records, csv_checks


def _collections(root):
    dom = root.find("Domain")
    assert dom is not None
    return {g.get("Name"): g for g in dom.findall("Grid")
            if g.get("GridType") == "Collection" and g.get("CollectionType") == "Temporal"}


def _h5_path(item_text: str) -> tuple[str, str]:
    file, _, dataset = item_text.strip().partition(":")
    return file, dataset


def test_xdmf_has_three_steps_of_every_field(series):
    out, records, _ = series
    assert len(records) == 3
    root = ET.parse(out / "run.xdmf").getroot()
    assert root.tag == "Xdmf"
    cols = _collections(root)
    assert set(FIELDS) <= set(cols), sorted(cols)
    for name in FIELDS:
        steps = cols[name].findall("Grid")
        assert len(steps) == 3, name
        times = [float(g.find("Time").get("Value")) for g in steps]
        np.testing.assert_allclose(times, [1.0, 2.0, 3.0])
        for g in steps:
            att = g.find("Attribute")
            assert att.get("Name") == name
            assert att.get("Center") == ("Node" if name == "displacement" else "Cell")
            file, _ = _h5_path(att.find("DataItem").text)
            assert file == "run.h5"
    # the mesh itself: 2 hexahedra
    mesh = [g for g in root.find("Domain").findall("Grid") if g.get("GridType") == "Uniform"]
    assert mesh and mesh[0].find("Topology").get("NumberOfElements") == "2"


def _h5_series(out: Path, name: str) -> list[np.ndarray]:
    root = ET.parse(out / "run.xdmf").getroot()
    steps = _collections(root)[name].findall("Grid")
    vals = []
    with h5py.File(out / "run.h5", "r") as h5:
        for g in steps:
            _, ds = _h5_path(g.find("Attribute").find("DataItem").text)
            vals.append(np.asarray(h5[ds]))
    return vals


def test_hdf5_values_match_the_problem(series):
    out, records, _ = series
    J = _h5_series(out, "J")
    lam_f = _h5_series(out, "fibre_stretch")
    s_f = _h5_series(out, "fibre_stress")
    vm = _h5_series(out, "von_mises")
    u = _h5_series(out, "displacement")
    for k, rec in enumerate(records):
        stretch = 1.0 + STRETCH_PER_STEP * rec["time"]
        ref = analytic.uniaxial("trans-iso-mooney-rivlin", TI, stretch)
        assert J[k].shape == (2, 1)
        np.testing.assert_allclose(J[k].ravel(), rec["J"], rtol=1e-9)
        np.testing.assert_allclose(J[k].ravel(), ref.J, rtol=1e-6)
        np.testing.assert_allclose(lam_f[k].ravel(), stretch, rtol=1e-9)
        # fibres along x: a . sigma a = sigma11; uniaxial: von Mises = |sigma11|
        np.testing.assert_allclose(s_f[k].ravel(), rec["sigma"][0, 0], rtol=1e-7)
        np.testing.assert_allclose(s_f[k].ravel(), ref.sigma11, rtol=1e-6)
        np.testing.assert_allclose(vm[k].ravel(), abs(ref.sigma11), rtol=1e-6)
        # nodal displacement: u = (F - I) X for the homogeneous state
        with h5py.File(out / "run.h5", "r") as h5:
            X = np.asarray(h5["/Mesh/mesh/geometry"])
        exact = (X @ (rec["F"] - np.eye(3)).T)
        np.testing.assert_allclose(u[k], exact, atol=1e-9 * L)
    assert J[0][0, 0] != pytest.approx(J[2][0, 0], rel=1e-9)  # the steps differ


def test_csv_complete_after_each_append_without_temporary_files(series):
    out, records, checks = series
    assert len(checks) == 3
    for k, (text, names) in enumerate(checks, start=1):
        rows = list(csv.reader(text.splitlines()))
        assert rows[0] == ["time", "J", "P11"]
        assert len(rows) == k + 1
        assert all(len(r) == 3 for r in rows)
        assert text.endswith("\n")
        assert float(rows[-1][0]) == pytest.approx(records[k - 1]["time"])
        assert float(rows[-1][1]) == pytest.approx(records[k - 1]["J"], rel=1e-11)
        assert not [n for n in names if n.endswith(".tmp") or n.startswith(".curve")], names
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_csv_table_rows_and_bad_row(tmp_path):
    path = tmp_path / "sub" / "t.csv"
    t = CsvTable(path, ["a", "b"])
    t.append([1.0, 2.5])
    t.append([3, "x"])
    assert path.read_text() == "a,b\n1,2.5\n3,x\n"
    with pytest.raises(ValueError, match="row of 3 values for 2 columns"):
        t.append([1.0, 2.0, 3.0])
    assert path.read_text() == "a,b\n1,2.5\n3,x\n"
    t.append([0.1 + 0.2, 1e-300], flush=False)
    assert path.read_text() == "a,b\n1,2.5\n3,x\n"  # not flushed yet
    t.flush()
    last = path.read_text().splitlines()[-1].split(",")
    assert float(last[0]) == pytest.approx(0.3, rel=1e-12) and float(last[1]) == 1e-300
    assert sorted(p.name for p in path.parent.iterdir()) == ["t.csv"]


def test_csv_table_without_path_writes_nothing(tmp_path):
    t = CsvTable(None, ["a"])
    t.append([1.0])
    assert t.text() == "a\n1\n"
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "t.csv"
    t = CsvTable(path, ["a"])
    t.append([1.0])

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        t.append([2.0])
    assert path.read_text() == "a\n1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
