"""``lambdamuscle demo``: a fusiform muscle held at both tendons, stretched, then activated.

A quick first run of the whole chain (mesh generator, fibres, Blemker muscle material in the
mixed u/p/J formulation, load stepping, XDMF + CSV + PNG output): no files needed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lambdamuscle.experiments.isometric_demo import DemoSettings, run_isometric_demo


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="quick demo: a fusiform muscle stretched and activated",
                       description=__doc__)
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--resolution", type=int, default=2,
                   help="mesh resolution factor (1 coarse ... 4 fine; default 2)")
    p.add_argument("--stretch", type=float, default=1.1, help="passive pre-stretch (default 1.1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    settings = DemoSettings(out=Path(args.out), resolution=args.resolution,
                            pre_stretch=args.stretch)
    run_isometric_demo(settings)
    return 0
