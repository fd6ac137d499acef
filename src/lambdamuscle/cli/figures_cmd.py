"""``lambdamuscle fig1`` and ``fig2``: the paper's first two figures (CSV, PNG, summary)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lambdamuscle.cli.checks import count, number, out_folder
from lambdamuscle.experiments.figures import FigureSettings, figure1, figure2
from lambdamuscle.io.progress import console


def add_parsers(sub) -> None:
    d = FigureSettings()
    for name, helptext in (("fig1", "DFM stress-stretch curves with and without passive "
                                    "tissue, and the threshold shift the tissue causes"),
                           ("fig2", "Hill vs DFM (capped) stress-stretch curves")):
        p = sub.add_parser(name, help=helptext, description=helptext,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        p.add_argument("--out", required=True, type=out_folder,
                       help="output folder (created when missing)")
        p.add_argument("--points", type=count(2, 10_001), default=d.points,
                       help=f"equally spaced stretch samples ({d.stretch_min:g} to "
                            f"{d.stretch_max:g}), 2 to 10001; each lambda* is added")
        p.add_argument("--sigma-max", type=number(1e3, 1e8), default=d.sigma_max,
                       help="sigma_max (Pa, 1 kPa to 100 MPa)")
        p.add_argument("--l0", type=number(1e-4, 1.0), default=d.l0,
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
