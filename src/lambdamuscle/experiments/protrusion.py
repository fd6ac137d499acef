"""Lip protrusion by the orbicularis oris: dynamic runs of a face model with either muscle law.

Tissue: Mooney-Rivlin c10 = 2500 Pa, c20 = 1175 Pa (the Badin face's law), density
1040 kg/m^3, Rayleigh damping C = 19 M + 0.055 K0 (ArtiSynth's values for this face),
implicit backward Euler (ArtiSynth's integrator for the face) with a 5 ms step, mixed u/p/J
elements; Newton to rtol 1e-8 with a kept tangent and Broyden updates (``tangent =
"broyden"`` of :mod:`lambdamuscle.solvers.newton`: the factorisation is kept across
iterations and steps while |R| halves per iteration; at dt = 5 ms the tangent is dominated by
M / dt^2 and the Rayleigh term (beta / dt) K0 and changes little). Measured on the Badin face,
first 0.1 s, Hill, 1 rank: 52.6 s with a fresh tangent per iteration (90 iterations), 11.2 s
lagged (183 iterations, 10 factorisations), 8.9 s with Broyden (148, 8); lip displacements
equal to 1e-10 relative. ``newton={"tangent": "full"}`` restores full Newton.

The orbicularis oris ring carries the active law along its circumferential fibres:

- Hill: sigma_max = 0.1 MPa, excitation ramp 0 -> 1 over 0.4 s then held (ArtiSynth's
  ``oop_excitation.txt``), first-order activation dynamics (Thelen 2003), f_L and f_V;
- DFM: sigma_max = 0.1 MPa, k = c l0 (c = 112 /m, l0 = 30 mm), reflex delay 10 ms, damping
  mu = 10 ms, command lambda* ramped over 0.4 s from 1 (rest: no force) to
  ``dfm_lambda_final`` and held. The default 0.65 is calibrated on the Badin face (teeth
  contact, 1 s): final upper / lower lip dx -1.55 / -2.92 mm with 0.80, -2.39 / -4.29 mm with
  0.70, -2.67 / -4.75 mm with 0.66, against Hill's -2.77 / -5.07 mm (fig3.json has the
  values of the default).

Teeth (``teeth``, default: the face model's, ``"contact"`` for the Badin face): the face mesh
holds no teeth, and its lips' mucosal surface (the free lip nodes' exterior faces facing
backwards, n_x > 0.5) would be free to move into them: the rings curve forward along the
dental arch and, contracting, straighten and pull the lips back through where the teeth are.

- ``"contact"``: a rigid, frictionless, one-sided support at the reference position of that
  surface (:class:`~lambdamuscle.fem.boundary.UnilateralSupport`): penalty energy
  int 1/2 k [u . N]_+^2 dA over its facets, N the facet's reference outward normal. N rather
  than e_x: the surface follows the curved dental arch (its lateral facets face back and
  sideways), so u . N is the gap to the arch (linearised: slips of a few mm against arch
  radii of ~2-3 cm) and sliding along the arch stays free; e_x would block sliding there.
  k = ``teeth_penalty_factor`` * E / h, E = 6 c10 (the tissue's small-strain Young's modulus,
  15 kPa), h = sqrt(mean facet area): a contact pressure p penetrates by
  g = p / k = (p / E) h / factor. The default factor 100 gives k = 5.7e8 Pa/m on the Badin
  face (h = 2.6 mm). Measured (Hill, 0.6 s in 20 ms steps): largest penetration 0.021 mm
  with factor 1000, 0.19 mm with factor 100 (pressure peaks where the ring wraps round the
  arch's lateral part), lip displacements within 0.005 mm of each other. At the face
  command's dt = 5 ms (Hill, first 0.25 s, Broyden tangent, 1 rank, idle machine): factor
  100 / 300 / 1000 took 18.9 / 27.1 / 45.4 s (15 / 39 / 78 factorisations: a stiffer penalty
  changes the tangent more when contact opens or closes), final penetration 0.094 / 0.035 /
  0.011 mm, upper lip dx -0.9409 / -0.9377 / -0.9372 mm. The support stands for teeth under
  gums and mucosa, themselves soft; a 0.1-0.2 mm compliance moves the lips by 0.3 % and
  makes the run 1.4x (2.4x) faster than factor 300 (1000). The penalty acts at the facet
  vertices (vertex quadrature);
- ``"hold-x"``: those nodes held in x (both ways: the lip cannot leave the teeth either);
- ``"none"``: free (the behaviour before the support existed).

Outputs (OUT/), SI units, protrusion forward positive (-x on the face models):
protrusion.csv (time_s, upper_lip_protrusion_m, lower_lip_protrusion_m: -u_x of the most
anterior midsagittal node of each lip), displacement.xdmf (+ .h5: displacement, J, fibre
stretch, fibre stress, von Mises every ``write_every`` steps, see :mod:`lambdamuscle.io.xdmf`),
final.png (front and side views of the final shape with the rest outline), summary.json
(the settings with the teeth mode used and the settings' units; with "contact": the penalty,
the largest penetration over the run and at the end, the final support force).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import UnilateralSupport, fixed
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem, collapse
from lambdamuscle.io.csv_table import CsvTable, clean_json
from lambdamuscle.io.progress import StepProgress, print_summary
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.materials.isotropic import MooneyRivlin
from lambdamuscle.models.face_setup import TEETH, FaceSetup
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import C_LITERATURE, DFMParams, HillParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

MODELS = ("dfm", "hill")
#: protrusion.csv: time and forward (-x) displacement of the lip points, SI
PROTRUSION_COLUMNS = ["time_s", "upper_lip_protrusion_m", "lower_lip_protrusion_m"]
#: units of the ProtrusionSettings fields (summary.json)
SETTINGS_UNITS = {"t_end": "s", "dt": "s", "density": "kg/m^3", "rayleigh_alpha": "1/s",
                  "rayleigh_beta": "s", "c10": "Pa", "c20": "Pa", "kappa": "Pa",
                  "sigma_max": "Pa", "ramp_time": "s", "dfm_lambda_final": "1",
                  "dfm_l0": "m", "dfm_delay": "s", "dfm_mu": "s", "write_every": "steps",
                  "teeth_penalty_factor": "1"}
#: Newton settings of the protrusion runs (``ProtrusionSettings.newton`` overrides them)
FACE_NEWTON = {"rtol": 1e-8, "tangent": "broyden"}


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
    dfm_lambda_final: float = 0.65
    dfm_l0: float = 0.03
    dfm_delay: float = 0.01
    dfm_mu: float = 0.01
    write_every: int = 10
    show_progress: bool = True
    newton: dict = field(default_factory=dict)
    #: stand-in for the teeth: "contact", "hold-x", "none"; None: the face model's default
    teeth: str | None = None
    #: teeth contact penalty k = factor * 6 c10 / h (h: the support facets' size, m)
    teeth_penalty_factor: float = 100.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r}: allowed {', '.join(MODELS)}")
        if self.teeth is not None and self.teeth not in TEETH:
            raise ValueError(f"teeth = {self.teeth!r}: allowed {', '.join(TEETH)}")
        if not self.teeth_penalty_factor > 0:
            raise ValueError(f"teeth_penalty_factor = {self.teeth_penalty_factor} must be > 0")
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


def teeth_mode(setup: FaceSetup, s: ProtrusionSettings) -> str:
    """The teeth stand-in of a run: the settings' choice, else the face model's."""
    teeth = setup.teeth if s.teeth is None else s.teeth
    if teeth != "none" and setup.teeth_set is None:
        raise ValueError(f"teeth = {teeth!r}: the face model {setup.name!r} has no teeth-side "
                         "surface (use teeth = 'none')")
    return teeth


def build_problem(setup: FaceSetup, s: ProtrusionSettings, comm=MPI.COMM_WORLD):
    fm = create_fe_mesh(setup.mesh, comm)
    tissue = MooneyRivlin(c10=s.c10, c20=s.c20, kappa=s.kappa)
    bcs = [bc for name in setup.fixed_sets for bc in fixed(name)]
    teeth = teeth_mode(setup, s)
    if teeth == "hold-x":
        bcs += fixed(setup.teeth_set, (0,))
    newton = NewtonOptions(**(FACE_NEWTON | s.newton))
    supports = []
    if teeth == "contact":
        supports.append(UnilateralSupport(setup.teeth_set, normal="facet", modulus=6.0 * s.c10,
                                          factor=s.teeth_penalty_factor,
                                          facing=setup.teeth_facing, name="teeth"))
    pr = SolidProblem(fm, [MaterialRegion(setup.tissue_set, tissue),
                           MaterialRegion(setup.muscle_set, tissue)],
                      dirichlet=bcs, supports=supports, newton=newton,
                      muscles=[Muscle("orbicularis_oris", setup.muscle_set, s.law())],
                      dynamics=Dynamics(s.density, scheme=s.scheme,
                                        rayleigh_alpha=s.rayleigh_alpha,
                                        rayleigh_beta=s.rayleigh_beta,
                                        initial_acceleration="zero"))
    return pr, pr.muscles[0], pr.dynamics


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
    table = CsvTable(out / "protrusion.csv", PROTRUSION_COLUMNS)
    table.append([0.0, 0.0, 0.0])
    series = XdmfSeries(pr, out / "displacement.xdmf")
    series.write(0.0)
    state = {"n": 0, "penetration": 0.0}
    teeth = teeth_mode(setup, s)
    contact = teeth == "contact"

    def on_step(rec) -> None:
        up, lo = probe.values()
        table.append([rec.time, -up, -lo])  # forward (-x) positive
        state["n"] += 1
        if contact:
            state["penetration"] = max(state["penetration"], pr.support_penetration(0))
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
        "slowest_step": {"time_s": slow.time, "wall_s": slow.wall,
                         "iterations": slow.iterations}
        if slow else None,
        "final_upper_lip_protrusion_m": float(final[0]),
        "final_lower_lip_protrusion_m": float(final[1]),
        "teeth": teeth,
        "settings": asdict(s) | {"newton": s.newton, "teeth": teeth},
        "settings_units": SETTINGS_UNITS,
    }
    if contact:
        info |= {"teeth_penalty_Pa_per_m": pr.support_info[0]["penalty"],
                 "teeth_facet_size_m": pr.support_info[0]["h"],
                 "teeth_max_penetration_m": state["penetration"],
                 "teeth_final_penetration_m": max(pr.support_penetration(0), 0.0),
                 "teeth_final_force_N": pr.support_force(0)}
    _final_shape(pr, setup, out, {"dfm": "DFM", "hill": "Hill"}[s.model])
    (out / "summary.json").write_text(json.dumps(clean_json(info), indent=2, default=str))
    if pr.mesh.comm.rank == 0:
        print_summary(f"{title}: summary", {
            "steps": info["steps"], "Newton iterations": info["newton_iterations"],
            "cut-backs": info["failed_attempts"], "wall time (s)": f"{info['wall_s']:.1f}",
            "form compilation (s)": f"{compile_s:.1f}",
            "slowest step": f"t = {slow.time:.3f} s, {slow.wall:.2f} s, {slow.iterations} it."
            if slow else "-",
            "final upper lip protrusion (mm)": f"{1e3 * final[0]:.3f}",
            "final lower lip protrusion (mm)": f"{1e3 * final[1]:.3f}",
            "teeth": info["teeth"] + (
                f" (k = {info['teeth_penalty_Pa_per_m']:.3g} Pa/m, max penetration "
                f"{1e3 * info['teeth_max_penetration_m']:.4f} mm, final force "
                f"{info['teeth_final_force_N']:.3g} N)" if contact else ""),
        })
    return info


def final_displacement(pr: SolidProblem) -> tuple[np.ndarray, np.ndarray]:
    """(points, displacement) at the displacement dofs (serial)."""
    V, mapping = collapse(pr.W.sub(0) if pr.mixed else pr.W)
    x = V.tabulate_dof_coordinates()
    u = pr.w.x.array[mapping].reshape(-1, 3) if pr.mixed else pr.w.x.array.reshape(-1, 3)
    return x, u


def _final_shape(pr: SolidProblem, setup: FaceSetup, out: Path, label: str) -> None:
    if pr.mesh.comm.size > 1:
        return
    x, u = final_displacement(pr)
    np.savez_compressed(out / "final_state.npz", points=x, displacement=u)
    try:
        from lambdamuscle.io.render import render_views
        render_views(setup, [(label, x, u)], out / "final.png",
                     title=f"{setup.name}: final shape")
    except Exception as exc:  # rendering is a convenience: report, never lose the run
        print(f"final.png not rendered: {exc}")
