"""Lip protrusion by the orbicularis oris: the bundled model files of a face model
(``lambdamuscle/models/data/<face>_<law>.toml``), run by :func:`~lambdamuscle.modelfile.run_model`
with the changes a :class:`ProtrusionSettings` asks for, and the protrusion outputs.

What the bundled files set (each value lives in the file; see its comments):

- tissue: Mooney-Rivlin c10 = 2500 Pa, c20 = 1175 Pa (the Badin face's law), density
  1040 kg/m^3, Rayleigh damping C = 19 M + 0.055 K0 (ArtiSynth's values for this face),
  implicit backward Euler (ArtiSynth's integrator for the face) with a 5 ms step, mixed
  u/p/J elements; Newton to rtol 1e-8 with a kept tangent and Broyden updates (``tangent =
  "broyden"`` of :mod:`lambdamuscle.solvers.newton`: the factorisation is kept across
  iterations and steps while |R| halves per iteration; at dt = 5 ms the tangent is dominated
  by M / dt^2 and the Rayleigh term (beta / dt) K0 and changes little; the lip displacements
  equal those of full Newton to 1e-10 relative). ``newton={"tangent": "full"}`` restores full
  Newton.
- the orbicularis oris ring carries the active law along its circumferential fibres.
  Hill: sigma_max = 0.1 MPa, excitation ramp 0 -> 1 over 0.4 s then held (ArtiSynth's
  ``oop_excitation.txt``), first-order activation dynamics (Thelen 2003), f_L and f_V.
  DFM: sigma_max = 0.1 MPa, k = c l0 (c = 112 /m, l0 = 30 mm), reflex delay 10 ms, damping
  mu = 10 ms, command lambda* ramped over 0.4 s from 1 (rest: no force) to its calibrated
  final value and held: 0.65 on the Badin face, 0.70 on the lips model.
  ``dfm_lambda_final`` replaces that value and ``ramp_time`` the ramp's duration.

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
  arch's lateral part), lip displacements within 0.005 mm of each other; at dt = 5 ms a
  stiffer penalty changes the tangent more when contact opens or closes, so it costs more
  factorisations (benchmarks/README.md). The support stands for teeth under gums and mucosa,
  themselves soft; a 0.1-0.2 mm compliance moves the lips by 0.3 %. The penalty acts at the
  facet vertices (vertex quadrature);
- ``"hold-x"``: those nodes held in x (both ways: the lip cannot leave the teeth either);
- ``"none"``: free (the behaviour before the support existed).

Outputs (OUT/), SI units, protrusion forward positive (-x on the face models): those of
``lambdamuscle run`` (results.csv with the lip probes, fields/ and displacement.xdmf:
displacement, J, fibre stretch, fibre stress, von Mises every ``write_every`` steps, see
:mod:`lambdamuscle.io.xdmf`), and protrusion.csv (time_s, upper_lip_protrusion_m,
lower_lip_protrusion_m: -u_x of the most anterior midsagittal node of each lip),
final_state.npz, final.png (front and side views of the final shape with the rest outline),
summary.json (the run's summary with the protrusion's: the settings with the teeth mode used
and their units, the final lip protrusions and, with "contact", the penalty, the largest
penetration over the run and at the end, the final support force).
"""

from __future__ import annotations

import copy
import json
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.solid import SolidProblem, collapse
from lambdamuscle.io.csv_table import CsvTable, clean_json
from lambdamuscle.io.progress import print_summary
from lambdamuscle.modelfile.build import Simulation, build_simulation, step_control
from lambdamuscle.modelfile.meshbuild import build_mesh
from lambdamuscle.modelfile.model import Model, model_from_dict
from lambdamuscle.modelfile.runner import run_model
from lambdamuscle.models import bundled_model_dict, bundled_model_path
from lambdamuscle.models.face_setup import TEETH, FaceSetup
from lambdamuscle.solvers.stepping import StepControl

MODELS = ("dfm", "hill")
#: protrusion.csv: time and forward (-x) displacement of the lip points, SI
PROTRUSION_COLUMNS = ["time_s", "upper_lip_protrusion_m", "lower_lip_protrusion_m"]
#: units of the ProtrusionSettings fields (summary.json)
SETTINGS_UNITS = {"t_end": "s", "dt": "s", "dfm_lambda_final": "1", "ramp_time": "s",
                  "write_every": "steps", "teeth_penalty_factor": "1"}


class ProtrusionFailedError(RuntimeError):
    """A protrusion run stopped at a step it could not solve (the report is the message)."""


