"""Contact on 1 and 2 MPI ranks gives the same answers: the two blocks with non-matching
interface meshes (the contact couples dofs of different ranks), force, penetration, the
pressure at every contact point, the augmented Lagrangian's multipliers (the same on every
rank) and the Newton residual history, with the penalty and with augmentations."""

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


#: the augmented Lagrangian with updates (a tolerance far below the penalty's penetration)
AL = dict(method="augmented-lagrangian", factor=10.0, penetration_tol=1e-12,
          max_augmentations=30)


def contact_answers(**pair_kw) -> dict:
    pr = blocks_problem(2, 3, 0.02 * L, **pair_kw)
    res = pr.solve()
    r = pr.contact_results()["blocks"]
    X, gap, pres = pr.contact.nodal_fields()
    order = np.lexsort(X.T[::-1])
    lam = pr.contact.multipliers()["blocks"]
    # every rank holds the same multipliers
    same = pr.mesh.comm.allgather([v.tolist() for v in lam])
    return {"ranks": pr.mesh.comm.size, "converged": res.converged,
            "norms": res.residual_norms, "force": r["force_N"],
            "penetration": r["max_penetration_m"], "active": r["active_points"],
            "augmentations": r["augmentations"],
            "pressure": pres[order].tolist(), "gap": gap[order].tolist(),
            "multipliers": [v.tolist() for v in lam],
            "multipliers_same_on_ranks": all(x == same[0] for x in same),
            "reaction_top": pr.reaction_force("top").tolist()}


@pytest.mark.parametrize("kind", ["penalty", "augmented-lagrangian"])
def test_two_ranks_match_one(tmp_path, kind):
    from mpi_script import run_on_ranks

    kw = dict(method="penalty") if kind == "penalty" else AL
    one = contact_answers(**kw)
    two = run_on_ranks(__file__, 2, tmp_path / f"{kind}.json")  # the name says which
    assert two["multipliers_same_on_ranks"]
    assert two["augmentations"] == one["augmentations"]
    if kind == "penalty":
        assert one["augmentations"] == 0
    else:
        assert one["augmentations"] >= 2 and one["penetration"] <= AL["penetration_tol"]
        assert max(max(v) for v in one["multipliers"]) > 0
    for a, b in zip(one["multipliers"], two["multipliers"], strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9)
    assert two["ranks"] == 2 and two["converged"] and one["converged"]
    assert two["active"] == one["active"] > 0
    assert two["force"] == pytest.approx(one["force"], rel=1e-10)
    assert two["penetration"] == pytest.approx(one["penetration"], rel=1e-9)
    np.testing.assert_allclose(two["pressure"], one["pressure"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(two["gap"], one["gap"], rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(two["reaction_top"], one["reaction_top"], rtol=1e-9,
                               atol=1e-15)
    # the residual history above round-off (an iteration more or less at |R| ~ 1e-16,
    # where the sums' order on 2 ranks decides a tolerance of 1e-15, is not a difference)
    def above(norms):
        return [a for a in norms if a > 1e-8 * max(one["norms"])]

    assert len(above(two["norms"])) == len(above(one["norms"])) >= 3
    for a, b in zip(above(one["norms"]), above(two["norms"]), strict=True):
        assert b == pytest.approx(a, rel=1e-6)


if __name__ == "__main__":
    from lambdamuscle._dolfinx import MPI

    kw = dict(method="penalty") if Path(sys.argv[1]).stem == "penalty" else AL
    out = contact_answers(**kw)
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(out))
