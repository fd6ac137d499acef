"""Isometric contraction of a fusiform muscle (Blemker law): the demo experiment.

t in [0, 1]: the tendon end x = L is pulled to stretch ``pre_stretch`` (passive);
t in [1, 2]: held there while the activation ramps 0 -> 1; the tendon force rises from the
passive force by about smax * f_a(lam) * (cross-section area).
Writes OUT/demo.xdmf (displacement, J, fibre stretch, fibre stress, von Mises),
OUT/tendon_force.csv and OUT/tendon_force.png.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.progress import StepProgress
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.mesh.generators import fusiform_muscle_mesh
from lambdamuscle.solvers.stepping import StepControl, run_steps


@dataclass
class DemoSettings:
    out: Path = Path("out/demo")
    resolution: int = 2
    pre_stretch: float = 1.1
    length: float = 0.04
    radius_mid: float = 0.006
    radius_end: float = 0.003


def run_isometric_demo(s: DemoSettings) -> dict:
    s.out.mkdir(parents=True, exist_ok=True)
    r = max(1, int(s.resolution))
    md = fusiform_muscle_mesh(s.length, s.radius_mid, s.radius_end, n_axial=6 * r,
                              n_radial=r, n_circ=4 * r)
    fm = create_fe_mesh(md)
    material = Blemker(g1=500.0, g2=500.0, kappa=1e6, p1=0.05, p2=6.6, lofl=1.0, lam_max=1.4,
                       smax=3e5, activation=0.0)
    L = s.length

    def pull(t: float) -> float:
        return (s.pre_stretch - 1.0) * L * min(t, 1.0)

    def activation(t: float) -> float:
        return float(np.clip(t - 1.0, 0.0, 1.0))

    problem = SolidProblem(
        fm, [MaterialRegion("all", material)],
        dirichlet=[Dirichlet("xmin", 0), Dirichlet("xmin", 1), Dirichlet("xmin", 2),
                   Dirichlet("xmax", 0, pull), Dirichlet("xmax", 1), Dirichlet("xmax", 2)],
    )
    problem.schedule_parameter(0, "activation", activation)
    t0 = time.perf_counter()
    problem.build()
    compile_s = time.perf_counter() - t0
    table = CsvTable(s.out / "tendon_force.csv",
                     ["time", "stretch", "activation", "tendon_force_N"])
    series = XdmfSeries(problem, s.out / "demo.xdmf")

    def on_step(rec) -> None:
        f = problem.reaction_force("xmax")[0]
        table.append([rec.time, 1.0 + pull(rec.time) / L, activation(rec.time), float(f)])
        series.write(rec.time)

    control = StepControl(t_end=2.0, dt=0.1, dt_max=0.1, must_points=[1.0])
    with StepProgress("demo: isometric contraction", control.t_end) as progress:
        summary = run_steps(problem, control, on_step=lambda rec: (on_step(rec),
                            progress.step(rec)))
    series.close()
    _plot(table, s.out / "tendon_force.png")
    info = {
        "cells": md.num_cells,
        "steps": len(summary.steps),
        "newton_iterations": summary.newton_iterations,
        "compile_s": compile_s,
        "wall_s": summary.wall,
        "passive_force_N": next(row[3] for row in table.rows if abs(row[0] - 1.0) < 1e-9),
        "active_force_N": table.rows[-1][3],
    }
    from lambdamuscle.io.progress import print_summary
    print_summary("demo summary", {
        "cells": info["cells"], "steps": info["steps"],
        "Newton iterations": info["newton_iterations"],
        "form compilation (s)": f"{compile_s:.2f}", "solve wall time (s)": f"{summary.wall:.2f}",
        "passive tendon force at stretch (N)": f"{info['passive_force_N']:.4g}",
        "tendon force at full activation (N)": f"{info['active_force_N']:.4g}",
        "outputs": f"{s.out}/demo.xdmf, tendon_force.csv, tendon_force.png",
    })
    return info


def _plot(table: CsvTable, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.array(table.rows, dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(data[:, 0], data[:, 3], "o-", ms=3)
    ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("time (pseudo)")
    ax.set_ylabel("tendon force (N)")
    ax.set_title("fusiform muscle: passive stretch, then activation 0 -> 1")
    ax.text(0.5, 0.95, "stretch", transform=ax.get_xaxis_transform(), ha="center", va="top")
    ax.text(1.5, 0.95, "activation", transform=ax.get_xaxis_transform(), ha="center", va="top")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
