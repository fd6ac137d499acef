"""``lambdamuscle unloading``: Feldman's unloading experiment on the DFM and Hill muscles, 1D
twin and 3D FE column; writes unloading.csv, unloading.json and unloading.png."""

from __future__ import annotations

import argparse
from pathlib import Path

from lambdamuscle.cli.checks import count, out_folder
from lambdamuscle.experiments.unloading import UnloadingSettings, write_unloading
from lambdamuscle.io.progress import console


def add_parser(sub) -> None:
    p = sub.add_parser("unloading", help="unloading experiment: a muscle holds a load with a "
                       "fixed command, the load drops to N lower levels; DFM equilibria on "
                       "the invariant characteristic, Hill's matching activations",
                       description=__doc__)
    p.add_argument("--model", choices=("dfm", "hill", "both"), default="both",
                   help="muscle law(s) to run (default both)")
    p.add_argument("--passive", choices=("on", "off"), default="on",
                   help="tissue (Mooney-Rivlin c10 = 2500 Pa, c20 = 1175 Pa) in parallel "
                        "(default on)")
    p.add_argument("--levels", type=count(1, 100), default=5,
                   help="number of lower load levels, 1 to 100 (default 5)")
    p.add_argument("--dims", choices=("1d", "3d", "both"), default="both",
                   help="the 1D twin, the 3D FE column, or both (default both)")
    p.add_argument("--cells", type=count(1, 256), default=8,
                   help="hexahedra along the 3D column, 1 to 256 (default 8)")
    p.add_argument("--out", required=True, type=out_folder,
                   help="output folder (created when missing)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    models = ("dfm", "hill") if args.model == "both" else (args.model,)
    dims = ("1d", "3d") if args.dims == "both" else (args.dims,)
    s = UnloadingSettings(models=models, passive=args.passive == "on", levels=args.levels,
                          dims=dims, cells=args.cells)
    out = Path(args.out)
    with console.status("unloading") as status:
        rec = write_unloading(s, out, progress=lambda msg: status.update(msg))
    for key in ("k", "lambda_star", "dfm_1d_fit_k", "dfm_1d_fit_lambda_star", "dfm_3d_fit_k",
                "dfm_3d_fit_lambda_star"):
        print(f"{key:24s} {rec[key]}")
    for row in rec["levels"]:
        parts = [f"level {row['level']}: load {row['load_N']:.4g} N"]
        for key in ("dfm_1d", "dfm_3d", "hill_1d", "hill_3d"):
            if key in row:
                parts.append(f"{key} stretch {row[key]['stretch']:.5f}")
        for key in ("hill_matching_activation_1d", "hill_matching_activation_3d"):
            if key in row:
                parts.append(f"{key[len('hill_matching_'):]} {row[key]:.4f}")
        print(", ".join(parts))
    print(f"unloading: wrote {out}/unloading.csv, unloading.json, unloading.png")
    return 0
