"""``lambdamuscle antagonist``: the 3D agonist-antagonist pair and its 1D twin."""

from __future__ import annotations

import argparse
import json

from lambdamuscle.cli.checks import number
from lambdamuscle.experiments.antagonist import AntagonistSettings, run_antagonist


def add_parser(sub) -> None:
    p = sub.add_parser("antagonist", help="agonist-antagonist pair under Feldman's R and C "
                       "commands: junction displacement from the 3D model and the 1D twins",
                       description=__doc__)
    p.add_argument("--r", type=number(-0.5, 0.5), required=True,
                   help="reciprocal command r (stretch, -0.5 to 0.5)")
    p.add_argument("--c", type=number(-0.5, 0.5), required=True,
                   help="co-activation command c (stretch, -0.5 to 0.5)")
    p.add_argument("--k", type=number(0.0, 1000.0, low_open=True), default=None,
                   help="k = l0/lc, > 0 and <= 1000 (default c L0, c = 112/m)")
    p.add_argument("--strength-ratio", type=number(0.0, 100.0, low_open=True), default=1.0,
                   help="agonist sigma_max / antagonist sigma_max, > 0 and <= 100")
    p.add_argument("--passive", choices=("on", "off"), default="on",
                   help="passive tissue in parallel with the muscles")
    p.add_argument("--json", action="store_true", help="print the result as JSON only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    s = AntagonistSettings(r=args.r, c=args.c, k=args.k, strength_ratio=args.strength_ratio,
                           passive=args.passive == "on")
    result = run_antagonist(s)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
    return 0
