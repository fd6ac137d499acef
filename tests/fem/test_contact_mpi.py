"""Contact on 1 and 2 MPI ranks gives the same answers: the two blocks with non-matching
interface meshes (the contact couples dofs of different ranks), force, penetration, the
pressure at every contact point and the Newton residual history."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1]))

from contact_meshes import L, blocks_problem  # noqa: E402

pytestmark = pytest.mark.mpi


def contact_answers() -> dict:
    pr = blocks_problem(2, 3, 0.02 * L)
    res = pr.solve()
    r = pr.contact_results()["blocks"]
    X, gap, pres = pr.contact.nodal_fields()
    order = np.lexsort(X.T[::-1])
    return {"ranks": pr.mesh.comm.size, "converged": res.converged,
            "norms": res.residual_norms, "force": r["force_N"],
            "penetration": r["max_penetration_m"], "active": r["active_points"],
            "pressure": pres[order].tolist(), "gap": gap[order].tolist(),
            "reaction_top": pr.reaction_force("top").tolist()}


def test_two_ranks_match_one(tmp_path):
    from mpi_script import run_on_ranks

    one = contact_answers()
    two = run_on_ranks(__file__, 2, tmp_path / "out.json")
    assert two["ranks"] == 2 and two["converged"] and one["converged"]
    assert two["active"] == one["active"] > 0
    assert two["force"] == pytest.approx(one["force"], rel=1e-10)
    assert two["penetration"] == pytest.approx(one["penetration"], rel=1e-9)
    np.testing.assert_allclose(two["pressure"], one["pressure"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(two["gap"], one["gap"], rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(two["reaction_top"], one["reaction_top"], rtol=1e-9,
                               atol=1e-15)
    assert len(two["norms"]) == len(one["norms"])
    for a, b in zip(one["norms"], two["norms"], strict=True):
        if a > 1e-8 * max(one["norms"]):
            assert b == pytest.approx(a, rel=1e-6)


if __name__ == "__main__":
    from lambdamuscle._dolfinx import MPI

    out = contact_answers()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(out))
