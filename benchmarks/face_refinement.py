"""Mesh convergence of the paper's third figure: lip protrusion on the Badin face as read and
refined uniformly (every cell edge split in 2: 8x the cells, ``mesh.parameters.refine = 2``,
lambdamuscle.mesh.refine), for both laws.

Run: .venv/bin/python benchmarks/face_refinement.py [--work DIR] [--ranks 2] [--refine 2]
     [--analyse-only] [--set KEY=VALUE ...]
Each of the four runs is the bundled fig3 model file (models/data/badin_face_<law>.toml: 1 s,
backward Euler, dt 5 ms, teeth contact) run by ``mpiexec -n RANKS lambdamuscle run`` into
DIR/<law>_refine<r> (a run whose summary.json says finished is not run again), one after
another. Written: benchmarks/results/face_refinement.json (per law and mesh: cells, dofs,
steps, Newton iterations, wall time; final upper / lower lip protrusion (forward positive,
i.e. -u_x of the lip points) and t90 of the upper lip (fig3's definition), and the refined
mesh's change against the base one) and face_refinement.png (the protrusion histories).
Face data: ../shared/data/badin-face or LAMBDAMUSCLE_BADIN_DIR. A run cut short (no
summary.json yet) is compared with the base run at its last time (``compared_at_time_s``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
LAWS = ("dfm", "hill")


def face_dir() -> Path:
    env = os.environ.get("LAMBDAMUSCLE_BADIN_DIR")
    return Path(env) if env else REPO.parent / "shared" / "data" / "badin-face"


def run_one(law: str, refine: int, work: Path, ranks: int, extra: list[str]) -> Path:
    out = work / f"{law}_refine{refine}"
    summary = out / "summary.json"
    if summary.is_file() and json.loads(summary.read_text()).get("status") == "finished":
        print(f"{out}: finished before, kept", flush=True)
        return out
    exe = Path(sys.executable).parent
    cmd = [str(exe / "mpiexec"), "-n", str(ranks), str(exe / "lambdamuscle"), "run",
           f"badin_face_{law}", "--set", f'data_folder="{face_dir()}"',
           "--set", f"mesh.parameters.refine={refine}", "--set", "output.xdmf_every=0",
           *[a for s in extra for a in ("--set", s)], "--out", str(out), "--overwrite",
           "--no-progress"]
    print(" ".join(cmd), flush=True)
    t0 = time.time()
    rc = subprocess.run(cmd).returncode
    print(f"{out}: exit {rc} after {time.time() - t0:.0f} s (load {os.getloadavg()})",
          flush=True)
    return out


def history(out: Path) -> dict:
    import pandas as pd

    from lambdamuscle.experiments.fig3 import t90

    df = pd.read_csv(out / "results.csv")
    try:  # a run still going (or killed) has no summary yet: its history so far
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        s = {"status": "unfinished", "steps": int(df["step"].iloc[-1]),
             "newton_iterations_this_run": int(df["iterations"].sum()),
             "wall_s": None}
    done = s["status"] == "finished"
    t = df["time_s"].to_numpy()
    up, lo = -df["upper_lip_ux_m"].to_numpy(), -df["lower_lip_ux_m"].to_numpy()
    return {"status": s["status"], "cells": s.get("cells"), "dofs": s.get("dofs"),
            "ranks": s.get("ranks"), "steps": s["steps"],
            "newton_iterations": s["newton_iterations_this_run"],
            "wall_s": None if s["wall_s"] is None else round(s["wall_s"], 1),
            "t_end_s": float(t[-1]),
            "final_upper_lip_protrusion_m": float(up[-1]) if done else None,
            "final_lower_lip_protrusion_m": float(lo[-1]) if done else None,
            "last_upper_lip_protrusion_m": float(up[-1]),
            "last_lower_lip_protrusion_m": float(lo[-1]),
            "upper_lip_t90_s": t90(t, up) if done else None,
            "lower_lip_t90_s": t90(t, lo) if done else None,
            "_t": t, "_up": up, "_lo": lo}


def analyse(work: Path, refine: int) -> dict:
    out = {"what": "fig3 protrusion (bundled badin_face_<law>.toml, 1 s) on the Badin face "
                   f"as read (refine 1) and refined (refine {refine}: every cell edge in "
                   f"{refine}); each run's ranks are in runs[...]['ranks']", "runs": {},
           "change": {}}
    hist = {}
    for law in LAWS:
        for r in (1, refine):
            d = work / f"{law}_refine{r}"
            if (d / "results.csv").is_file():
                hist[(law, r)] = history(d)
                out["runs"][f"{law}_refine{r}"] = {k: v for k, v in hist[(law, r)].items()
                                                   if not k.startswith("_")}
        if (law, 1) in hist and (law, refine) in hist:
            b, f = hist[(law, 1)], hist[(law, refine)]
            ch = {"compared_at_time_s": min(b["t_end_s"], f["t_end_s"])}
            ts = f["_t"][(f["_t"] >= 0.02) & (f["_t"] <= b["t_end_s"])][::4]
            ch["relative_difference_upper_lower_by_time"] = [
                [round(float(tt), 4),
                 round(float(np.interp(tt, f["_t"], f["_up"]) / np.interp(tt, b["_t"], b["_up"])
                             - 1), 4),
                 round(float(np.interp(tt, f["_t"], f["_lo"]) / np.interp(tt, b["_t"], b["_lo"])
                             - 1), 4)] for tt in ts]
            if f["status"] != "finished" or b["status"] != "finished":
                # a run cut short: the lips at its last time; no t90 (no final value)
                tc = ch["compared_at_time_s"]
                for k, key in (("_up", "upper_lip"), ("_lo", "lower_lip")):
                    vb = float(np.interp(tc, b["_t"], b[k]))
                    vf = float(np.interp(tc, f["_t"], f[k]))
                    ch[f"{key}_protrusion_relative"] = (vf - vb) / vb
                    ch[f"{key}_protrusion_difference_m"] = vf - vb
                out["change"][law] = ch
                continue
            for k in ("final_upper_lip_protrusion_m", "final_lower_lip_protrusion_m",
                      "upper_lip_t90_s", "lower_lip_t90_s"):
                ch[k.replace("_m", "").replace("_s", "") + "_relative"] = \
                    (f[k] - b[k]) / b[k]
                ch[k + "_difference"] = f[k] - b[k]
            out["change"][law] = ch
    _plot(hist, refine, RESULTS / "face_refinement.png")
    return out


def _plot(hist: dict, refine: int, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lambdamuscle.experiments.fig3 import MODEL_COLOUR, MODEL_LABEL

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.4))
    axes = axs[:2]
    axes[1].sharey(axes[0])
    rel = axs[2]
    for law in LAWS:
        b, f = hist.get((law, 1)), hist.get((law, refine))
        if b is None or f is None:
            continue
        keep = (f["_t"] >= 0.02) & (f["_t"] <= b["t_end_s"])
        tt = f["_t"][keep]
        for key, ls, what in (("_up", "-", "upper"), ("_lo", ":", "lower")):
            r = f[key][keep] / np.interp(tt, b["_t"], b[key]) - 1
            rel.plot(tt, 100 * r, ls, color=MODEL_COLOUR[law],
                     label=f"{MODEL_LABEL[law]}, {what} lip")
    rel.axhline(0, color="0.5", lw=0.6)
    rel.set_title("refined / base - 1 (from t = 0.02 s)")
    rel.set_xlabel("time (s)")
    rel.set_ylabel("protrusion change (%)")
    rel.grid(alpha=0.3)
    if rel.get_lines()[1:]:
        rel.legend(fontsize=7.5)
    for ax, law in zip(axes, LAWS, strict=True):
        for r, ls in ((1, "-"), (refine, "--")):
            h = hist.get((law, r))
            if h is None:
                continue
            cells = f"{h['cells']} cells" if h["cells"] else \
                f"edges split in {refine}, to t = {h['t_end_s']:g} s so far"
            mesh = f"base ({cells})" if r == 1 else f"refined ({cells})"
            ax.plot(h["_t"], 1e3 * h["_up"], ls, color=MODEL_COLOUR[law], lw=1.6,
                    label=f"upper lip, {mesh}")
            ax.plot(h["_t"], 1e3 * h["_lo"], ls, color="0.35", lw=1.2,
                    label=f"lower lip, {mesh}")
            if h["upper_lip_t90_s"] is not None:
                ax.axvline(h["upper_lip_t90_s"], color=MODEL_COLOUR[law], ls=ls, lw=0.7,
                           alpha=0.6)
        ax.set_title(f"{MODEL_LABEL[law]}: protrusion, base vs refined face")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="lower right")
    axes[0].set_ylabel("protrusion (mm, forward positive)")
    fig.text(0.5, 0.01, "thin vertical lines: upper-lip t90", ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=REPO / "out" / "face_refinement")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--refine", type=int, default=2)
    ap.add_argument("--analyse-only", action="store_true")
    ap.add_argument("--set", action="append", default=[], dest="extra")
    ap.add_argument("--note", default="", help="a remark kept in the JSON")
    args = ap.parse_args()
    if shutil.which("mpiexec", path=str(Path(sys.executable).parent)) is None:
        sys.exit("mpiexec not found beside the Python interpreter")
    if not args.analyse_only:
        for r in (1, args.refine):
            for law in LAWS:
                run_one(law, r, args.work, args.ranks, args.extra)
    from lambdamuscle.bench.machine import describe, load_average

    res = analyse(args.work, args.refine)
    res["note"] = args.note
    res["machine"] = describe()
    res["load_average_at_analysis"] = load_average()
    res["date_utc"] = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    (RESULTS / "face_refinement.json").write_text(json.dumps(res, indent=1, default=float))
    print(json.dumps({k: res[k] for k in ("runs", "change")}, indent=1, default=float))


if __name__ == "__main__":
    main()
