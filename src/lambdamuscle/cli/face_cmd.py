"""``lambdamuscle face``, ``fig3`` and ``demo``: lip protrusion by the orbicularis oris.

Each runs the bundled model files of its face model (``lambdamuscle/models/data``:
``badin_face_<law>.toml`` for ``face`` and ``fig3``, ``lips_<law>.toml`` for ``demo``);
an option left out keeps the file's value (see :mod:`lambdamuscle.experiments.protrusion`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lambdamuscle.cli.checks import count, number, out_folder
from lambdamuscle.cli.errors import UsageError
from lambdamuscle.experiments.protrusion import ProtrusionFailedError, ProtrusionSettings


def _file_values(name: str) -> dict:
    """What the help texts quote of the bundled model file ``name``."""
    from lambdamuscle.modelfile.units import parse_quantity
    from lambdamuscle.models import bundled_model_dict

    raw = bundled_model_dict(name)
    a = raw["analysis"]
    support = [b for b in raw["boundary"] if b["type"] == "support"]
    return {"t_end": parse_quantity(a["t_end"], "time"), "dt": parse_quantity(a["dt"], "time"),
            "xdmf_every": raw.get("output", {}).get("xdmf_every", 10),
            "tangent": a.get("newton", {}).get("tangent", "full"),
            "factor": support[0].get("factor", 100.0) if support else None}


def _common(p, t_end: float | None, model: str) -> None:
    f = _file_values(model)
    if t_end is None:
        p.add_argument("--t-end", type=number(0.0, 100.0, low_open=True), default=None,
                       help=f"end time (s, > 0 and <= 100; default: the model file's, "
                            f"{f['t_end']:g} s)")
    else:
        p.add_argument("--t-end", type=number(0.0, 100.0, low_open=True), default=t_end,
                       help=f"end time (s, > 0 and <= 100, default {t_end})")
    p.add_argument("--dt", type=number(1e-7, 1.0), default=None,
                   help=f"time step (s, 1e-7 to 1 and <= --t-end; default: the model file's, "
                        f"{f['dt']:g} s; dt_min and dt_max keep their ratios to it)")
    p.add_argument("--dfm-lambda-final", type=number(0.25, 2.5), default=None,
                   help="final DFM threshold lambda* of the command ramp (0.25 to 2.5; "
                        "default: the model file's calibrated value)")
    p.add_argument("--write-every", type=count(1, 1_000_000), default=None,
                   help=f"XDMF output every N steps, N >= 1 (default: the model file's, "
                        f"{f['xdmf_every']})")
    p.add_argument("--tangent", choices=("broyden", "lagged", "full"), default=None,
                   help="Newton tangent: keep the factorisation while it converges, with "
                        "Broyden updates (broyden) or without (lagged), or refresh it every "
                        f"iteration (full); default: the model file's, {f['tangent']}")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar on a terminal)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output folder (only "
                        "the files the package wrote there)")


def _teeth(p, model: str) -> None:
    factor = _file_values(model)["factor"]
    p.add_argument("--teeth", choices=("contact", "hold-x", "none"), default=None,
                   help="stand-in for the teeth behind the lips: a one-sided frictionless "
                        "penalty support (contact, the face model's default), the teeth-side "
                        "lip surface held in x (hold-x), or nothing (none)")
    p.add_argument("--teeth-penalty-factor", type=number(0.0, 1e6, low_open=True),
                   default=None,
                   help="teeth contact penalty k = factor * 6 c10 / h, > 0 (default: the model "
                        f"file's, {factor:g})")


def _face_model(p, model_choice: bool) -> None:
    """The options of a run on a face data folder (face, fig3)."""
    p.add_argument("--mesh-dir", required=True,
                   help="folder laid out like the Badin face data")
    if model_choice:
        p.add_argument("--model", choices=("dfm", "hill"), required=True,
                       help="muscle law of the orbicularis oris")
    p.add_argument("--ring", default="7M", help="orbicularis oris ring (default 7M)")
    p.add_argument("--out", required=True, type=out_folder,
                   help="output folder (created when missing)")
    _common(p, None, "badin_face_hill")
    _teeth(p, "badin_face_hill")


def add_parsers(sub) -> None:
    p = sub.add_parser("face", help="lip protrusion on a face model folder (Badin layout)")
    _face_model(p, model_choice=True)
    p.set_defaults(func=run_face)

    p = sub.add_parser("fig3", help="Figure 3: DFM and Hill protrusion on the face model")
    _face_model(p, model_choice=False)
    p.set_defaults(func=run_fig3_cmd)

    p = sub.add_parser("demo", help="quick demo: DFM vs Hill lip protrusion on the built-in "
                                    "lips model (no files needed)")
    p.add_argument("--out", default="out/demo", type=out_folder,
                   help="output folder (created when missing; default out/demo)")
    p.add_argument("--resolution", type=count(1, 4), default=1,
                   help="lips mesh resolution, 1 to 4 (default 1)")
    _common(p, 0.6, "lips_hill")
    p.set_defaults(func=run_demo)


def _rank0() -> bool:
    """Whether this process prints (rank 0 of an MPI run, or a serial run)."""
    from lambdamuscle._dolfinx import MPI
    return MPI.COMM_WORLD.rank == 0


def _check_mesh_dir(args) -> None:
    p = Path(args.mesh_dir)
    if not p.is_dir():
        what = "is a file, not a folder" if p.exists() else "does not exist (no such folder)"
        raise UsageError(f"--mesh-dir {args.mesh_dir!r}: {what}; give a folder laid out like "
                         "the Badin face data")


def _check_times(args) -> None:
    """--dt against --t-end, where both are given (otherwise the model file's apply)."""
    if args.dt is None or args.t_end is None:
        return
    if args.dt > args.t_end:
        raise UsageError(f"--dt {args.dt:g} is larger than --t-end {args.t_end:g}; allowed: "
                         "0 < --dt <= --t-end")
    if args.t_end / args.dt > 1e6:
        raise UsageError(f"--t-end / --dt = {args.t_end / args.dt:.3g} steps; allowed: at "
                         "most 1e6")


def _settings(args, model: str = "hill") -> ProtrusionSettings:
    _check_times(args)
    return ProtrusionSettings(
        model=model, t_end=args.t_end, dt=args.dt, dfm_lambda_final=args.dfm_lambda_final,
        write_every=args.write_every, show_progress=not args.no_progress,
        newton={} if args.tangent is None else {"tangent": args.tangent},
        teeth=getattr(args, "teeth", None),
        teeth_penalty_factor=getattr(args, "teeth_penalty_factor", None))


def _failed(exc: ProtrusionFailedError) -> int:
    print(str(exc), file=sys.stderr)
    return 3


def run_face(args: argparse.Namespace) -> int:
    from lambdamuscle.experiments.protrusion import run_protrusion
    from lambdamuscle.models.face_setup import badin_setup

    _check_mesh_dir(args)
    _check_times(args)
    setup = badin_setup(args.mesh_dir, args.ring)
    try:
        run_protrusion(setup, _settings(args, args.model), Path(args.out),
                       overwrite=args.overwrite)
    except ProtrusionFailedError as exc:
        return _failed(exc)
    if _rank0():  # once, not once per MPI rank
        print(f"face: wrote {args.out}/protrusion.csv, displacement.xdmf, final.png")
    return 0


def run_fig3_cmd(args: argparse.Namespace) -> int:
    from lambdamuscle.experiments.fig3 import run_fig3
    from lambdamuscle.models.face_setup import badin_setup

    _check_mesh_dir(args)
    _check_times(args)
    setup = badin_setup(args.mesh_dir, args.ring)
    try:
        summary = run_fig3(setup, _settings(args), Path(args.out), overwrite=args.overwrite)
    except ProtrusionFailedError as exc:
        return _failed(exc)
    if _rank0():
        print(json.dumps(summary, indent=2))
    return 0


def run_demo(args: argparse.Namespace) -> int:
    from lambdamuscle.experiments.fig3 import run_fig3
    from lambdamuscle.io.progress import print_summary
    from lambdamuscle.models.face_setup import lips_setup

    _check_times(args)
    setup = lips_setup(args.resolution)
    try:
        summary = run_fig3(setup, _settings(args), Path(args.out), overwrite=args.overwrite)
    except ProtrusionFailedError as exc:
        return _failed(exc)
    if not _rank0():
        return 0
    print_summary("demo: orbicularis oris on the built-in lips model", {
        "cells": setup.mesh.num_cells,
        "DFM final protrusion (mm)": f"{1e3 * summary['dfm_final_protrusion_m']:.3f}",
        "Hill final protrusion (mm)": f"{1e3 * summary['hill_final_protrusion_m']:.3f}",
        "DFM t90 (s)": f"{summary['dfm_t90_s']:.3f}",
        "Hill t90 (s)": f"{summary['hill_t90_s']:.3f}",
        "max distance between final shapes (mm)": f"{1e3 * summary['max_shape_distance_m']:.3f}",
        "wall time DFM / Hill (s)": f"{summary['wall_s']['dfm']:.1f} / "
                                    f"{summary['wall_s']['hill']:.1f}",
        "outputs": f"{args.out}/fig3.png, fig3_shapes.png, fig3_profile.png, fig3.json, "
                   "dfm/, hill/",
    })
    return 0
