"""Command trajectories: target values at several times t_i -> the quasi-static inverse at
each (started from the answer at t_(i-1)) -> command tables (t_i, m_i), linear in between ->
a dynamic run of the model driven by them. The dynamic run lags the quasi-static targets by
the body's inertia, damping and the muscles' dynamics (delays, f_V, activation); the plot
(``trajectory.png``) shows target, quasi-static achieved and dynamic achieved over time, and
``trajectory.csv`` the numbers.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.sensitivity import EquilibriumSensitivity
from lambdamuscle.inverse.controls import command_kind
from lambdamuscle.inverse.modelrun import prepare_inverse
from lambdamuscle.inverse.targets import Target
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.modelfile.build import step_control
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.inverse_spec import InverseSpec
from lambdamuscle.modelfile.model import Model
from lambdamuscle.modelfile.runner import prepare
from lambdamuscle.muscle.signals import PiecewiseLinear
from lambdamuscle.solvers.stepping import StepFailedError, run_steps

__all__ = ["drive_dynamic", "inverse_trajectory", "plot_trajectory", "run_trajectory"]


def inverse_trajectory(model: Model, spec: InverseSpec, times: Sequence[float],
                       wanted: dict[str, Sequence[float]], comm=MPI.COMM_WORLD) -> dict:
    """The inverse at each time: {times, wanted, static (achieved), commands, controls,
    reached, active_bounds} (lists over the times)."""
    times = [float(t) for t in times]
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ModelFileError("trajectory times must increase strictly", value=times)
    inv, targets, _ = prepare_inverse(model, spec, comm)
    names = [t.name for t in targets]
    if set(wanted) != set(names):
        raise ModelFileError(f"give the wanted values of every target ({', '.join(names)})",
                             value=sorted(wanted))
    for n in names:
        if len(wanted[n]) != len(times):
            raise ModelFileError(f"target {n}: {len(wanted[n])} values for {len(times)} times")
    out = {"times": times, "wanted": {n: [float(v) for v in wanted[n]] for n in names},
           "static": {n: [] for n in names}, "commands": {m: [] for m in inv.map.muscles},
           "controls": {c.name: [] for c in inv.controls}, "reached": [], "active_bounds": [],
           "forward_solves": 0}
    theta = None
    for i in range(len(times)):
        for t in targets:
            t.wanted = float(wanted[t.name][i])
        res = inv.solve(theta)
        theta = np.array([res.controls[c.name] for c in inv.controls])
        for n in names:
            out["static"][n].append(res.targets[n]["achieved"])
        for m, v in res.commands.items():
            out["commands"][m].append(v)
        for c, v in res.controls.items():
            out["controls"][c].append(v)
        out["reached"].append(res.reached)
        out["active_bounds"].append(res.active_bounds)
    out["forward_solves"] = inv.forward.stats.forward_solves
    out["kinds"] = {t.name: t.kind for t in targets}
    out["_targets"] = targets
    return out


def drive_dynamic(model: Model, times: Sequence[float], commands: dict[str, Sequence[float]],
                  targets: list[Target], comm=MPI.COMM_WORLD) -> dict:
    """A dynamic run of ``model`` (analysis.type = dynamic) with the commands of the named
    muscles following the tables (times, values); the targets' values after each step."""
    if model.spec.analysis.type != "dynamic":
        raise ModelFileError("the trajectory's run needs a dynamic analysis", file=model.file,
                             path=("analysis", "type"), value=model.spec.analysis.type)
    sim = prepare(model, comm)
    fe = {m.muscle.name: m for m in sim.muscles}
    for name, values in commands.items():
        sig = PiecewiseLinear(tuple(times), tuple(values), name=f"{name} command")
        if command_kind(fe[name]) == "lambda_star":
            fe[name].law.signal = sig
            fe[name].law.lambda_star = sig
        else:
            fe[name].law.activation_signal = sig
            fe[name].a_n = float(np.clip(values[0], 0.0, 1.0))
    pr = sim.problem
    pr.set_time(0.0)
    sens = EquilibriumSensitivity(pr, [])
    probes = []
    for t in targets:
        if t.kind == "stiffness":
            continue
        tt = Target(t.name, t.kind, t.node_set, t.component, 0.0, factor=t.factor,
                    minus=t.minus)
        tt.bind(sens)
        probes.append(tt)
    rec = {"time": [0.0], "values": {p.name: [p.value()] for p in probes}}

    def on_step(r) -> None:
        rec["time"].append(r.time)
        for p in probes:
            rec["values"][p.name].append(p.value())

    try:
        summary = run_steps(pr, step_control(model), on_step=on_step)
        rec["newton_iterations"] = summary.newton_iterations
        rec["finished"] = True
    except StepFailedError as exc:
        rec["finished"] = False
        rec["message"] = str(exc)
    sens.destroy()
    return rec


