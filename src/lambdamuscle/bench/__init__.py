"""Performance benchmarks: the muscle cube (against FEBio's figures), the Badin face
protrusion and the agonist-antagonist pair, each in a fresh process after a warm-up, with the
per-Newton-iteration split and the overhead against one factorisation + solve.

    from lambdamuscle.bench import run_bench, CASE_NAMES
    result = run_bench(["cube-10"], ranks=2, json_out="bench.json")

The command: ``lambdamuscle bench [--case NAME ...] [--ranks N] --json OUT.json``; one case in
this process: ``python -m lambdamuscle.bench.worker CASE --out RESULT.json``. The heavy modules
(DOLFINx) load in the workers only.
"""

from lambdamuscle.bench.cases import CASE_NAMES, CASES, DEFAULT_CASES, UnknownCaseError
from lambdamuscle.bench.runner import (
    SCHEMA,
    TARGETS,
    evaluate_targets,
    format_table,
    run_bench,
    run_worker,
)

__all__ = ["CASES", "CASE_NAMES", "DEFAULT_CASES", "SCHEMA", "TARGETS", "UnknownCaseError",
           "evaluate_targets", "format_table", "run_bench", "run_worker"]
