"""Contact between two surfaces of one body that meet at a fold (``lm.ContactPair`` with
shared nodes, as the lips' surfaces at the commissures): a block with a slot cut into it
from one side, pressed shut. The slot's faces share the nodes of its end line; a shared
node is not its own master (share 0 in both passes), the rest of the slot is held shut."""

from __future__ import annotations

import numpy as np
import pytest
from contact_meshes import NH, TIGHT, E, L

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.contact import ContactPair
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.mesh.meshdata import MeshData

PUSH = 0.02 * L
OPENING = 0.002 * L


def slotted_block() -> MeshData:
    """[0, L]^3 (4 x 1 x 2 hexahedra) cut along z = L/2 for x > L/2: the upper cells get
    their own copies of the cut's nodes but for the slot's end line x = L/2, the copies
    lifted to open the slot as a wedge, OPENING at x = L (the fold). Node sets slot_lower /
    slot_upper (the cut's faces, both holding the end line), bottom, top."""
    md = box_mesh(L, L, L, 4, 1, 2)
    p, cells = md.points, md.cells.copy()
    tol = 1e-9 * L
    cut = np.flatnonzero((np.abs(p[:, 2] - L / 2) < tol) & (p[:, 0] > L / 2 + tol))
    end = np.flatnonzero((np.abs(p[:, 2] - L / 2) < tol) & (np.abs(p[:, 0] - L / 2) < tol))
    copy = {int(v): len(p) + k for k, v in enumerate(cut)}
    upper = p[cells].mean(axis=1)[:, 2] > L / 2
    for c in np.flatnonzero(upper):
        cells[c] = [copy.get(int(v), int(v)) for v in cells[c]]
    lifted = p[cut].copy()
    lifted[:, 2] += OPENING * (lifted[:, 0] - L / 2) / (L / 2)
    pts = np.vstack([p, lifted])
    out = MeshData(pts, cells, "hexahedron", cell_sets={"all": np.arange(len(cells))})
    out.node_sets = {
        "slot_lower": np.concatenate([cut, end]),
        "slot_upper": np.concatenate([len(p) + np.arange(len(cut)), end]),
        "bottom": np.flatnonzero(np.abs(pts[:, 2]) < tol),
        "top": np.flatnonzero(np.abs(pts[:, 2] - L) < tol),
    }
    return out


@pytest.fixture(scope="module")
def pressed():
    md = slotted_block()
    fm = create_fe_mesh(md, MPI.COMM_WORLD)
    pair = ContactPair("slot", "slot_lower", "slot_upper", modulus=E, factor=100.0,
                       method="penalty")
    pr = SolidProblem(fm, [MaterialRegion("all", make_material("neo-hookean", **NH))],
                      dirichlet=[Dirichlet("bottom", 0), Dirichlet("bottom", 1),
                                 Dirichlet("bottom", 2), Dirichlet("top", 0),
                                 Dirichlet("top", 1), Dirichlet("top", 2, -PUSH)],
                      contacts=[pair], newton=TIGHT)
    res = pr.solve()
    return md, pr, res


def test_shared_end_line_is_not_its_own_master(pressed):
    md, pr, res = pressed
    assert res.converged
    cs = pr.contact
    a, b = cs.surfaces[0]
    end = md.points[np.intersect1d(md.node_sets["slot_lower"], md.node_sets["slot_upper"])]
    assert len(end) == 2
    for p, s in zip(cs.state[0], (a, b), strict=True):
        shared = np.isin(s.gdofs[:, 0], (b if s is a else a).gdofs[:, 0])
        assert shared.sum() == 2
        assert np.allclose(np.sort(s.X[shared], axis=0), np.sort(end, axis=0))
        assert np.all(p["share"][shared] == 0.0) and not p["valid"][shared].any()
        assert np.all(p["pressure"][shared] == 0.0)
        # the other nodes of the slot's faces are in full contact, pressed shut
        assert np.all(p["active"][~shared])


def test_slot_held_shut(pressed):
    md, pr, res = pressed
    r = pr.contact_results()["slot"]
    # the slot's faces carry the push over the cut part: the 4 nodes a side off the end
    # line, in both passes
    assert r["active_points"] == 2 * 4
    assert r["force_N"] > 0.0
    # penalty: the penetration is p / eps, p ~ E x strain (the column's 2 % / 1)
    assert 0.0 < r["max_penetration_m"] < 2 * E * (PUSH / L) / r["penalty_Pa_per_m"]
