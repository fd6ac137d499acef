"""Both muscle models drive the same face (the paper's third figure): the final shapes are
alike, the time histories differ. Runs DFM and Hill and writes, in SI units with protrusion
forward positive:

    fig3.json            dfm_final_protrusion_m, hill_final_protrusion_m (upper lip),
                         dfm/hill_final_lower_lip_protrusion_m, max_shape_distance_m (largest
                         node distance between the two final shapes), dfm_t90_s, hill_t90_s
                         (time to 90 % of the final upper-lip protrusion)
    fig3_protrusion.csv  model, time_s, upper_lip_protrusion_m, lower_lip_protrusion_m
    fig3.png             the commands (DFM lambda*, Hill excitation) over time, and both
                         lips' protrusion for both laws
    fig3_shapes.png      front and side views of both final shapes with the rest outline
    fig3_profile.png     the midsagittal lip profile at rest and at the end, both laws
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.experiments.protrusion import (
    ProtrusionSettings,
    command_ramp_time,
    dfm_final_lambda,
    run_protrusion,
)
from lambdamuscle.io.csv_table import CsvTable, clean_json
from lambdamuscle.models.face_setup import FaceSetup


def t90(times: np.ndarray, protrusion: np.ndarray) -> float:
    """First time at which the protrusion reaches 90 % of its final value."""
    final = protrusion[-1]
    if final == 0.0:
        return float("nan")
    reached = np.flatnonzero(protrusion / final >= 0.9)
    if len(reached) == 0:
        return float("nan")
    j = reached[0]
    if j == 0:
        return float(times[0])
    p0, p1 = protrusion[j - 1] / final, protrusion[j] / final
    return float(times[j - 1] + (0.9 - p0) / (p1 - p0) * (times[j] - times[j - 1]))


MODEL_LABEL = {"dfm": "DFM", "hill": "Hill"}
#: Okabe-Ito colours (colour-blind safe)
MODEL_COLOUR = {"dfm": "#D55E00", "hill": "#0072B2"}


def _history(table_path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, upper, lower lip protrusion) of a protrusion.csv."""
    data = np.genfromtxt(table_path, delimiter=",", names=True)
    return (np.atleast_1d(data["time_s"]), np.atleast_1d(data["upper_lip_protrusion_m"]),
            np.atleast_1d(data["lower_lip_protrusion_m"]))