def plot_trajectory(result: dict, path: Path, title: str = "", unit: float = 1e-3,
                    label: str = "mm") -> None:
    """Target, quasi-static achieved and dynamic achieved over time (one panel per target)
    and the commands below."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result["wanted"])
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(6.4, 2.6 * (len(names) + 1)),
                             sharex=True)
    t = np.array(result["times"])
    for ax, n in zip(axes, names, strict=False):
        scale = unit if result["kinds"][n] == "displacement" else 1.0
        lab = label if result["kinds"][n] == "displacement" else "N"
        ax.plot(t, np.array(result["wanted"][n]) / scale, "ko", mfc="none", label="target")
        ax.plot(t, np.array(result["static"][n]) / scale, "k+", ms=9,
                label="quasi-static inverse")
        dyn = result.get("dynamic")
        if dyn is not None and n in dyn["values"]:
            ax.plot(dyn["time"], np.array(dyn["values"][n]) / scale, "C0-",
                    label="dynamic run with the command ramps")
        ax.set_ylabel(f"{n} ({lab})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[-1]
    for m, v in result["commands"].items():
        ax.plot(t, v, "-o", ms=3, label=m)
    ax.set_ylabel("command")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_trajectory(static_model: Model, dynamic_model: Model, spec: InverseSpec,
                   times: Sequence[float], wanted: dict[str, Sequence[float]], out: Path,
                   title: str = "", comm=MPI.COMM_WORLD) -> dict:
    """Inverse at each time on ``static_model``, then ``dynamic_model`` driven by the
    command ramps; writes OUT/trajectory.csv, trajectory.json, trajectory.png."""
    out = Path(out)
    res = inverse_trajectory(static_model, spec, times, wanted, comm)
    targets = res.pop("_targets")
    res["dynamic"] = drive_dynamic(dynamic_model, res["times"], res["commands"], targets, comm)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        names = list(res["wanted"])
        cols = ["time"] + [f"{n}_wanted" for n in names] + [f"{n}_static" for n in names] + \
            [f"{m}_command" for m in res["commands"]]
        table = CsvTable(out / "trajectory.csv", cols)
        for i, t in enumerate(res["times"]):
            table.append([t] + [res["wanted"][n][i] for n in names]
                         + [res["static"][n][i] for n in names]
                         + [res["commands"][m][i] for m in res["commands"]], flush=False)
        table.flush()
        dyn = res["dynamic"]
        dcols = ["time"] + [f"{n}_dynamic" for n in dyn["values"]]
        dtable = CsvTable(out / "trajectory_dynamic.csv", dcols)
        for i, t in enumerate(dyn["time"]):
            dtable.append([t] + [dyn["values"][n][i] for n in dyn["values"]], flush=False)
        dtable.flush()
        (out / "trajectory.json").write_text(json.dumps(res, indent=2))
        plot_trajectory(res, out / "trajectory.png", title)
    return res
