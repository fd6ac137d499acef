"""Output: the XDMF time series read back whole, every step and field, with the readers users
use (meshio's TimeSeriesReader, pyvista / VTK); the input mesh's order and ids, cell sets and
muscles as cell fields, fibre fields only where there are fibres; 1 and 2 ranks write the same
file contents. CSV tables written atomically after each append."""

from __future__ import annotations

import csv
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle import analytic
from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.io import atomic
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.modelfile.outputs import FieldSeries
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import HillParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L = 1e-3
TI = dict(c1=1e3, c2=150.0, c3=300.0, c4=9.0, c5=3e4, lam_max=1.3, kappa=1e7)
STRETCH_PER_STEP = 0.1
FIELDS = ("displacement_m", "J", "fibre_stretch", "fibre_stress_Pa", "von_mises_Pa")
NH = dict(mu=1e3, kappa=1e6)
NODE_IDS = 1000 + 7 * np.arange(12)  # the source file's ids: not index + 1
CELL_IDS = np.array([41, 17])


def _bar():
    md = box_mesh(2 * L, L, L, 2, 1, 1)
    md.node_ids, md.cell_ids = NODE_IDS.copy(), CELL_IDS.copy()
    return md


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    """3 steps of a uniaxial stretch of a 2x1x1 trans-iso bar (fibres along x), written at
    each step; returns (folder, mesh data, per-step records, CSV checks)."""
    out = tmp_path_factory.mktemp("xdmf")
    md = _bar()
    fm = create_fe_mesh(md)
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
    return out, md, records, csv_checks


def read_meshio(path: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """(points, cells, [(t, point_data, cell_data)]) of every step, with meshio."""
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(path)) as r:
        points, blocks = r.read_points_cells()
        steps = []
        for k in range(r.num_steps):
            t, pd, cd = r.read_data(k)
            steps.append((t, pd, {n: v[0] for n, v in cd.items()}))
    assert len(blocks) == 1
    return points, blocks[0].data, steps


def read_pyvista(path: Path) -> list:
    """[(t, grid)] of every step, with pyvista's reader (VTK's XDMF reader)."""
    import pyvista as pv

    reader = pv.get_reader(str(path))
    out = []
    for t in reader.time_values:
        reader.set_active_time_value(t)
        out.append((t, reader.read()))
    return out


def test_meshio_reads_every_step_and_field(series):
    out, md, records, _ = series
    points, cells, steps = read_meshio(out / "run.xdmf")
    assert len(steps) == 3
    np.testing.assert_allclose([t for t, _, _ in steps], [1.0, 2.0, 3.0])
    for (t, pd, cd), rec in zip(steps, records, strict=True):
        assert set(FIELDS) <= set(pd) | set(cd), (sorted(pd), sorted(cd))
        stretch = 1.0 + STRETCH_PER_STEP * t
        ref = analytic.uniaxial("trans-iso-mooney-rivlin", TI, stretch)
        assert cd["J"].shape == (2,)
        np.testing.assert_allclose(cd["J"], rec["J"], rtol=1e-9)
        np.testing.assert_allclose(cd["J"], ref.J, rtol=1e-6)
        np.testing.assert_allclose(cd["fibre_stretch"], stretch, rtol=1e-9)
        # fibres along x: a . sigma a = sigma11; uniaxial: von Mises = |sigma11|
        np.testing.assert_allclose(cd["fibre_stress_Pa"], rec["sigma"][0, 0], rtol=1e-7)
        np.testing.assert_allclose(cd["fibre_stress_Pa"], ref.sigma11, rtol=1e-6)
        np.testing.assert_allclose(cd["von_mises_Pa"], abs(ref.sigma11), rtol=1e-6)
        # nodal displacement: u = (F - I) X for the homogeneous state, at the input nodes
        exact = md.points @ (rec["F"] - np.eye(3)).T
        np.testing.assert_allclose(pd["displacement_m"], exact, atol=1e-9 * L)
    assert steps[0][2]["J"][0] != pytest.approx(steps[2][2]["J"][0], rel=1e-9)


def test_input_order_ids_and_sets(series):
    out, md, _, _ = series
    points, cells, steps = read_meshio(out / "run.xdmf")
    np.testing.assert_array_equal(points, md.points)  # the input's node order
    np.testing.assert_array_equal(cells, md.cells)  # and cell order, VTK node order
    for _, pd, cd in steps:
        np.testing.assert_array_equal(pd["node_id"], NODE_IDS)
        np.testing.assert_array_equal(cd["cell_id"], CELL_IDS)
        np.testing.assert_array_equal(cd["set_all"], [1, 1])
        np.testing.assert_array_equal(cd["region"], [0, 0])
    root = ET.parse(out / "run.xdmf").getroot()
    info = json.loads(next(root.iter("Information")).get("Value"))
    assert info["units"]["displacement_m"] == "m" and info["units"]["von_mises_Pa"] == "Pa"
    assert info["regions"] == ["all"]


