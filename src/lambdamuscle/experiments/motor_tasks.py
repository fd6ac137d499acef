"""Separate control of position and stiffness by the agonist-antagonist pair (Feldman's R and
C commands), 1D twins and 3D FE pair (``experiments.antagonist``), over an (r, c) grid.

For each (r, c): the equilibrium x (junction displacement / L0, positive when the agonist
lengthens), the joint stiffness K (N/m: 3D from the FE tangent, 1D in closed form) and the
two muscle tensions. The motor tasks read off the grid:

- isometric (position held, co-activation changes): at fixed r, x does not move with c while
  K rises. For the equal-strength pair without passive tissue, both muscles sit at A = c at
  x = r (lambda*_ag = 1 + r - c, lambda*_ant = 1 - r - c, Blemker's f_L symmetric about 1),
  so x = r for every c exactly (1D) and K = (F_ag' + F_ant') / L0 grows like exp(k c);
- isotonic (position changes, global activation does not): at fixed c the total activation
  A_ag + A_ant = 2c and the tension stay (nearly) the same while x follows r;
- unconstrained: both change together (any path in the grid).

The Hill pair beside it (1D, the same tissue in parallel, quasi-static): the activations that
put the Hill pair at the DFM's x with the DFM's tensions,

    a_i = (T_i / A0 - P(lam_i)) / (sigma_max f_L(lam_i)),   lam_ag = 1 + x, lam_ant = 1 - x,

and the stiffness the Hill pair then has at constant activation,
K_H = A0 (sigma_max (a_ag f_L'(1 + x) + a_ant f_L'(1 - x)) + P'(1 + x) + P'(1 - x)) / L0.
With a symmetric f_L (f_L(1 + x) = f_L(1 - x), f_L'(1 - x) = -f_L'(1 + x)) the two
conditions "same x" and "same K" are one linear system in (a_ag, a_ant) with determinant
f_L(1 + x) f_L'(1 - x) + f_L(1 - x) f_L'(1 + x) = 0: no constant activations give both, and
K_H does not depend on the co-activation at all (it is the passive stiffness plus a term fixed
by the position). Hill reaches the DFM's stiffness only with a length-dependent activation,
a_i = a_i0 + g (lam_i - lam_i0) (a stretch reflex of gain g): K = K_H + A0 sigma_max g
(f_L(1 + x) + f_L(1 - x)) / L0; the gain g needed is reported per grid point.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle.experiments.antagonist import (
    AntagonistSettings,
    lumped_pair,
    run_antagonist_1d,
    run_antagonist_3d,
)
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.lumped import LumpedMuscle, force_length_slope
from lambdamuscle.muscle.params import HillParams

COLUMNS = ["r", "c", "dim", "x", "stiffness", "agonist_force", "antagonist_force"]

FIGURE_NOTES = {
    "position_vs_c": "isometric task: x against the co-activation c at each fixed r (1D lines, "
                     "3D markers). Flat: the position is set by r alone, c does not move it.",
    "stiffness_vs_c": "stiffness against c at each r: rises with c (roughly like exp(k c), "
                      "bent down by the maximum-voluntary cap): co-activation sets the "
                      "stiffness without moving the joint.",
    "position_vs_r": "isotonic task: x against r at each fixed c, i.e. at a fixed total "
                     "activation A_ag + A_ant = 2c (and nearly fixed tension, next panel): the "
                     "position follows r while the global activation stays.",
    "tension_vs_r": "the muscles' tension against r at fixed c (1D lines, 3D markers): nearly "
                    "constant -- the isotonic condition.",
    "hill_activations": "the constant Hill activations (agonist solid, antagonist dashed) that "
                        "hold the DFM's positions with the DFM's tensions, against c: both "
                        "must change together in a prescribed way for each task.",
    "hill_gain": "the stretch-reflex gain g = da/dlam a Hill pair needs on top of those "
                 "activations to have the DFM's stiffness: constant activations give a "
                 "stiffness independent of co-activation (symmetric f_L), so the stiffness "
                 "has to come from a length-dependent activation.",
    "claim": "The paper says the DFM gives 'a simple way to simulate such behavior which "
             "would be accounted for by a complex activation dynamics in a Hill-type model'. "
             "Here two numbers (r, c) give the DFM pair's position and stiffness separately "
             "(isometric: x flat in c, K rising; isotonic: x follows r at fixed 2c). The Hill "
             "pair needs, for the same tasks, activations that co-vary with the task and a "
             "length feedback (the gain listed) -- activation dynamics that depends on the "
             "state, which the DFM has built in through its threshold.",
}


@dataclass
class MotorTaskSettings:
    passive: bool = True
    rs: Sequence[float] = (-0.06, -0.03, 0.0, 0.03, 0.06)
    cs: Sequence[float] = (0.02, 0.04, 0.06, 0.08, 0.10)
    dims: tuple[str, ...] = ("1d", "3d")
    #: slender pair (width / L0 = 0.05) with 16 hexahedra per muscle: the 3D junction zone,
    #: where the two muscles' lateral contractions meet, moves x by < 1 % of r
    width: float = 0.0015
    cells_per_muscle: int = 16
    strength_ratio: float = 1.0
    newton: dict = field(default_factory=lambda: {"atol": 1e-9})

    def __post_init__(self) -> None:
        self.rs = tuple(float(r) for r in self.rs)
        self.cs = tuple(float(c) for c in self.cs)
        if len(self.rs) < 1 or len(self.cs) < 2:
            raise ValueError(f"motor-tasks: need at least one r and two c values (got r = "
                             f"{list(self.rs)}, c = {list(self.cs)})")
        if any(not math.isfinite(v) for v in self.rs + self.cs):
            raise ValueError("motor-tasks: r and c must be finite numbers")
        if any(c < 0.0 for c in self.cs):
            raise ValueError(f"motor-tasks: c = {min(self.cs):g} < 0 leaves a dead zone where "
                             "neither muscle acts; allowed c >= 0")
        bad = [d for d in self.dims if d not in ("1d", "3d")]
        if bad or not self.dims:
            raise ValueError(f"motor-tasks: dims = {list(self.dims)!r}; allowed '1d', '3d'")

    def pair(self, r: float, c: float) -> AntagonistSettings:
        return AntagonistSettings(r=r, c=c, passive=self.passive, width=self.width,
                                  cells_per_muscle=self.cells_per_muscle,
                                  strength_ratio=self.strength_ratio, newton=dict(self.newton))


def hill_match(s: AntagonistSettings, x: float, t_ag: float, t_ant: float,
               stiffness: float) -> dict:
    """The Hill pair (the DFM's sigma_max, the same tissue) at the DFM's position x and
    tensions: activations, stiffness at those constant activations, and the stretch-reflex
    gain needed for the DFM's stiffness (module docstring)."""
    m_ag, m_an = lumped_pair(s)
    sm_ag, sm_an = m_ag.params.sigma_max, m_an.params.sigma_max
    A0, L0 = m_ag.area, s.L0
    lam_ag, lam_an = 1.0 + x, 1.0 - x
    fl_ag, fl_an = float(laws.force_length(lam_ag)), float(laws.force_length(lam_an))
    a_ag = (t_ag / A0 - float(m_ag.passive_stress(lam_ag))) / (sm_ag * fl_ag)
    a_an = (t_ant / A0 - float(m_an.passive_stress(lam_an))) / (sm_an * fl_an)
    h_ag = LumpedMuscle(HillParams(sigma_max=sm_ag, activation=min(max(a_ag, 0.0), 1.0)), L0, A0,
                        m_ag.passive)
    h_an = LumpedMuscle(HillParams(sigma_max=sm_an, activation=min(max(a_an, 0.0), 1.0)), L0, A0,
                        m_an.passive)
    k_const = (h_ag.static_stiffness(lam_ag) + h_an.static_stiffness(lam_an)) / L0
    gain = (stiffness - k_const) * L0 / (A0 * (sm_ag * fl_ag + sm_an * fl_an))
    det = (fl_ag * float(force_length_slope(lam_an)) + fl_an * float(force_length_slope(lam_ag)))
    return {"hill_activation_agonist": a_ag, "hill_activation_antagonist": a_an,
            "hill_activations_feasible": bool(0.0 <= a_ag <= 1.0 and 0.0 <= a_an <= 1.0),
            "hill_stiffness_constant_activation_N_per_m": float(k_const),
            "hill_reflex_gain_needed": float(gain),
            "hill_same_x_and_stiffness_determinant": float(det)}


def run_motor_tasks(s: MotorTaskSettings, progress: Callable[[str], None] | None = None
                    ) -> tuple[list[dict], dict]:
    """The grid (rows of tasks.csv, with the Hill match per 1D row) and the tasks.json record."""
    rows: list[dict] = []
    n = len(s.rs) * len(s.cs)
    i = 0
    for r in s.rs:
        for c in s.cs:
            i += 1
            if progress is not None:
                progress(f"motor tasks: r = {r:g}, c = {c:g} ({i} of {n})")
            a = s.pair(r, c)
            if "1d" in s.dims:
                o = run_antagonist_1d(a)
                row = {"r": r, "c": c, "dim": "1d", "x": o["x_1d"],
                       "stiffness": o["stiffness_1d_N_per_m"],
                       "agonist_force": o["tension_agonist_1d_N"],
                       "antagonist_force": o["tension_antagonist_1d_N"]}
                row.update(hill_match(a, row["x"], row["agonist_force"],
                                      row["antagonist_force"], row["stiffness"]))
                rows.append(row)
            if "3d" in s.dims:
                o = run_antagonist_3d(a)
                rows.append({"r": r, "c": c, "dim": "3d", "x": o["x_3d"],
                             "stiffness": o["stiffness_3d_N_per_m"],
                             "agonist_force": o["tension_agonist_N"],
                             "antagonist_force": o["tension_antagonist_N"]})
    return rows, summarise(s, rows)


def _select(rows, **kw) -> list[dict]:
    return [row for row in rows if all(row[k] == v for k, v in kw.items())]


def summarise(s: MotorTaskSettings, rows: list[dict]) -> dict:
    c_lo, c_hi = min(s.cs), max(s.cs)
    per_r = []
    for r in s.rs:
        entry: dict = {"r": r}
        for dim in s.dims:
            sel = _select(rows, r=r, dim=dim)
            xs = np.array([row["x"] for row in sel])
            k = {row["c"]: row["stiffness"] for row in sel}
            entry[f"max_dx_over_c_{dim}"] = float(xs.max() - xs.min())
            entry[f"max_abs_x_minus_r_{dim}"] = float(np.max(np.abs(xs - r)))
            entry[f"stiffness_ratio_{dim}"] = float(k[c_hi] / k[c_lo])
            entry[f"stiffness_N_per_m_{dim}"] = {f"{c:g}": k[c] for c in s.cs}
        if "1d" in s.dims:
            sel = _select(rows, r=r, dim="1d")
            entry["hill"] = [{key: row[key] for key in row if key.startswith("hill_")}
                             | {"c": row["c"]} for row in sel]
        per_r.append(entry)
    per_c = []
    for c in s.cs:
        entry = {"c": c, "total_activation": 2.0 * c}
        for dim in s.dims:
            sel = _select(rows, c=c, dim=dim)
            t = np.array([row["agonist_force"] for row in sel])
            xs = np.array([row["x"] for row in sel])
            rs = np.array([row["r"] for row in sel])
            entry[f"x_range_over_r_{dim}"] = float(xs.max() - xs.min())
            entry[f"dx_dr_{dim}"] = (float(np.polyfit(rs, xs, 1)[0]) if len(rs) > 1
                                     else None)
            spread = float(t.max() - t.min())
            entry[f"tension_relative_spread_{dim}"] = (
                spread / float(t.mean()) if t.mean() > 0.0 else (0.0 if spread == 0.0 else None))
        per_c.append(entry)
    return {"passive": s.passive, "rs": list(s.rs), "cs": list(s.cs), "dims": list(s.dims),
            "strength_ratio": s.strength_ratio, "width_m": s.width,
            "cells_per_muscle": s.cells_per_muscle,
            "per_r": per_r, "per_c": per_c, "figure": FIGURE_NOTES}


def write_motor_tasks(s: MotorTaskSettings, out: Path,
                      progress: Callable[[str], None] | None = None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, rec = run_motor_tasks(s, progress)
    table = CsvTable(out / "tasks.csv", COLUMNS)
    for row in rows:
        table.append([row[k] for k in COLUMNS], flush=False)
    table.flush()
    hill_cols = ["r", "c", "x", "hill_activation_agonist", "hill_activation_antagonist",
                 "hill_stiffness_constant_activation_N_per_m", "hill_reflex_gain_needed"]
    if "1d" in s.dims:
        hill = CsvTable(out / "tasks_hill.csv", hill_cols)
        for row in _select(rows, dim="1d"):
            hill.append([row[k] for k in hill_cols], flush=False)
        hill.flush()
    (out / "tasks.json").write_text(json.dumps(rec, indent=2))
    plot_motor_tasks(s, rows, out / "tasks.png")
    return rec


def plot_motor_tasks(s: MotorTaskSettings, rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    cmap = plt.get_cmap("viridis")
    rcol = {r: cmap(i / max(len(s.rs) - 1, 1)) for i, r in enumerate(s.rs)}
    ccol = {c: plt.get_cmap("plasma")(0.85 * i / max(len(s.cs) - 1, 1))
            for i, c in enumerate(s.cs)}

    def curves(ax, fixed, fixed_vals, xkey, ykey, colours, label):
        for v in fixed_vals:
            for dim, style in (("1d", "-"), ("3d", "x")):
                if dim not in s.dims:
                    continue
                sel = sorted(_select(rows, **{fixed: v, "dim": dim}), key=lambda r: r[xkey])
                ax.plot([r[xkey] for r in sel], [r[ykey] for r in sel], style,
                        color=colours[v], ms=7,
                        label=f"{label} = {v:g}" if dim == s.dims[0] else None)

    ax = axes[0, 0]
    curves(ax, "r", s.rs, "c", "x", rcol, "r")
    ax.set_xlabel("co-activation c")
    ax.set_ylabel("position x (junction displacement / L0)")
    ax.set_title("isometric: position against c at fixed r (flat)")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    curves(ax, "r", s.rs, "c", "stiffness", rcol, "r")
    ax.set_xlabel("co-activation c")
    ax.set_ylabel("joint stiffness (N/m)")
    ax.set_title("stiffness against c at fixed r (rising)")
    ax = axes[0, 2]
    curves(ax, "c", s.cs, "r", "x", ccol, "c")
    ax.plot([min(s.rs), max(s.rs)], [min(s.rs), max(s.rs)], ":", color="0.5", label="x = r")
    ax.set_xlabel("reciprocal command r")
    ax.set_ylabel("position x")
    ax.set_title("isotonic: position against r at fixed total activation 2c")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    curves(ax, "c", s.cs, "r", "agonist_force", ccol, "c")
    ax.set_xlabel("reciprocal command r")
    ax.set_ylabel("tension (N)")
    ax.set_title("tension against r at fixed c (isotonic: nearly constant)")
    hill = _select(rows, dim="1d")
    ax = axes[1, 1]
    ax2 = axes[1, 2]
    if hill:
        for r in s.rs:
            sel = sorted(_select(hill, r=r), key=lambda q: q["c"])
            cs = [q["c"] for q in sel]
            ax.plot(cs, [q["hill_activation_agonist"] for q in sel], "-", color=rcol[r],
                    label=f"r = {r:g}")
            ax.plot(cs, [q["hill_activation_antagonist"] for q in sel], "--", color=rcol[r])
            ax2.plot(cs, [q["hill_reflex_gain_needed"] for q in sel], "o-", color=rcol[r],
                     label=f"r = {r:g}")
        ax.set_xlabel("DFM co-activation c")
        ax.set_ylabel("Hill activation")
        ax.set_title("Hill: activations for the DFM's x and tension\n(agonist solid, "
                     "antagonist dashed)", fontsize=9)
        ax.legend(fontsize=7)
        ax2.set_xlabel("DFM co-activation c")
        ax2.set_ylabel("reflex gain da/dlam")
        ax2.set_title("Hill: length-feedback gain needed for the DFM's stiffness", fontsize=9)
        ax2.legend(fontsize=7)
    else:
        ax.set_axis_off()
        ax2.set_axis_off()
    fig.suptitle(f"agonist-antagonist pair: position and stiffness from (r, c); passive "
                 f"{'on' if s.passive else 'off'} (1D lines, 3D crosses)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
