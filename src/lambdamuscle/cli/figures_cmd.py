"""``lambdamuscle fig1`` and ``fig2``: the paper's Figures 1 and 2 (CSV, PNG, summary)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lambdamuscle.cli.checks import count, number, out_folder
from lambdamuscle.experiments.figures import FigureSettings, figure1, figure2
from lambdamuscle.io.progress import console


def add_parsers(sub) -> None:
    for name, helptext in (("fig1", "Figure 1: DFM stress-stretch curves with and without "
                                    "passive tissue, and the shift the tissue causes"),
                           ("fig2", "Figure 2: Hill vs DFM (capped) stress-stretch curves")):
        p = sub.add_parser(name, help=helptext, description=helptext)
        p.add_argument("--out", required=True, type=out_folder,
                       help="output folder (created when missing)")
        p.add_argument("--points", type=count(2, 10_001), default=41,
                       help="stretch samples from 0.6 to 1.4, 2 to 10001")
        p.add_argument("--sigma-max", type=number(1e3, 1e8), default=1.0e5,
                       help="sigma_max (Pa, 1 kPa to 100 MPa)")
        p.add_argument("--l0", type=number(1e-4, 1.0), default=0.03,
                       help="rest fibre length l0 (m, 0.1 mm to 1 m); k = c l0 with "
                            "c = 112 /m")
        p.set_defaults(func=run, figure=name)


def run(args: argparse.Namespace) -> int:
    settings = FigureSettings(sigma_max=args.sigma_max, l0=args.l0, points=args.points)
    out = Path(args.out)
    fn = figure1 if args.figure == "fig1" else figure2
    with console.status(f"{args.figure}: single-element runs") as status:
        summary = fn(settings, out, progress=lambda msg: status.update(msg))
    print(json.dumps(summary, indent=2))
    print(f"{args.figure}: wrote {out}/{args.figure}.csv, {args.figure}.png, "
          f"{args.figure}_summary.json")
    return 0