def test_pyvista_reads_every_step_and_field_alike(series):
    out, md, _, _ = series
    _, _, steps = read_meshio(out / "run.xdmf")
    grids = read_pyvista(out / "run.xdmf")
    assert len(grids) == 3
    for (t, grid), (tm, pd, cd) in zip(grids, steps, strict=True):
        assert t == pytest.approx(tm)
        assert grid.n_points == 12 and grid.n_cells == 2
        np.testing.assert_array_equal(grid.points, md.points)
        for name, v in pd.items():
            np.testing.assert_array_equal(grid.point_data[name], v, err_msg=name)
        for name, v in cd.items():
            np.testing.assert_array_equal(grid.cell_data[name], v, err_msg=name)


# -------------------------------------------- regions without fibres, muscles, the run output
def _two_regions(comm=MPI.COMM_WORLD, muscle: bool = True):
    """A 3x1x1 bar: cells 0-1 isotropic tissue, cell 2 a Hill muscle along x (at rest, so
    that the state stays homogeneous), stretched 5 % along x. ``muscle=False``: cell 2 is
    trans-iso Mooney-Rivlin instead (no active law)."""
    md = box_mesh(3 * L, L, L, 3, 1, 1)
    md.cell_sets = {"tissue": np.array([0, 1]), "muscle": np.array([2]), "all": np.arange(3)}
    fm = create_fe_mesh(md, comm)
    nh = make_material("neo-hookean", **NH)
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2),
           Dirichlet("xmax", 0, lambda t: 0.05 * t * 3 * L)]
    other = nh if muscle else make_material("trans-iso-mooney-rivlin", **TI)
    muscles = [Muscle("orbicularis oris", "muscle", HillParams(sigma_max=1e4, activation=0.0))]
    pr = SolidProblem(fm, [MaterialRegion("tissue", nh), MaterialRegion("muscle", other)],
                      fibres=(1.0, 0.0, 0.0), dirichlet=bcs, muscles=muscles if muscle else ())
    return md, pr


@pytest.fixture(scope="module")
def muscle_series(tmp_path_factory):
    out = tmp_path_factory.mktemp("muscle")
    md, pr = _two_regions()
    with XdmfSeries(pr, out / "m.xdmf") as xs:
        xs.write(0.0)
        run_steps(pr, StepControl(t_end=1.0, dt=1.0), on_step=lambda r: xs.write(r.time))
    return out, md


def test_fibre_fields_only_on_cells_with_fibres(muscle_series):
    out, _ = muscle_series
    _, _, steps = read_meshio(out / "m.xdmf")
    assert len(steps) == 2
    for _, _, cd in steps:
        for name in ("fibre_stretch", "fibre_stress_Pa"):
            assert np.all(np.isnan(cd[name][:2])), name  # isotropic tissue: no fibres
            assert np.isfinite(cd[name][2]), name
        assert np.all(np.isfinite(cd["J"])) and np.all(np.isfinite(cd["von_mises_Pa"]))
    assert steps[1][2]["fibre_stretch"][2] == pytest.approx(1.05, rel=1e-6)
    ref = analytic.uniaxial("neo-hookean", NH, 1.05)
    assert steps[1][2]["fibre_stress_Pa"][2] == pytest.approx(ref.sigma11, rel=1e-6)


def test_cell_sets_and_muscles_as_cell_fields(muscle_series):
    out, _ = muscle_series
    for _, _, cd in read_meshio(out / "m.xdmf")[2]:
        np.testing.assert_array_equal(cd["set_tissue"], [1, 1, 0])
        np.testing.assert_array_equal(cd["set_muscle"], [0, 0, 1])
        np.testing.assert_array_equal(cd["muscle_orbicularis_oris"], [0, 0, 1])
        np.testing.assert_array_equal(cd["region"], [0, 0, 1])
    info = json.loads(next(ET.parse(out / "m.xdmf").getroot().iter("Information"))
                      .get("Value"))
    assert info["muscles"] == ["orbicularis oris"] and info["regions"] == ["tissue", "muscle"]
    # VTK reads the NaN cells too
    grid = read_pyvista(out / "m.xdmf")[-1][1]
    assert np.isnan(grid.cell_data["fibre_stretch"][:2]).all()