@dataclass
class ProtrusionSettings:
    """What a protrusion run changes in the bundled model file; None keeps the file's value."""

    model: str = "hill"
    t_end: float | None = None
    #: the step size; the file's dt_min and dt_max keep their ratios to it
    dt: float | None = None
    #: the DFM's final lambda* (the command keeps its ramp)
    dfm_lambda_final: float | None = None
    #: duration of the command ramp (the command's times are scaled)
    ramp_time: float | None = None
    #: XDMF output every N steps
    write_every: int | None = None
    show_progress: bool = True
    #: overrides of analysis.newton
    newton: dict = field(default_factory=dict)
    #: stand-in for the teeth: "contact", "hold-x", "none"; None: the face model's default
    teeth: str | None = None
    #: teeth contact penalty k = factor * 6 c10 / h (h: the support facets' size, m)
    teeth_penalty_factor: float | None = None

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r}: allowed {', '.join(MODELS)}")
        if self.teeth is not None and self.teeth not in TEETH:
            raise ValueError(f"teeth = {self.teeth!r}: allowed {', '.join(TEETH)}")
        for name in ("teeth_penalty_factor", "t_end", "dt", "ramp_time", "dfm_lambda_final"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"{name} = {v} must be > 0")
        if self.write_every is not None and self.write_every < 0:
            raise ValueError(f"write_every = {self.write_every} must be >= 0")


def teeth_mode(setup: FaceSetup, s: ProtrusionSettings) -> str:
    """The teeth stand-in of a run: the settings' choice, else the face model's."""
    teeth = setup.teeth if s.teeth is None else s.teeth
    if teeth != "none" and setup.teeth_set is None:
        raise ValueError(f"teeth = {teeth!r}: the face model {setup.name!r} has no teeth-side "
                         "surface (use teeth = 'none')")
    return teeth


def _set(raw: dict, dotted: str, value) -> None:
    keys = dotted.split(".")
    node = raw
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value


def bundled_name(setup: FaceSetup, law: str) -> str:
    return f"{setup.model_name}_{law}"


def protrusion_model_dict(setup: FaceSetup, s: ProtrusionSettings) -> dict:
    """The bundled model file of ``setup`` and ``s.model`` with the settings' changes."""
    raw = bundled_model_dict(bundled_name(setup, s.model))
    for key, value in setup.model_changes.items():
        _set(raw, key, copy.deepcopy(value))
    a = raw["analysis"]
    if s.t_end is not None:
        a["t_end"] = s.t_end
    if s.dt is not None:
        from lambdamuscle.modelfile.units import parse_quantity

        old = parse_quantity(a.get("dt", 0.1), "time")
        for key in ("dt_min", "dt_max"):
            if key in a:
                a[key] = parse_quantity(a[key], "time") * s.dt / old
        a["dt"] = s.dt
    if s.newton:
        a["newton"] = {**a.get("newton", {}), **s.newton}
    muscle = raw["muscles"][0]
    rows = [list(map(float, r)) for r in muscle["command"]]
    if s.ramp_time is not None:
        t_ramp = rows[-1][0]
        rows = [[t / t_ramp * s.ramp_time, v] for t, v in rows]
    if s.model == "dfm" and s.dfm_lambda_final is not None:
        final = rows[-1][1]
        rows = [[t, 1.0 + (v - 1.0) * (s.dfm_lambda_final - 1.0) / (final - 1.0)]
                for t, v in rows]
    muscle["command"] = rows
    teeth = teeth_mode(setup, s)
    supports = [b for b in raw["boundary"] if b["type"] == "support"]
    raw["boundary"] = [b for b in raw["boundary"] if b["type"] != "support"]
    if teeth == "contact":
        if not supports:
            raise ValueError(f"teeth = 'contact': the model file {bundled_name(setup, s.model)}"
                             " has no support entry")
        sp = supports[0]
        if s.teeth_penalty_factor is not None:
            sp["factor"] = s.teeth_penalty_factor
        raw["boundary"].append(sp)
    elif teeth == "hold-x":
        raw["boundary"].append({"type": "fixed", "node_set": setup.teeth_set,
                                "components": "x"})
    out = raw.setdefault("output", {})
    out["checkpoint_every"] = 0
    out["progress"] = s.show_progress
    if s.write_every is not None:
        out["xdmf_every"] = s.write_every
    return raw


def dfm_final_lambda(setup: FaceSetup, s: ProtrusionSettings) -> float:
    """The final lambda* of the DFM command of a run (the bundled file's unless changed)."""
    raw = protrusion_model_dict(setup, replace(s, model="dfm"))
    return float(raw["muscles"][0]["command"][-1][1])


def command_ramp_time(setup: FaceSetup, s: ProtrusionSettings) -> float:
    """When the DFM command of a run reaches its final value (s): the end of its ramp."""
    table = protrusion_model_dict(setup, replace(s, model="dfm"))["muscles"][0]["command"]
    final = table[-1][1]
    return float(next(t for t, v in table if v == final))


def protrusion_model(setup: FaceSetup, s: ProtrusionSettings) -> Model:
    """The checked model of a protrusion run (relative paths as in the bundled file)."""
    return model_from_dict(protrusion_model_dict(setup, s),
                           bundled_model_path(bundled_name(setup, s.model)))


def protrusion_simulation(setup: FaceSetup, s: ProtrusionSettings,
                          comm=MPI.COMM_WORLD) -> tuple[Simulation, StepControl]:
    """The built (not yet solved) simulation of a protrusion run and its step control."""
    model = protrusion_model(setup, s)
    return build_simulation(model, build_mesh(model), comm), step_control(model)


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


