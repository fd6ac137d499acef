"""``python -m lambdamuscle.bench [--case NAME ...] [--ranks N] --json OUT.json``: the same as
``lambdamuscle bench`` (usable before the sub-command is registered in cli/main.py)."""

from __future__ import annotations

import argparse
import sys

from lambdamuscle.cli import bench_cmd
from lambdamuscle.cli.errors import UsageError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lambdamuscle.bench")
    sub = parser.add_subparsers(dest="command", required=True)
    bench_cmd.add_parser(sub)
    args = parser.parse_args(["bench", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError) as exc:
        print(f"lambdamuscle bench: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
