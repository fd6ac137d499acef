"""``lambdamuscle gesture NAME``: a speech gesture of the lips and jaw on the Badin face
(:func:`lambdamuscle.experiments.gestures.run_gesture`).

    lambdamuscle gesture rounding|spreading|closure|opening --mesh-dir DIR \\
        --model dfm|hill --out OUT [--t-end T] [--dt DT] [--overwrite | --resume]

writes OUT/gesture.json (final lip measures, muscles, wall time), OUT/gesture.csv (the
measures at every step, m), the pictures and the outputs of ``lambdamuscle run``. Exit
codes: 0 finished, 1 bad input or a folder in use, 3 a step could not be solved (the report
on stderr and in OUT/failure.txt), 130 / 143 stopped by SIGINT / SIGTERM after a step
(continue with --resume).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from lambdamuscle.cli.checks import count, number, out_folder
from lambdamuscle.cli.errors import UsageError


def add_parser(sub) -> None:
    from lambdamuscle.experiments.gestures import GESTURES

    p = sub.add_parser("gesture", help="a speech gesture (rounding /u/, spreading /i/, "
                                       "closure /p/, opening /a/) on the Badin face")
    p.add_argument("name", metavar="NAME",
                   help="the gesture: " + ", ".join(f"{k} ({v})" for k, v in GESTURES.items()))
    p.add_argument("--mesh-dir", required=True, help="folder laid out like the Badin face data")
    p.add_argument("--model", choices=("dfm", "hill", "both"), required=True,
                   help="muscle law: dfm (a lambda* command per muscle), hill (an "
                        "excitation per muscle), or both (into OUT/dfm and OUT/hill, with "
                        "OUT/profile_both.png comparing their final lip profiles)")
    p.add_argument("--out", required=True, type=out_folder,
                   help="output folder (created when missing)")
    p.add_argument("--t-end", type=number(0.0, 100.0, low_open=True), default=None,
                   help="end time (s, > 0 and <= 100; default: the gesture file's)")
    p.add_argument("--dt", type=number(1e-7, 1.0), default=None,
                   help="time step (s, 1e-7 to 1 and <= --t-end; default: the gesture "
                        "file's; dt_min and dt_max keep their ratios to it)")
    p.add_argument("--frame-every", type=count(0, 1_000_000), default=4,
                   help="a GIF frame every N steps (0: no GIF; default 4)")
    p.add_argument("--no-figures", action="store_true", help="no pictures (default: draw them)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar on a terminal)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true",
                       help="replace the results of an earlier run in the output folder (only "
                            "the files the package wrote there)")
    group.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its last checkpoint")
    p.set_defaults(func=run)


def _rank0() -> bool:
    from lambdamuscle._dolfinx import MPI
    return MPI.COMM_WORLD.rank == 0


def run(args: argparse.Namespace) -> int:
    from lambdamuscle.experiments.gestures import (
        GestureFailedError,
        check_gesture,
        run_gesture,
        run_gesture_both,
    )

    try:
        check_gesture(args.name)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    mesh = Path(args.mesh_dir)
    if not mesh.is_dir():
        what = "is a file, not a folder" if mesh.exists() else "does not exist (no such folder)"
        raise UsageError(f"--mesh-dir {args.mesh_dir!r}: {what}; give a folder laid out like "
                         "the Badin face data")
    if args.dt is not None and args.t_end is not None and args.dt > args.t_end:
        raise UsageError(f"--dt {args.dt:g} is larger than --t-end {args.t_end:g}; allowed: "
                         "0 < --dt <= --t-end")
    kw = {"t_end": args.t_end, "dt": args.dt, "overwrite": args.overwrite,
          "resume": args.resume, "progress": False if args.no_progress else None,
          "figures": not args.no_figures, "frame_every": args.frame_every}
    try:
        if args.model == "both":
            both = run_gesture_both(args.name, mesh, args.out, **kw)
            rc = 0
            for law, s in both.items():
                rc = max(rc, _report(args, s, f"{args.out}/{law}"))
            return rc
        s = run_gesture(args.name, mesh, args.model, args.out, **kw)
    except GestureFailedError as exc:
        print(f"lambdamuscle gesture: {exc}", file=sys.stderr)
        return 3
    return _report(args, s, args.out)


def _report(args, s: dict, out) -> int:
    if s["status"] == "interrupted":
        term = s["signal"] == signal.SIGTERM
        if _rank0():
            print(f"lambdamuscle gesture: stopped by {'SIGTERM' if term else 'SIGINT'} at "
                  f"t = {s['time_s']:g} s; continue with --resume", file=sys.stderr)
        return 143 if term else 130
    if _rank0():
        from lambdamuscle.io.progress import print_summary

        print_summary(f"gesture {args.name} ({s['model']})", {
            "upper / lower lip protrusion (mm)":
                f"{1e3 * s['upper_lip_protrusion_m']:.3f} / "
                f"{1e3 * s['lower_lip_protrusion_m']:.3f}",
            "aperture height / width (mm)":
                f"{1e3 * s['aperture_height_m']:.3f} / {1e3 * s['aperture_width_m']:.3f}",
            f"max penetration (mm, {s['penetration_from']})":
                f"{1e3 * s['max_penetration_m']:.4f}",
            "muscles": ", ".join(s["muscles"]) or "none",
            "steps, Newton iterations": f"{s['steps']}, {s['newton_iterations']}",
            "wall time (s)": f"{s['wall_s']:.1f}",
            "outputs": f"{out}/gesture.json, gesture.csv, views.png, profile.png, "
                       "histories.png, gesture.gif",
        })
    return 0
