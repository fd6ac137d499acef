"""``lambdamuscle antagonist``: the 3D agonist-antagonist pair and its 1D twin: positions,
tensions and the joint stiffness at equilibrium (3D from the FE tangent, 1D closed form)."""

from __future__ import annotations

import argparse
import json

from lambdamuscle.cli.checks import count, number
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
    p.add_argument("--width", type=number(1e-5, 0.03), default=0.003,
                   help="cross-section side (m; L0 = 0.03 m); 0.0015 for a slender pair")
    p.add_argument("--cells-per-muscle", type=count(1, 256), default=8,
                   help="hexahedra per muscle")
    p.add_argument("--json", action="store_true", help="print the result as JSON only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not (args.width > 0.0 and args.cells_per_muscle >= 1):
        raise ValueError(f"antagonist: --width = {args.width} must be > 0 and "
                         f"--cells-per-muscle = {args.cells_per_muscle} >= 1")
    s = AntagonistSettings(r=args.r, c=args.c, k=args.k, strength_ratio=args.strength_ratio,
                           passive=args.passive == "on", width=args.width,
                           cells_per_muscle=args.cells_per_muscle)
    result = run_antagonist(s)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
    return 0
