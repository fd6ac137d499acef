"""``lambdamuscle run MODEL.toml``: a whole simulation from a model file.

    lambdamuscle run MODEL.toml [--out DIR] [--set KEY=VALUE ...] [--check] [--no-progress]
    lambdamuscle run MODEL.toml --out DIR --overwrite   # replace an earlier run's files
    lambdamuscle run MODEL.toml --resume DIR     # continue from DIR's last checkpoint
    lambdamuscle run --print-defaults            # every key with its default, commented
    mpiexec -n 2 lambdamuscle run MODEL.toml     # the same run on 2 MPI ranks

One run per output folder: a second run into a folder in use stops, naming the holder; a
fresh run into a folder that is not empty stops unless --overwrite (which removes only the
files lambdamuscle wrote there) or --resume.

Exit codes: 0 finished; 1 bad input or a folder in use (one line on stderr naming the file,
the field or flag, the value and what is allowed; the traceback only with --debug); 3 could
not solve: a step failed at the minimum step size (a report on stderr and in
OUT/failure.txt; the results, a checkpoint of the last converged step and summary.json stay
in OUT); 130 stopped by SIGINT (Ctrl-C), 143 stopped by SIGTERM: the step under way is
finished and checkpointed, summary.json says "interrupted", --resume OUT continues.
"""

from __future__ import annotations

import argparse
import signal
import sys
import traceback

EXIT_INPUT = 1
EXIT_FAILED = 3
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", nargs="?", metavar="MODEL.toml",
                   help="the model file, or the name of a bundled one (lips_dfm, lips_hill, "
                        "badin_face_dfm, badin_face_hill: lambdamuscle/models/data)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: output.folder, else out/<model name>)")
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the run in DIR from its last checkpoint (default: none)")
    p.add_argument("--overwrite", action="store_true",
                   help="run into a folder that holds an earlier run's results, removing "
                        "only the files lambdamuscle wrote there (default: off: such a "
                        "folder is refused)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a value, e.g. --set analysis.t_end=0.05 (VALUE is TOML; "
                        "repeatable; default: none)")
    p.add_argument("--check", action="store_true",
                   help="check the model (mesh, sets, boundary conditions, plausibility) "
                        "and stop (default: off)")
    p.add_argument("--print-defaults", action="store_true",
                   help="print a complete model file with every default, commented "
                        "(default: off)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar when stderr is a terminal)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a simulation described by a TOML model file",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    p.set_defaults(func=run_command)


def _rank() -> int:
    from lambdamuscle._dolfinx import MPI
    return MPI.COMM_WORLD.rank


def _print(text: str) -> None:
    if _rank() == 0:
        print(text, file=sys.stderr, flush=True)


def run_command(args: argparse.Namespace) -> int:
    from lambdamuscle.io.checkpoint import CheckpointError
    from lambdamuscle.modelfile import DEFAULTS_TOML, ModelFileError

    debug = bool(getattr(args, "debug", False))
    if args.print_defaults:
        sys.stdout.write(DEFAULTS_TOML)
        return 0
    if args.model is None:
        _print("lambdamuscle run: error: give a model file (MODEL.toml), or --print-defaults")
        return EXIT_INPUT
    if args.resume is not None and args.out is not None:
        _print("lambdamuscle run: error: --resume DIR continues in DIR; do not give --out too")
        return EXIT_INPUT
    if args.resume is not None and getattr(args, "overwrite", False):
        _print("lambdamuscle run: error: --resume DIR continues the run in DIR; --overwrite "
               "starts a fresh one: give one of them")
        return EXIT_INPUT
    try:
        return _run(args)
    except (ModelFileError, CheckpointError) as exc:
        if debug:
            traceback.print_exc()
        _print(f"lambdamuscle run: error: {exc}")
        return EXIT_INPUT


def _model_path(name: str):
    """The file ``name``, else the bundled model of that name."""
    from pathlib import Path

    from lambdamuscle.models import BUNDLED_MODELS, bundled_model_path

    if not Path(name).exists() and name in BUNDLED_MODELS:
        return bundled_model_path(name)
    return Path(name)


def _run(args: argparse.Namespace) -> int:
    from lambdamuscle.modelfile import build_mesh, load_model, run_model

    model = load_model(_model_path(args.model), args.overrides)
    for w in model.warnings:
        _print(f"lambdamuscle run: warning: {w}")
    if args.check:
        n_warn = len(model.warnings)
        md = build_mesh(model)
        for w in model.warnings[n_warn:]:
            _print(f"lambdamuscle run: warning: {w}")
        for n in model.notes:
            _print(f"lambdamuscle run: note: {n}")
        _print(f"lambdamuscle run: {args.model}: valid ({md.num_cells} {md.cell_type} cells, "
               f"{md.num_nodes} nodes, {len(model.materials)} material(s), "
               f"{len(model.muscles)} muscle(s))")
        return 0
    n_warn = len(model.warnings)
    result = run_model(model, out=args.out, resume=args.resume,
                       progress=False if args.no_progress else None,
                       overwrite=bool(getattr(args, "overwrite", False)))
    for w in model.warnings[n_warn:]:
        _print(f"lambdamuscle run: warning: {w}")
    for n in model.notes:
        _print(f"lambdamuscle run: note: {n}")
    if result.status == "failed":
        _print(f"lambdamuscle run: {result.report_text}")
        return EXIT_FAILED
    if result.status == "interrupted":
        name = "SIGTERM" if result.signum == signal.SIGTERM else "SIGINT"
        _print(f"lambdamuscle run: stopped by {name} after step {result.steps} (t = "
               f"{result.time:g} s); its checkpoint and summary.json are in {result.out}; "
               f"continue with --resume {result.out}")
        return EXIT_SIGTERM if result.signum == signal.SIGTERM else EXIT_SIGINT
    _print(f"lambdamuscle run: finished t = {result.time:g} s in {result.steps} steps; "
           f"results in {result.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m lambdamuscle.cli.run_cmd``), also used by the tests."""
    p = argparse.ArgumentParser(prog="lambdamuscle run", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    configure(p)
    from lambdamuscle.cli.checks import document_defaults
    document_defaults(p)
    args = p.parse_args(argv)
    try:
        return run_command(args)
    except KeyboardInterrupt:
        _print("lambdamuscle run: interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
