"""The Badin face mesh (8720 nodes, 6342 hexahedra of which 318 are wedges written as
degenerate hexahedra) inside DOLFINx: volumes cell by cell against NumPy, and a small passive
Mooney-Rivlin solve with the cut edge fixed (about 5 s of solving on 2 cores).

The DOLFINx work runs in a subprocess (this file run as a script): a failure inside DOLFINx's
C++ (e.g. on the degenerate cells) then fails the test instead of aborting the whole pytest
session.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

STEM = "badinface_oop_csa_midsagittal"
RHO, G = 1040.0, 9.81
GRAVITY_FRACTION = 0.2  # a fifth of gravity: small sag, a few Newton iterations


# ------------------------------------------------------------------ worker (subprocess side)


def _read_face(data: Path):
    from lambdamuscle.mesh import node_set_from_ids, read_ansys, read_id_list

    md = read_ansys(data / f"{STEM}.node", data / f"{STEM}.elem", scale=1.0)
    node_set_from_ids(md, read_id_list(data / "edge_nodes.nodenum"), name="edge")
    return md


def _worker_volume(data: Path) -> dict:
    from lambdamuscle._dolfinx import dolfinx, ufl
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.mesh import cell_volumes

    md = _read_face(data)
    fm = create_fe_mesh(md)
    dx = ufl.dx(domain=fm.mesh, metadata={"quadrature_degree": 2})
    total = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * dx))
    V0 = dolfinx.fem.functionspace(fm.mesh, ("DG", 0))
    vec = dolfinx.fem.assemble_vector(dolfinx.fem.form(ufl.TestFunction(V0) * dx))
    n = fm.num_local_cells
    per_cell = np.zeros(md.num_cells)
    per_cell[fm.original_cell_index[:n]] = vec.array[V0.dofmap.list[:n, 0]]
    ref = cell_volumes(md.points, md.cells, md.cell_type)
    return {"total": float(total), "total_ref": float(ref.sum()), "per_cell": per_cell.tolist(),
            "per_cell_ref": ref.tolist(), "num_cells": int(n)}


def _worker_solve(data: Path) -> dict:
    import time

    from lambdamuscle.fem.boundary import NodalForce, fixed
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
    from lambdamuscle.materials import make_material
    from lambdamuscle.mesh import cell_volumes

    md = _read_face(data)
    volume = float(cell_volumes(md.points, md.cells, md.cell_type).sum())
    md.cell_sets["all"] = np.arange(md.num_cells)
    md.node_sets["every"] = np.arange(md.num_nodes)
    weight = RHO * G * GRAVITY_FRACTION * volume  # N
    per_node = weight / md.num_nodes
    fm = create_fe_mesh(md)
    tissue = make_material("mooney-rivlin", c10=2500.0, c20=1175.0, kappa=1e6)
    pr = SolidProblem(fm, [MaterialRegion("all", tissue)], formulation="mixed",
                      dirichlet=fixed("edge"),
                      loads=[NodalForce("every", (0.0, 0.0, -per_node))])
    t0 = time.perf_counter()
    res = pr.solve()
    wall = time.perf_counter() - t0
    u = pr.u.x.array.reshape(-1, 3)
    F = pr.average_deformation_gradient()
    return {"converged": bool(res.converged), "reason": res.reason,
            "iterations": int(res.iterations), "residuals": [float(r) for r in res.residual_norms],
            "weight": weight, "reaction_edge": pr.reaction_force("edge").tolist(),
            "u_min_z": float(u[:, 2].min()), "u_max_abs": float(np.abs(u).max()),
            "J_mean": float(np.linalg.det(F)), "wall": wall}


def _worker_two_wedges() -> dict:
    """Two wedges (VTK hexahedra with nodes 2 = 3 and 6 = 7) sharing a real quadrilateral
    face; their collapsed faces are the same line a-b."""
    from lambdamuscle._dolfinx import dolfinx, ufl
    from lambdamuscle.fem.fe_mesh import create_fe_mesh
    from lambdamuscle.mesh.meshdata import MeshData

    a, b, c, d = [0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 0, 1]
    e, f, g, h = [0.5, 1, 0], [0.5, 1, 1], [0.5, -1, 0], [0.5, -1, 1]
    pts = np.array([a, b, c, d, e, f, g, h], dtype=float)
    cells = np.array([[2, 4, 0, 0, 3, 5, 1, 1], [6, 2, 0, 0, 7, 3, 1, 1]])
    vols = []
    for _ in range(3):
        fm = create_fe_mesh(MeshData(points=pts, cells=cells, cell_type="hexahedron"))
        vols.append(dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * ufl.dx(domain=fm.mesh))))
    return {"volumes": [float(v) for v in vols]}


def _run_worker(*args: str, timeout: float = 300.0) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONFAULTHANDLER="1")
    proc = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True,
                          timeout=timeout, env=env)
    assert proc.returncode == 0, (
        f"worker {args[0]!r} exited with {proc.returncode} (negative: killed by signal "
        f"{-proc.returncode}); stderr tail:\n{proc.stderr[-2500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------ tests


def _badin() -> Path:
    from shared_data import require_badin

    return require_badin()


def test_two_wedges_sharing_a_collapsed_edge_make_a_mesh():
    """No data needed: the smallest mesh with the Badin face's wedge pattern (two wedges whose
    collapsed faces coincide). Volume 2 x 1/2."""
    out = _run_worker("two-wedges", timeout=120)
    np.testing.assert_allclose(out["volumes"], 1.0, rtol=1e-12)


def test_badin_volume_in_dolfinx_matches_numpy():
    data = _badin()
    out = _run_worker("volume", str(data))
    assert out["num_cells"] == 6342
    assert out["total"] == pytest.approx(out["total_ref"], rel=1e-10)
    got, ref = np.array(out["per_cell"]), np.array(out["per_cell_ref"])
    assert ref.min() > 0.0
    # cell by cell: the node-order permutation and the wedges, each checked on its own
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * ref.max())


def test_badin_passive_mooney_rivlin_under_gravity():
    data = _badin()
    out = _run_worker("solve", str(data), timeout=600)
    assert out["converged"], out["reason"]
    assert out["iterations"] <= 8, out["residuals"]
    # the fixed edge carries the whole (scaled) weight: global equilibrium
    R = np.array(out["reaction_edge"])
    assert R[2] == pytest.approx(out["weight"], rel=1e-6)
    assert np.all(np.abs(R[:2]) <= 1e-6 * out["weight"])
    # the face sags a little, nearly isochorically
    assert -0.02 < out["u_min_z"] < 0.0
    assert out["u_max_abs"] < 0.02
    assert out["J_mean"] == pytest.approx(1.0, abs=2e-3)


if __name__ == "__main__":
    what = sys.argv[1]
    if what == "volume":
        result = _worker_volume(Path(sys.argv[2]))
    elif what == "solve":
        result = _worker_solve(Path(sys.argv[2]))
    elif what == "two-wedges":
        result = _worker_two_wedges()
    else:
        raise SystemExit(f"unknown worker {what!r}")
    print(json.dumps(result))
