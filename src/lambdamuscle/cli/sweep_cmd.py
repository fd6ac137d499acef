"""``lambdamuscle sweep MODEL.toml --grid KEY=V1,V2,... --out DIR``: a grid of runs on Dask.

    lambdamuscle sweep examples/antagonist.toml --out out/sweep \\
        --grid 'muscles[0].parameters.c=100,112,124' --grid analysis.dt=0.1,0.05
    lambdamuscle sweep MODEL.toml --grid ... --out DIR --workers 4
    lambdamuscle sweep MODEL.toml --grid ... --out DIR --scheduler tcp://HOST:8786

Each point of the grid (the Cartesian product of the --grid options) is one run of MODEL
with ``--set KEY=VALUE`` overrides, into DIR/run-NNNN_<key>=<value>...; DIR/sweep.csv has a
row per run (status ok or failed with the error's first line, wall time, the swept values,
the final probe values), rewritten as each run finishes. A failed run is recorded and the
sweep goes on; a sweep started again skips the runs already finished. Runs go to a local
cluster of --workers single-threaded processes (default: the core count), or to the
workers of the Dask scheduler at --scheduler (e.g. SLURM/PBS jobs from dask-jobqueue:
README, "Sweeps").

Exit codes: 0 every run finished; 3 some runs failed (see DIR/sweep.csv); 1 bad input.
"""

from __future__ import annotations

import argparse
import sys

EXIT_INPUT = 1
EXIT_FAILED = 3


def configure(p: argparse.ArgumentParser) -> None:
    from lambdamuscle.cli.checks import count

    p.add_argument("model", metavar="MODEL.toml",
                   help="the model file, or the name of a bundled one (as for run)")
    p.add_argument("--grid", metavar="KEY=V1,V2,...", action="append", default=[],
                   help="a swept key and its values (TOML, split at commas outside [...] "
                        "and quotes); repeatable: the runs are all combinations (required)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   dest="overrides", help="an override for every run (as for run; "
                                          "repeatable; default: none)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="the sweep folder: one folder per run and sweep.csv (required)")
    p.add_argument("--workers", metavar="N", type=count(1, 4096), default=None,
                   help="local worker processes, one thread each (default: the core count)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on the workers of this Dask scheduler instead of a local "
                        "cluster (default: none)")
    p.add_argument("--no-warm-up", action="store_true",
                   help="do not build the model's problem once in each local worker as it "
                        "starts (it still imports DOLFINx then; with --scheduler: no warm-up "
                        "task on each worker before the runs) (default: warm up)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar when stderr is a terminal)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run a grid of model runs on Dask distributed",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    p.set_defaults(func=sweep_command)


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def sweep_command(args: argparse.Namespace) -> int:
    from lambdamuscle.cli.run_cmd import _model_path
    from lambdamuscle.modelfile import ModelFileError, load_model
    from lambdamuscle.sweep import SweepError, parse_grid, run_sweep

    if args.scheduler is not None and args.workers is not None:
        _say("lambdamuscle sweep: error: --workers starts a local cluster; --scheduler uses "
             "an existing one: give one of them")
        return EXIT_INPUT
    try:
        axes = parse_grid(args.grid)
        if not axes:
            raise SweepError("--grid: give at least one --grid KEY=V1,V2,...")
        path = _model_path(args.model)
        load_model(path, args.overrides)  # the model and the --set values are valid
        result = run_sweep(path, axes, args.out, overrides=args.overrides,
                           scheduler=args.scheduler, workers=args.workers,
                           warm=not args.no_warm_up,
                           progress=False if args.no_progress else None)
    except (SweepError, ModelFileError) as exc:
        _say(f"lambdamuscle sweep: error: {exc}")
        return EXIT_INPUT
    n = len(result.rows)
    _say(f"lambdamuscle sweep: {n} run(s): {n - result.failed} ok, {result.failed} failed, "
         f"{result.skipped} finished before (skipped); table in {result.table}")
    for r in result.rows:
        if r.get("status") != "ok":
            _say(f"  {r['folder']}: {r.get('error', '')}")
    return EXIT_FAILED if result.failed else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="lambdamuscle sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    from lambdamuscle.cli.checks import document_defaults
    document_defaults(p)
    return sweep_command(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