def test_run_snapshots_and_series_read_whole(tmp_path):
    """The model-file run's output: every fields/step_*.xdmf and displacement.xdmf."""
    md, pr = _two_regions()
    fs = FieldSeries(pr, tmp_path, None)
    fs.write(0, 0.0)
    run_steps(pr, StepControl(t_end=1.0, dt=0.5, grow=1.0),
              on_step=lambda r: fs.write(r.step, r.time))
    snaps = sorted((tmp_path / "fields").glob("step_*.xdmf"))
    assert [p.name for p in snaps] == ["step_000000.xdmf", "step_000001.xdmf",
                                       "step_000002.xdmf"]
    _, _, series = read_meshio(tmp_path / "displacement.xdmf")
    np.testing.assert_allclose([t for t, _, _ in series], [0.0, 0.5, 1.0])
    for snap, (t, pd, cd) in zip(snaps, series, strict=True):
        points, cells, one = read_meshio(snap)
        np.testing.assert_array_equal(points, md.points)
        assert len(one) == 1 and one[0][0] == t
        for name, v in pd.items():
            np.testing.assert_array_equal(one[0][1][name], v)
        for name, v in cd.items():
            np.testing.assert_array_equal(one[0][2][name], v)
        (tp, grid), = read_pyvista(snap)
        np.testing.assert_array_equal(grid.point_data["displacement_m"], pd["displacement_m"])
    grids = read_pyvista(tmp_path / "displacement.xdmf")
    assert len(grids) == 3
    ux = series[-1][1]["displacement_m"][:, 0]
    np.testing.assert_allclose(grids[-1][1].point_data["displacement_m"][:, 0], ux)
    assert ux.max() == pytest.approx(0.05 * 3 * L, rel=1e-9)


def _write_two_regions(out: Path, comm) -> None:
    # on 2 ranks one rank may hold none of the muscle's cells
    _, pr = _two_regions(comm, muscle=True)
    with XdmfSeries(pr, out / "m.xdmf") as xs:
        run_steps(pr, StepControl(t_end=1.0, dt=1.0), on_step=lambda r: xs.write(r.time))


@pytest.mark.mpi
def test_two_ranks_write_what_one_rank_writes(tmp_path):
    from mpi_script import run_on_ranks  # tests/ (not on the path when this runs as a script)

    one = tmp_path / "one"
    one.mkdir()
    _write_two_regions(one, MPI.COMM_SELF)
    res = run_on_ranks(__file__, 2, tmp_path / "two.json")
    two = Path(res["out"])
    p1, c1, s1 = read_meshio(one / "m.xdmf")
    p2, c2, s2 = read_meshio(two / "m.xdmf")
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(c1, c2)
    (_, pd1, cd1), = s1
    (_, pd2, cd2), = s2
    assert sorted(pd1) == sorted(pd2) and sorted(cd1) == sorted(cd2)
    for name in pd1:
        np.testing.assert_allclose(pd2[name], pd1[name], rtol=1e-9, atol=1e-15)
    for name in cd1:
        np.testing.assert_allclose(cd2[name], cd1[name], rtol=1e-8, atol=1e-9)


def test_badin_face_keeps_the_ansys_numbering(tmp_path):
    """On the Badin face the file's node 292 (the upper lip point) and its element ids come
    out as in the ANSYS files, with the ring as the muscle and fibres only on the ring."""
    from lambdamuscle.experiments.protrusion import ProtrusionSettings, protrusion_simulation
    from lambdamuscle.models.face_setup import badin_setup
    from shared_data import require_badin

    setup = badin_setup(require_badin())
    sim, _ = protrusion_simulation(setup, ProtrusionSettings(model="hill", teeth="none"))
    pr = sim.problem
    with XdmfSeries(pr, tmp_path / "face.xdmf") as xs:
        xs.write(0.0)
    points, cells, ((_, pd, cd),) = read_meshio(tmp_path / "face.xdmf")
    md = setup.mesh
    np.testing.assert_array_equal(pd["node_id"], md.node_ids)
    np.testing.assert_array_equal(cd["cell_id"], md.cell_ids)
    i = int(np.flatnonzero(pd["node_id"] == 292)[0])
    np.testing.assert_allclose(points[i], [0.0373560401, 0.0, 0.101623566], atol=1e-12)
    assert i == setup.upper_lip_node
    ring = cd["muscle_orbicularis_oris"] == 1
    assert ring.sum() == len(md.cell_sets[setup.muscle_set]) > 0
    np.testing.assert_array_equal(np.flatnonzero(ring), md.cell_sets[setup.muscle_set])
    assert np.all(np.isnan(cd["fibre_stretch"][~ring]))
    np.testing.assert_allclose(cd["fibre_stretch"][ring], 1.0, rtol=1e-12)
    np.testing.assert_array_equal(pd["displacement_m"], 0.0)


# ------------------------------------------------------------------------------ CSV tables
def test_csv_complete_after_each_append_without_temporary_files(series):
    out, _, records, checks = series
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


if __name__ == "__main__":
    out = Path(sys.argv[1]).with_suffix("")
    if MPI.COMM_WORLD.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    MPI.COMM_WORLD.Barrier()
    _write_two_regions(out, MPI.COMM_WORLD)
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps({"out": str(out)}))
