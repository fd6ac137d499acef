"""Entry point of the ``lambdamuscle`` command."""

from __future__ import annotations

import argparse
import sys
import traceback

from lambdamuscle import __version__
from lambdamuscle.cli.errors import UsageError


def build_parser() -> argparse.ArgumentParser:
    # the subcommands (and through them DOLFINx and PETSc) load here, after main() has put
    # its SIGTERM handler in place: a SIGTERM while they load exits 143 like any other
    from lambdamuscle.cli import (
        antagonist_cmd,
        bench_cmd,
        face_cmd,
        figures_cmd,
        gesture_cmd,
        inverse_cmd,
        material_test_cmd,
        motor_tasks_cmd,
        run_cmd,
        sweep_cmd,
        unloading_cmd,
    )
    from lambdamuscle.cli.checks import document_defaults

    parser = argparse.ArgumentParser(
        prog="lambdamuscle",
        description="3D finite element muscle mechanics: the Distributed Feldman (lambda) "
                    "model and Hill-type muscle on DOLFINx.",
    )
    parser.add_argument("--version", action="version", version=f"lambdamuscle {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    material_test_cmd.add_parser(sub)
    face_cmd.add_parsers(sub)
    figures_cmd.add_parsers(sub)
    antagonist_cmd.add_parser(sub)
    unloading_cmd.add_parser(sub)
    motor_tasks_cmd.add_parser(sub)
    run_cmd.add_parser(sub)
    bench_cmd.add_parser(sub)
    inverse_cmd.add_parser(sub)
    gesture_cmd.add_parser(sub)
    sweep_cmd.add_parser(sub)
    document_defaults(parser)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Python next runs (``run`` installs its own handler that
    finishes the step first)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated


def _install_sigterm() -> None:
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def _stopped(exc: KeyboardInterrupt) -> int:
    term = isinstance(exc, Terminated)
    print(f"lambdamuscle: {'terminated (SIGTERM)' if term else 'interrupted'}",
          file=sys.stderr)
    return 143 if term else 130


def main(argv: list[str] | None = None) -> int:
    _install_sigterm()
    try:
        parser = build_parser()
    except KeyboardInterrupt as exc:  # SIGTERM / Ctrl-C while the subcommands load
        return _stopped(exc)
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    args = parser.parse_args([a for a in argv if a != "--debug"])
    args.debug = debug
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        return _stopped(exc)
    except (UsageError, ValueError, KeyError, FileNotFoundError, RuntimeError) as exc:
        if args.debug:
            traceback.print_exc()
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"lambdamuscle {args.command}: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
