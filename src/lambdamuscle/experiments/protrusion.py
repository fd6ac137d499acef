"""Lip protrusion by the orbicularis oris: dynamic runs of a face model with either muscle law.

Tissue: Mooney-Rivlin c10 = 2500 Pa, c20 = 1175 Pa (the Badin face's law), density
1040 kg/m^3, Rayleigh damping C = 19 M + 0.055 K0 (ArtiSynth's values for this face),
implicit backward Euler (ArtiSynth's integrator for the face) with a 5 ms step, mixed u/p/J
elements. The orbicularis oris ring carries the active law along its circumferential fibres:

- Hill: sigma_max = 0.1 MPa, excitation ramp 0 -> 1 over 0.4 s then held (ArtiSynth's
  ``oop_excitation.txt``), first-order activation dynamics (Thelen 2003), f_L and f_V;
- DFM: sigma_max = 0.1 MPa, k = c l0 (c = 112 /m, l0 = 30 mm), reflex delay 10 ms, damping
  mu = 10 ms, command lambda* ramped over 0.4 s from 1 (rest: no force) to
  ``dfm_lambda_final`` and held; the default 0.80 gives a final protrusion comparable to the
  Hill run's on the Badin face (see the fig3 summary for the measured values).

Outputs (OUT/): protrusion.csv (time, upper_lip_dx, lower_lip_dx: x-displacement (m) of the
most anterior midsagittal node of each lip; protrusion is towards -x), displacement.xdmf
(+ .h5: displacement, J, fibre stretch, fibre stress, von Mises every ``write_every`` steps),
final.png (the deformed face with the muscle ring), summary.json.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import fixed
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.io.csv_table import CsvTable
from lambdamuscle.io.progress import StepProgress, print_summary
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.materials.isotropic import MooneyRivlin
from lambdamuscle.models.face_setup import FaceSetup
from lambdamuscle.muscle.fe_muscle import FEMuscle, Muscle
from lambdamuscle.muscle.params import C_LITERATURE, DFMParams, HillParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

MODELS = ("dfm", "hill")


@dataclass
class ProtrusionSettings:
    model: str = "hill"
    t_end: float = 1.0
    dt: float = 0.005
    scheme: str = "backward-euler"
    density: float = 1040.0
    rayleigh_alpha: float = 19.0
    rayleigh_beta: float = 0.055
    c10: float = 2500.0
    c20: float = 1175.0
    kappa: float = 1.0e6
    sigma_max: float = 1.0e5
    ramp_time: float = 0.4
    dfm_lambda_final: float = 0.80
    dfm_l0: float = 0.03
    dfm_delay: float = 0.01
    dfm_mu: float = 0.01
    write_every: int = 10
    show_progress: bool = True
    newton: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r}: allowed {', '.join(MODELS)}")
        for name in ("t_end", "dt", "density", "sigma_max", "ramp_time", "kappa"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)} must be > 0")

    def law(self):
        ramp = [(0.0, 0.0), (self.ramp_time, 1.0), (max(self.t_end, self.ramp_time) + 1.0, 1.0)]
        if self.model == "hill":
            return HillParams(smax=self.sigma_max, excitation=ramp, name="orbicularis oris")
        lam = [(t, 1.0 + (self.dfm_lambda_final - 1.0) * v) for t, v in ramp]
        return DFMParams(sigma_max=self.sigma_max, k=C_LITERATURE * self.dfm_l0,
                         lambda_star=lam, delay=self.dfm_delay, mu=self.dfm_mu,
                         name="orbicularis oris")


class LipProbe:
    """x-displacement of given mesh nodes (serial or parallel)."""

    def __init__(self, problem: SolidProblem, points: np.ndarray):
        sub = problem.W.sub(0).sub(0) if problem.mixed else problem.W.sub(0)
        V, self.mapping = collapse(sub)
        x = V.tabulate_dof_coordinates()
        owned = V.dofmap.index_map.size_local
        self.local = []
        for p in points:
            d = np.linalg.norm(x[:owned] - p, axis=1)
            i = int(np.argmin(d)) if owned else -1
            self.local.append(i if owned and d[i] < 1e-9 else -1)
        self.problem = problem

    def values(self) -> list[float]:
        comm = self.problem.mesh.comm
        arr = self.problem.w.x.array
        out = []
        for i in self.local:
            v = float(arr[self.mapping[i]]) if i >= 0 else 0.0
            out.append(comm.allreduce(v, op=MPI.SUM))
        return out


def build_problem(setup: FaceSetup, s: ProtrusionSettings, comm=MPI.COMM_WORLD):
    fm = create_fe_mesh(setup.mesh, comm)
    tissue = MooneyRivlin(c10=s.c10, c20=s.c20, kappa=s.kappa)
    bcs = [bc for name in setup.fixed_sets for bc in fixed(name)]
    newton = NewtonOptions(**s.newton) if s.newton else NewtonOptions(rtol=1e-8)
    pr = SolidProblem(fm, [MaterialRegion(setup.tissue_set, tissue),
                           MaterialRegion(setup.muscle_set, tissue)],
                      dirichlet=bcs, newton=newton)
    muscle = FEMuscle(pr, Muscle("orbicularis_oris", setup.muscle_set, s.law()), dynamic=True)
    dyn = Dynamics(pr, s.density, scheme=s.scheme, rayleigh_alpha=s.rayleigh_alpha,
                   rayleigh_beta=s.rayleigh_beta, initial_acceleration="zero")
    return pr, muscle, dyn


def run_protrusion(setup: FaceSetup, s: ProtrusionSettings, out: str | Path) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    pr, muscle, dyn = build_problem(setup, s)
    t0 = time.perf_counter()
    pr.build()
    compile_s = time.perf_counter() - t0
    pts = setup.mesh.points[[setup.upper_lip_node, setup.lower_lip_node]]
    probe = LipProbe(pr, pts)
    table = CsvTable(out / "protrusion.csv", ["time", "upper_lip_dx", "lower_lip_dx"])
    table.append([0.0, 0.0, 0.0])
    series = XdmfSeries(pr, out / "displacement.xdmf")
    series.write(0.0)
    state = {"n": 0}

    def on_step(rec) -> None:
        up, lo = probe.values()
        table.append([rec.time, up, lo])
        state["n"] += 1
        if state["n"] % s.write_every == 0 or rec.time >= s.t_end - 1e-12:
            series.write(rec.time)

    control = StepControl(t_end=s.t_end, dt=s.dt, dt_max=s.dt, dt_min=s.dt / 64)
    title = f"{setup.name} / {s.model}"
    if s.show_progress:
        with StepProgress(title, s.t_end) as bar:
            summary = run_steps(pr, control, on_step=lambda r: (on_step(r), bar.step(r)))
    else:
        summary = run_steps(pr, control, on_step=on_step)
    series.close()
    final = np.array(table.rows[-1][1:])
    slow = summary.slowest()
    info = {
        "face": setup.name, "model": s.model, "cells": setup.mesh.num_cells,
        "dofs": pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs,
        "steps": len(summary.steps), "failed_attempts": summary.failed_attempts,
        "newton_iterations": summary.newton_iterations,
        "compile_s": compile_s, "wall_s": time.perf_counter() - wall0,
        "slowest_step": {"time": slow.time, "wall_s": slow.wall, "iterations": slow.iterations}
        if slow else None,
        "final_upper_lip_dx_m": float(final[0]), "final_lower_lip_dx_m": float(final[1]),
        "settings": asdict(s) | {"newton": s.newton},
    }
    _final_shape(pr, setup, out)
    (out / "summary.json").write_text(json.dumps(info, indent=2, default=str))
    if pr.mesh.comm.rank == 0:
        print_summary(f"{title}: summary", {
            "steps": info["steps"], "Newton iterations": info["newton_iterations"],
            "cut-backs": info["failed_attempts"], "wall time (s)": f"{info['wall_s']:.1f}",
            "form compilation (s)": f"{compile_s:.1f}",
            "slowest step": f"t = {slow.time:.3f} s, {slow.wall:.2f} s, {slow.iterations} it."
            if slow else "-",
            "final upper lip dx (mm)": f"{1e3 * final[0]:.3f}",
            "final lower lip dx (mm)": f"{1e3 * final[1]:.3f}",
        })
    return info


def final_displacement(pr: SolidProblem) -> tuple[np.ndarray, np.ndarray]:
    """(points, displacement) at the displacement dofs (serial)."""
    V, mapping = collapse(pr.W.sub(0) if pr.mixed else pr.W)
    x = V.tabulate_dof_coordinates()
    u = pr.w.x.array[mapping].reshape(-1, 3) if pr.mixed else pr.w.x.array.reshape(-1, 3)
    return x, u


def _final_shape(pr: SolidProblem, setup: FaceSetup, out: Path) -> None:
    if pr.mesh.comm.size > 1:
        return
    x, u = final_displacement(pr)
    np.savez_compressed(out / "final_state.npz", points=x, displacement=u)
    try:
        from lambdamuscle.io.render import render_face
        render_face(setup, x, u, out / "final.png", title=f"{setup.name}: final shape")
    except Exception as exc:  # rendering is a convenience: report, never lose the run
        print(f"final.png not rendered: {exc}")