def run_fig3(setup: FaceSetup, base: ProtrusionSettings, out: str | Path,
             dfm_lambda_final: float | None = None, overwrite: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for model in ("dfm", "hill"):
        s = replace(base, model=model)
        if model == "dfm" and dfm_lambda_final is not None:
            s = replace(s, dfm_lambda_final=dfm_lambda_final)
        results[model] = run_protrusion(setup, s, out / model, overwrite=overwrite)
    comm = MPI.COMM_WORLD
    summary = _summarise(setup, base, out, results, dfm_lambda_final) if comm.rank == 0 \
        else None
    return comm.bcast(summary, root=0)  # the files and pictures are rank 0's


def _summarise(setup: FaceSetup, base: ProtrusionSettings, out: Path, results: dict,
               dfm_lambda_final: float | None) -> dict:
    """fig3.json, fig3_protrusion.csv and the pictures from both runs' files (one rank)."""
    hist = {m: _history(out / m / "protrusion.csv") for m in results}
    states = {m: np.load(out / m / "final_state.npz") for m in results}
    dist = np.linalg.norm(states["dfm"]["displacement"] - states["hill"]["displacement"],
                          axis=1)
    summary = {
        "face": setup.name,
        "dfm_final_protrusion_m": float(hist["dfm"][1][-1]),
        "hill_final_protrusion_m": float(hist["hill"][1][-1]),
        "dfm_final_lower_lip_protrusion_m": float(hist["dfm"][2][-1]),
        "hill_final_lower_lip_protrusion_m": float(hist["hill"][2][-1]),
        "max_shape_distance_m": float(dist.max()),
        "dfm_t90_s": t90(*hist["dfm"][:2]),
        "hill_t90_s": t90(*hist["hill"][:2]),
        "dfm_lambda_final": dfm_final_lambda(setup, replace(base, model="dfm"))
        if dfm_lambda_final is None else dfm_lambda_final,
        "ramp_time_s": command_ramp_time(setup, base),
        "wall_s": {m: r["wall_s"] for m, r in results.items()},
    }
    (out / "fig3.json").write_text(json.dumps(clean_json(summary), indent=2))
    table = CsvTable(out / "fig3_protrusion.csv",
                     ["model", "time_s", "upper_lip_protrusion_m", "lower_lip_protrusion_m"])
    for m, (t, up, lo) in hist.items():
        for a, b, c in zip(t, up, lo, strict=True):
            table.append([m, float(a), float(b), float(c)], flush=False)
    table.flush()
    _plot(hist, summary, out / "fig3.png")
    shapes = [(MODEL_LABEL[m], states[m]["points"], states[m]["displacement"])
              for m in results]
    try:
        from lambdamuscle.io.render import plot_midsagittal_profile, render_views
        render_views(setup, shapes, out / "fig3_shapes.png",
                     title=f"{setup.name}: final shapes")
        plot_midsagittal_profile(setup, shapes, out / "fig3_profile.png",
                                 colours=[MODEL_COLOUR[m] for m in results])
    except Exception as exc:
        print(f"fig3_shapes.png / fig3_profile.png not rendered: {exc}")
    return summary


def commands(ramp_time: float, lambda_final: float, t: np.ndarray):
    """The two commands of the runs over t (ramps to ``ramp_time``, then held): DFM
    lambda*(t) from 1 to ``lambda_final`` and Hill excitation u(t) from 0 to 1."""
    ramp = np.clip(t / ramp_time, 0.0, 1.0)
    return 1.0 + (lambda_final - 1.0) * ramp, ramp


def _plot(hist, summary, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (axc, ax) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                  gridspec_kw={"height_ratios": [1, 2.4]})
    t_end = max(float(h[0][-1]) for h in hist.values())
    t = np.linspace(0.0, t_end, 400)
    ramp_time = summary["ramp_time_s"]
    lam, u = commands(ramp_time, summary["dfm_lambda_final"], t)
    axc.plot(t, lam, color=MODEL_COLOUR["dfm"], label="DFM threshold λ*")
    axc.set_ylabel("λ*")
    axc.set_ylim(min(lam.min(), 1.0) - 0.05, 1.05)
    axu = axc.twinx()
    axu.plot(t, u, color=MODEL_COLOUR["hill"], ls="--", label="Hill excitation u")
    axu.set_ylabel("u")
    axu.set_ylim(-0.05, 1.05)
    lines = axc.get_lines() + axu.get_lines()
    axc.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="lower center",
               bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    for m in ("dfm", "hill"):
        tm, up, lo = hist[m]
        lab = MODEL_LABEL[m]
        # the lower lip wide and pale under the upper one: visible where they coincide
        ax.plot(tm, 1e3 * up, color=MODEL_COLOUR[m], lw=1.4, zorder=3,
                label=f"{lab}, upper lip")
        ax.plot(tm, 1e3 * lo, color=MODEL_COLOUR[m], ls=(0, (4, 3)), lw=3.0, alpha=0.5,
                zorder=2, label=f"{lab}, lower lip")
        t9 = summary[f"{m}_t90_s"]
        if np.isfinite(t9):
            ax.plot([t9], [1e3 * np.interp(t9, tm, up)], "o", color=MODEL_COLOUR[m], ms=5,
                    label=f"{lab} upper lip t90 = {t9:.3f} s")
    ramp_end = min(ramp_time, t_end)
    for a in (axc, ax):
        a.axvspan(0.0, ramp_end, color="0.94", zorder=0)
        if ramp_time <= t_end:
            a.axvline(ramp_time, color="0.5", lw=0.8, ls=":")
    ax.text(0.5 * ramp_end, 0.97, f"commands ramp (0 to {ramp_time:g} s)",
            transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=8,
            color="0.35")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("lip protrusion (mm, forward > 0)")
    ax.set_title(f"lip protrusion by the orbicularis oris ({summary['face']})")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, 0.92))
    ax.set_xlim(0.0, t_end)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
