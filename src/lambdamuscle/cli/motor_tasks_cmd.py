"""``lambdamuscle motor-tasks``: position and stiffness of the agonist-antagonist pair over an
(r, c) grid, 1D and 3D (isometric, isotonic tasks), and the Hill pair beside it; writes
tasks.csv, tasks_hill.csv, tasks.json and tasks.png."""

from __future__ import annotations

import argparse
from pathlib import Path

from lambdamuscle.cli.checks import out_folder
from lambdamuscle.experiments.motor_tasks import MotorTaskSettings, write_motor_tasks
from lambdamuscle.io.progress import console


def _floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers in [-0.5, 0.5] (commands in stretch units), at most 50."""
    import math

    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated numbers") from None
    if not values or len(values) > 50:
        raise argparse.ArgumentTypeError(f"{text!r}: give 1 to 50 values")
    bad = [v for v in values if not (math.isfinite(v) and -0.5 <= v <= 0.5)]
    if bad:
        raise argparse.ArgumentTypeError(f"{bad[0]!r}: allowed -0.5 to 0.5 (stretch units)")
    return values


def add_parser(sub) -> None:
    p = sub.add_parser("motor-tasks", help="agonist-antagonist pair over an (r, c) grid: "
                       "position and stiffness, isometric and isotonic tasks, 1D and 3D",
                       description=__doc__)
    p.add_argument("--passive", choices=("on", "off"), default="on",
                   help="tissue in parallel with the muscles (default on)")
    p.add_argument("--r", type=_floats, default=None,
                   help="r values, comma-separated (default -0.06,-0.03,0,0.03,0.06)")
    p.add_argument("--c", type=_floats, default=None,
                   help="c values, comma-separated (default 0.02,0.04,0.06,0.08,0.1)")
    p.add_argument("--dims", choices=("1d", "3d", "both"), default="both",
                   help="the 1D twin, the 3D FE pair, or both (default both)")
    p.add_argument("--out", required=True, type=out_folder,
                   help="output folder (created when missing)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    kw = {"passive": args.passive == "on",
          "dims": ("1d", "3d") if args.dims == "both" else (args.dims,)}
    if args.r is not None:
        kw["rs"] = args.r
    if args.c is not None:
        kw["cs"] = args.c
    s = MotorTaskSettings(**kw)
    out = Path(args.out)
    with console.status("motor tasks") as status:
        rec = write_motor_tasks(s, out, progress=lambda msg: status.update(msg))
    for e in rec["per_r"]:
        parts = [f"r = {e['r']:+.3f}"]
        for dim in s.dims:
            parts.append(f"{dim}: max dx over c {e[f'max_dx_over_c_{dim}']:.3g}, "
                         f"K(c_max)/K(c_min) {e[f'stiffness_ratio_{dim}']:.3f}")
        print("; ".join(parts))
    print(f"motor-tasks: wrote {out}/tasks.csv, tasks_hill.csv, tasks.json, tasks.png")
    return 0