def run_protrusion(setup: FaceSetup, s: ProtrusionSettings, out: str | Path,
                   overwrite: bool = False) -> dict:
    """Run the protrusion model into ``out``; the summary (also OUT/summary.json). A folder
    with results of an earlier run is refused unless ``overwrite`` (see run_model)."""
    out = Path(out)
    wall0 = time.perf_counter()
    model = protrusion_model(setup, s)
    teeth = teeth_mode(setup, s)
    contact = teeth == "contact"
    state = {"penetration": 0.0, "cuts": 0, "slow": None}

    def on_step(sim: Simulation, rec) -> None:
        state["cuts"] += rec.cuts
        if state["slow"] is None or rec.wall > state["slow"].wall:
            state["slow"] = rec
        if contact:
            state["penetration"] = max(state["penetration"],
                                       sim.problem.support_penetration(0))

    res = run_model(model, out, progress=s.show_progress, on_step=on_step,
                    overwrite=overwrite)
    pr = res.simulation.problem
    pr.mesh.comm.Barrier()  # results.csv is complete on every rank
    rows = _write_protrusion_csv(out)
    final = np.array(rows[-1][1:])
    slow = state["slow"]
    info = res.summary | {
        "face": setup.name, "model": s.model, "model_file": str(model.file),
        "steps": res.steps, "failed_attempts": state["cuts"],
        "newton_iterations": res.summary["newton_iterations_this_run"],
        "wall_s": time.perf_counter() - wall0,
        "slowest_step": {"time_s": slow.time, "wall_s": slow.wall,
                         "iterations": slow.iterations} if slow else None,
        "final_upper_lip_protrusion_m": float(final[0]),
        "final_lower_lip_protrusion_m": float(final[1]),
        "teeth": teeth,
        "settings": asdict(s) | {"teeth": teeth},
        "settings_units": SETTINGS_UNITS,
    }
    if contact:
        info |= {"teeth_penalty_Pa_per_m": pr.support_info[0]["penalty"],
                 "teeth_facet_size_m": pr.support_info[0]["h"],
                 "teeth_max_penetration_m": state["penetration"],
                 "teeth_final_penetration_m": max(pr.support_penetration(0), 0.0),
                 "teeth_final_force_N": pr.support_force(0)}
    _final_shape(pr, setup, out, {"dfm": "DFM", "hill": "Hill"}[s.model])
    if pr.mesh.comm.rank == 0:
        (out / "summary.json").write_text(json.dumps(clean_json(info), indent=2, default=str))
    if res.status != "finished":
        raise ProtrusionFailedError(res.report_text)
    title = f"{setup.name} / {s.model}"
    if pr.mesh.comm.rank == 0:
        print_summary(f"{title}: summary", {
            "steps": info["steps"], "Newton iterations": info["newton_iterations"],
            "cut-backs": info["failed_attempts"], "wall time (s)": f"{info['wall_s']:.1f}",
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


def _write_protrusion_csv(out: Path) -> list[list[float]]:
    """protrusion.csv (time_s, upper/lower_lip_protrusion_m: forward, -u_x, positive) from
    the run's results.csv."""
    data = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    data = np.atleast_1d(data)
    rows = [[float(r["time_s"]), -float(r["upper_lip_ux_m"]), -float(r["lower_lip_ux_m"])]
            for r in data]
    if MPI.COMM_WORLD.rank == 0:
        table = CsvTable(out / "protrusion.csv", PROTRUSION_COLUMNS)
        for r in rows:
            table.append(r, flush=False)
        table.flush()
    MPI.COMM_WORLD.Barrier()  # written before any rank reads it
    return rows


def final_displacement(pr: SolidProblem) -> tuple[np.ndarray, np.ndarray]:
    """(points, displacement) at the displacement dofs: all of them on one rank; on several,
    the dofs each rank owns gathered on rank 0, rank by rank (the other ranks get empty
    arrays). Collective."""
    V, mapping = pr.displacement_space()
    x, u = V.tabulate_dof_coordinates(), pr.w.x.array[mapping].reshape(-1, 3)
    comm = pr.mesh.comm
    if comm.size == 1:
        return x, u
    n = V.dofmap.index_map.size_local  # owned nodes come first; the rest are ghosts
    parts = comm.gather((x[:n], u[:n]), root=0)
    if comm.rank != 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])


def _final_shape(pr: SolidProblem, setup: FaceSetup, out: Path, label: str) -> None:
    """final_state.npz and final.png, written on rank 0 (any number of ranks)."""
    comm = pr.mesh.comm
    x, u = final_displacement(pr)
    if comm.rank == 0:
        np.savez_compressed(out / "final_state.npz", points=x, displacement=u)
        try:
            from lambdamuscle.io.render import render_views
            render_views(setup, [(label, x, u)], out / "final.png",
                         title=f"{setup.name}: final shape")
        except Exception as exc:  # rendering is a convenience: report, never lose the run
            print(f"final.png not rendered: {exc}", file=sys.stderr)
    comm.Barrier()  # written before any rank reads it
