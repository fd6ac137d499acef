"""``lambdamuscle antagonist``: the 3D agonist-antagonist pair and its 1D twin."""

from __future__ import annotations

import argparse
import json

from lambdamuscle.experiments.antagonist import AntagonistSettings, run_antagonist


def add_parser(sub) -> None:
    p = sub.add_parser("antagonist", help="agonist-antagonist pair under Feldman's R and C "
                       "commands: junction displacement from the 3D model and the 1D twins",
                       description=__doc__)
    p.add_argument("--r", type=float, required=True, help="reciprocal command r (stretch)")
    p.add_argument("--c", type=float, required=True, help="co-activation command c (stretch)")
    p.add_argument("--k", type=float, default=None, help="k = l0/lc (default c L0, c = 112/m)")
    p.add_argument("--strength-ratio", type=float, default=1.0,
                   help="agonist sigma_max / antagonist sigma_max")
    p.add_argument("--passive", choices=("on", "off"), default="on")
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
