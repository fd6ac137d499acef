"""The bench with PARDISO's factorisation (``cube-N-pardiso``): the run and its reference
factorisation are PARDISO's (so ``overhead_ratio`` compares like with like), its memory
report holds MKL's figures, the answers are MUMPS's; a PARDISO run's threads pick FEBio's
figure of as many threads."""

from __future__ import annotations

import pytest

from lambdamuscle.bench.runner import febio_comparison
from lambdamuscle.solvers import pardiso

needs_mkl = pytest.mark.skipif(not pardiso.mkl_available(),
                               reason="MKL is not installed (the 'pardiso' extra)")


@needs_mkl
def test_pardiso_case_uses_pardiso_in_the_run_and_the_reference():
    from lambdamuscle.bench.worker import run_case

    mumps, pds = run_case("cube-3", repeats=1), run_case("cube-3-pardiso", repeats=1)
    assert pds["newton_options"]["direct_solver"] == "pardiso"
    assert mumps["newton_options"]["direct_solver"] == "mumps"
    mem = pds["memory"]
    assert mem["direct_solver_used"] == "pardiso" and "mumps" not in mem
    rep = mem["pardiso"]
    assert rep["factorisation"] == "cholesky" and rep["factor_entries"] > 0
    assert rep["memory_kb"]["peak_kb"] > 0 and rep["factors_kept"] == 1
    # the first iterate of a step has an indefinite S (on cube-3: 9 of the 10 steps): SPD
    # fails there and L D L^T is used, at most once a step
    assert 1 <= mem["factorisations_fallback_to_ldlt"] <= pds["steps"] == 10
    ref = pds["reference"]
    assert ref["direct_solver"] == "pardiso" and ref["pardiso"]["solver"] == "pardiso"
    assert ref["full_tangent"]["direct_solver"] == "pardiso"
    assert "direct_solver" not in mumps["reference"]
    assert pds["newton_iterations"] == mumps["newton_iterations"]
    for key, value in mumps["answers"].items():
        assert pds["answers"][key] == pytest.approx(value, rel=1e-10), key


def test_febio_comparison_counts_pardiso_threads():
    """1 rank with 2 PARDISO threads is set against FEBio's 2-thread figure."""
    run = {"status": "ok", "ranks": 1, "iteration_s": 1.0, "wall_s": 30.0,
           "newton_iterations": 30, "memory": {"pardiso": {"threads": 2}}}
    per = febio_comparison("cube-20", run)["per_iteration"]
    assert list(per) == ["1_rank_2_threads_vs_2_threads"]
    assert per["1_rank_2_threads_vs_2_threads"]["febio_pardiso_s"] == pytest.approx(
        0.5 * (53.8 + 52.2) / 65)
