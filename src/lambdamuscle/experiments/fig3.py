"""Figure 3: both muscle models drive the same face; the final shapes are alike, the time
histories differ. Runs DFM and Hill, plots both protrusion histories, renders both final
shapes side by side, and writes fig3.json:

    dfm_final_protrusion_m, hill_final_protrusion_m   final -upper_lip_dx (> 0: forward)
    max_shape_distance_m                              largest node distance between the two
                                                      final shapes
    dfm_t90_s, hill_t90_s                             time to 90 % of the final protrusion
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from lambdamuscle.experiments.protrusion import (
    ProtrusionSettings,
    dfm_final_lambda,
    run_protrusion,
)
from lambdamuscle.io.csv_table import CsvTable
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


def _history(table_path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = np.genfromtxt(table_path, delimiter=",", names=True)
    return np.atleast_1d(data["time"]), -np.atleast_1d(data["upper_lip_dx"])


def run_fig3(setup: FaceSetup, base: ProtrusionSettings, out: str | Path,
             dfm_lambda_final: float | None = None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for model in ("dfm", "hill"):
        s = replace(base, model=model)
        if model == "dfm" and dfm_lambda_final is not None:
            s = replace(s, dfm_lambda_final=dfm_lambda_final)
        results[model] = run_protrusion(setup, s, out / model)
    hist = {m: _history(out / m / "protrusion.csv") for m in results}
    states = {m: np.load(out / m / "final_state.npz") for m in results}
    dist = np.linalg.norm(states["dfm"]["displacement"] - states["hill"]["displacement"],
                          axis=1)
    summary = {
        "face": setup.name,
        "dfm_final_protrusion_m": float(hist["dfm"][1][-1]),
        "hill_final_protrusion_m": float(hist["hill"][1][-1]),
        "max_shape_distance_m": float(dist.max()),
        "dfm_t90_s": t90(*hist["dfm"]),
        "hill_t90_s": t90(*hist["hill"]),
        "dfm_lambda_final": dfm_final_lambda(setup, replace(base, model="dfm"))
        if dfm_lambda_final is None else dfm_lambda_final,
        "wall_s": {m: r["wall_s"] for m, r in results.items()},
    }
    (out / "fig3.json").write_text(json.dumps(summary, indent=2))
    table = CsvTable(out / "fig3_protrusion.csv", ["model", "time", "protrusion_m"])
    for m, (t, p) in hist.items():
        for a, b in zip(t, p, strict=True):
            table.append([m, float(a), float(b)], flush=False)
    table.flush()
    _plot(hist, summary, out / "fig3.png")
    try:
        from lambdamuscle.io.render import render_face
        render_face(setup, states["dfm"]["points"], states["dfm"]["displacement"],
                    out / "fig3_shapes.png", title="DFM: final shape",
                    others=[("Hill: final shape", states["hill"]["points"],
                             states["hill"]["displacement"])])
    except Exception as exc:
        print(f"fig3_shapes.png not rendered: {exc}")
    return summary


def _plot(hist, summary, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for m, col in (("dfm", "tab:red"), ("hill", "tab:blue")):
        t, p = hist[m]
        ax.plot(t, 1e3 * p, color=col, label=f"{m.upper()} (t90 = {summary[f'{m}_t90_s']:.3f} s)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("upper lip protrusion (mm, forward > 0)")
    ax.set_title(f"Figure 3: lip protrusion by the orbicularis oris ({summary['face']})")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
