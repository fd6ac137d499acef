"""``lambdamuscle bench``: timed runs of the benchmark cases, each in a fresh process after a
warm-up (form compilation reported apart), written as JSON; with ``--ranks N`` also under
``mpiexec -n N`` with the speed-up against 1 rank and the check that the answers agree."""

from __future__ import annotations

import argparse

from lambdamuscle.cli.checks import count, number, out_file
from lambdamuscle.cli.errors import UsageError


def add_parser(sub) -> None:
    from lambdamuscle.bench.cases import CASE_NAMES, DEFAULT_CASES, FACE_T_END

    p = sub.add_parser("bench", help="performance benchmarks (cube vs FEBio, face, antagonist)",
                       description=__doc__)
    p.add_argument("--case", action="extend", nargs="+", default=None, metavar="NAME",
                   help=f"cases to run (known: {', '.join(CASE_NAMES)}; default: "
                        f"{' '.join(DEFAULT_CASES)})")
    p.add_argument("--ranks", type=count(1, 64), default=1,
                   help="also run under mpiexec -n N and report the speed-up, N from 1 to 64 "
                        "(default 1)")
    p.add_argument("--json", required=True, metavar="OUT.json", type=out_file,
                   help="where to write results")
    p.add_argument("--t-end", type=number(0.0, 100.0, low_open=True), default=None,
                   help=f"simulated time of the face cases (s, > 0 and <= 100, default "
                        f"{FACE_T_END})")
    p.add_argument("--timeout", type=number(0.0, 1e6, low_open=True), default=None,
                   help="limit per worker process (s); a case past it is reported as failed "
                        "(default: none)")
    p.add_argument("--repeats", type=count(1, 1000), default=3,
                   help="fresh factorisations timed for overhead_ratio (best kept, default 3)")
    p.add_argument("--table", action="store_true", help="print a Markdown table at the end")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lambdamuscle.bench.cases import CASE_NAMES
    from lambdamuscle.bench.runner import format_table, run_bench

    names = args.case or None
    if names:
        unknown = [n for n in names if n not in CASE_NAMES]
        if unknown:
            raise UsageError(f"unknown case{'s' if len(unknown) > 1 else ''} "
                             f"{', '.join(repr(n) for n in unknown)}; known cases: "
                             f"{', '.join(CASE_NAMES)}")
    if args.ranks < 1:
        raise UsageError(f"--ranks {args.ranks}: must be >= 1")
    result = run_bench(names, ranks=args.ranks, json_out=args.json, t_end=args.t_end,
                       timeout=args.timeout, repeats=args.repeats)
    print(f"bench: wrote {args.json}")
    if args.table:
        print(format_table(result))
    for t in result["targets"]:
        print(f"target {t['target']} [{t['case']}]: {t['value']:.3g} -> "
              f"{'met' if t['met'] else 'MISSED'}")
    failed = [n for n, c in result["cases"].items() if c.get("status") == "failed"]
    return 1 if failed else 0
