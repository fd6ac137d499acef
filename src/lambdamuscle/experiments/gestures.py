"""Speech gestures of the lips and jaw on the Badin face: the bundled model files
``lambdamuscle/models/data/gesture_<name>_<law>.toml`` (also ``examples/``), run by
:func:`~lambdamuscle.modelfile.run_model`, with the lip measures of
:mod:`lambdamuscle.experiments.lip_measures` recorded at every step.

Gestures (each file says which muscles, commands and jaw motion, and where they come from):

- ``rounding`` /u/: the orbicularis oris peripheralis (OOP) with the mentalis (MENT);
- ``spreading`` /i/: risorius (RIS) and zygomaticus major (ZYG), with the buccinator (BUC);
- ``closure`` /p/: the orbicularis oris marginalis (OOM) while the jaw closes from the
  slightly open rest position; the lips end in contact;
- ``opening`` /a/: the jaw opens, with the depressors of the lower lip (DLI) and of the
  mouth corners (DAO).

Laws: ``dfm`` (a threshold lambda* command per muscle) and ``hill`` (an excitation per
muscle).

Outputs (OUT/), SI units: those of ``lambdamuscle run`` (results.csv, displacement.xdmf,
fields/, checkpoints/, summary.json), and

- ``gesture.csv``: ``time,upper_lip_protrusion,lower_lip_protrusion,aperture_height,
  aperture_width,max_penetration`` (s, m), one row per step, written as the run goes;
- ``gesture.json``: the final ``upper_lip_protrusion_m``, ``lower_lip_protrusion_m``,
  ``aperture_height_m``, ``aperture_width_m``, ``max_penetration_m``, the ``muscles``, the
  ``wall_s`` and the run's status, steps, Newton iterations, the largest penetration over
  the run and the source of the penetration (``contact`` results or the geometric
  ``crossing`` of the midsagittal lip surfaces);
- pictures (:mod:`lambdamuscle.experiments.gesture_figures`, drawn on rank 0): ``views.png``
  (frontal and lateral views of the final shape over the rest outline), ``profile.png``
  (midsagittal lip profile, rest and final), ``histories.png`` (the four measures against
  time, the commands marked) and ``gesture.gif`` (an animation).

max_penetration: the larger of the lip-lip penetration and the lips' penetration into the
teeth. Lip-lip: when the model has lip contact (``[[contact]]``), the largest penetration of
its pairs (``problem.contact_results()``), otherwise the crossing of the lips' midsagittal
surfaces (0 while they are apart); lips-teeth: the largest penetration of the rigid supports
(``problem.support_penetration``). The lip-lip penetration is over the contact points in
full contact; the points past the other lip's edge (the contact's edge ramps) are reported
apart (``max_lip_lip_edge_penetration_over_run_m``). gesture.json has both apart
(``lip_lip_penetration_m``, ``lip_teeth_penetration_m``, their largest over the run) and
the contact results of the last step (``contact``: force, penetration, augmentations, ...).

Lip overlap (:mod:`lambdamuscle.mesh.overlap`): independently of the contact model, how deep
a node of the lips' contact surfaces (``upper_lip_contact``, ``lower_lip_contact``; without
them the lip nodes) lies inside tissue of cells it does not belong to, in the volume: at the
final state (``lip_overlap_m``, its node ``lip_overlap_node``, 0-based) and the largest over
the animation's frames and the final state (``max_lip_overlap_over_run_m``, every
``frame_every`` steps; ``None`` without frames). Where a contact point projects past the
other lip's edge, its contact gap is the distance below that edge's plane; the overlap says
whether tissue is really entered there.
"""

from __future__ import annotations

import copy
import difflib
import json
import sys
import time
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.experiments.lip_measures import LipLandmarks, lip_landmarks, measure_lips
from lambdamuscle.io.csv_table import CsvTable, clean_json
from lambdamuscle.mesh.overlap import SelfOverlap
from lambdamuscle.modelfile.model import Model, model_from_dict
from lambdamuscle.modelfile.runner import run_model

__all__ = ["CSV_COLUMNS", "GESTURES", "LAWS", "GestureFailedError", "gesture_model",
           "gesture_model_dict", "gesture_model_path", "run_gesture", "run_gesture_both",
           "slit_height"]

#: gesture name -> what it is
GESTURES = {
    "rounding": "/u/: lip rounding and protrusion",
    "spreading": "/i/: lip spreading",
    "closure": "/p/: bilabial closure",
    "opening": "/a/: jaw and lip opening",
}
LAWS = ("dfm", "hill")
CSV_COLUMNS = ["time", "upper_lip_protrusion", "lower_lip_protrusion", "aperture_height",
               "aperture_width", "max_penetration"]
JSON_KEYS = ("upper_lip_protrusion_m", "lower_lip_protrusion_m", "aperture_height_m",
             "aperture_width_m", "max_penetration_m")
#: files a gesture run writes besides those of ``run``
FILES = ("gesture.csv", "gesture.json", "final_state.npz", "views.png", "profile.png",
         "histories.png", "gesture.gif")


class GestureFailedError(RuntimeError):
    """A gesture run stopped at a step it could not solve (the report is the message)."""


def check_gesture(name: str) -> str:
    if name not in GESTURES:
        close = difflib.get_close_matches(str(name), list(GESTURES), n=1, cutoff=0.0)
        raise ValueError(f"unknown gesture {name!r} (did you mean {close[0]!r}?); allowed: "
                         f"{', '.join(GESTURES)}")
    return name


def gesture_model_path(name: str, law: str) -> Path:
    """The bundled model file of a gesture and law."""
    check_gesture(name)
    if law not in LAWS:
        raise ValueError(f"model = {law!r}: allowed {', '.join(LAWS)}")
    return Path(str(resources.files("lambdamuscle.models").joinpath(
        "data", f"gesture_{name}_{law}.toml")))


def gesture_model_dict(name: str, law: str, mesh_dir: str | Path, t_end: float | None = None,
                       dt: float | None = None, progress: bool = True) -> dict:
    """The gesture's model file with the data folder ``mesh_dir`` and the changes asked."""
    raw = tomllib.loads(gesture_model_path(name, law).read_text())
    raw["data_folder"] = str(Path(mesh_dir).resolve())
    a = raw["analysis"]
    if t_end is not None:
        if not t_end > 0:
            raise ValueError(f"t_end = {t_end}: must be > 0")
        a["t_end"] = float(t_end)
    if dt is not None:
        from lambdamuscle.modelfile.units import parse_quantity

        if not dt > 0:
            raise ValueError(f"dt = {dt}: must be > 0")
        old = parse_quantity(a.get("dt", 0.1), "time")
        for key in ("dt_min", "dt_max"):
            if key in a:
                a[key] = parse_quantity(a[key], "time") * dt / old
        a["dt"] = float(dt)
    raw.setdefault("output", {})["progress"] = progress
    return raw


def gesture_model(name: str, law: str, mesh_dir: str | Path, **changes) -> Model:
    return model_from_dict(gesture_model_dict(name, law, mesh_dir, **changes),
                           gesture_model_path(name, law))


def slit_height(md) -> float:
    """The mouth slit's height (m) at the midline, as the Badin face generator finds it."""
    from lambdamuscle.models.badin_face import MIDSAGITTAL, mouth_slit

    lips = md.node_sets["lips"]
    mid = lips[np.abs(md.points[lips, 1]) < MIDSAGITTAL]
    mid = mid[np.argsort(md.points[mid, 2])]
    lo, up = mouth_slit(md, mid)
    return 0.5 * float(md.points[lo, 2] + md.points[up, 2])


class NodeDisplacements:
    """u (m) at given mesh nodes from the displacement's dofs (every rank gets all values;
    no point location, so wedge cells and cell boundaries pose no problem)."""

    def __init__(self, problem, points: np.ndarray):
        from scipy.spatial import cKDTree

        V, self.mapping = problem.displacement_space()
        x = V.tabulate_dof_coordinates()
        owned = V.dofmap.index_map.size_local
        self.problem = problem
        self.n = len(points)
        if owned:
            d, i = cKDTree(np.asarray(points)).query(x[:owned], distance_upper_bound=1e-9)
            hit = np.isfinite(d)
            self.dofs, self.rows = np.flatnonzero(hit), i[hit]
        else:
            self.dofs = self.rows = np.empty(0, dtype=np.int64)
        found = problem.mesh.comm.allreduce(len(self.rows))
        if found != self.n:
            raise ValueError(f"{self.n - found} of {self.n} nodes are not displacement dofs")

    def values(self) -> np.ndarray:
        u = self.problem.w.x.array[self.mapping].reshape(-1, 3)
        local = np.zeros((self.n, 3))
        local[self.rows] = u[self.dofs]
        return self.problem.mesh.comm.allreduce(local, op=MPI.SUM)


@dataclass
class _Recorder:
    """The measures at every accepted step into gesture.csv (rank 0 writes)."""

    out: Path
    resume: bool
    frame_every: int
    rows: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    landmarks: LipLandmarks | None = None
    nodes: np.ndarray | None = None
    table: CsvTable | None = None
    probe: NodeDisplacements | None = None
    everywhere: NodeDisplacements | None = None
    max_penetration: float = 0.0
    source: str = "crossing"
    #: the last values and the largest over the run: lip-lip (contact or crossing) and
    #: lips-teeth (the supports)
    lip_penetration: float = 0.0
    support_penetration: float = 0.0
    max_lip_penetration: float = 0.0
    max_support_penetration: float = 0.0
    #: lip-lip, at the points of the contact's edge ramps (past the other lip's edge)
    max_edge_penetration: float = 0.0
    last_contact: dict = field(default_factory=dict)
    #: per row: (lip-lip, lips-teeth) penetration (m)
    split: list = field(default_factory=list)
    #: the largest volumetric lip overlap (m) over the frames (rank 0; None: no frame)
    max_overlap: float | None = None
    overlap_check: SelfOverlap | None = None
    #: (t, volumetric lip overlap (m)) at the frames (rank 0)
    overlaps: list = field(default_factory=list)

    def _start(self, sim, t_first: float, dt_first: float) -> None:
        md = sim.mesh
        self.landmarks = lip_landmarks(md, slit_height(md))
        self.nodes = self.landmarks.nodes
        self.probe = NodeDisplacements(sim.problem, md.points[self.nodes])
        comm = sim.problem.mesh.comm
        if comm.rank == 0:
            self.table = CsvTable(self.out / "gesture.csv", CSV_COLUMNS)
        t_start = t_first - dt_first
        if self.resume and (self.out / "gesture.csv").is_file():
            import csv

            with open(self.out / "gesture.csv") as f:
                old = [[float(v) for v in r] for r in list(csv.reader(f))[1:] if r]
            self.rows = [r for r in old if r[0] <= t_start + 1e-9 * max(dt_first, 1e-300)]
            if self.rows:
                self.max_penetration = max(r[-1] for r in self.rows)
            self.split = []  # the earlier rows' split is not in gesture.csv
        else:
            self.rows = [[0.0, *self._values(sim, rest=True)]]
            self.split = [(0.0, 0.0)]
        if self.table is not None:
            self.table.rows = [list(r) for r in self.rows]
            self.table.flush()

    def _values(self, sim, rest: bool = False) -> list[float]:
        md = sim.mesh
        X = md.points[self.nodes]
        u = np.zeros_like(X) if rest else self.probe.values()
        pos = dict(zip(self.nodes.tolist(), X + u, strict=True))
        m = measure_lips(self.landmarks, pos)
        pen = m["crossing"]
        pr = sim.problem
        contact = getattr(pr, "contact_results", None)
        if callable(contact) and not rest:
            res = contact()
            if res:
                self.source = "contact"
                pen = max(float(r["max_penetration_m"]) for r in res.values())
                self.last_contact = res
                self.max_edge_penetration = max(self.max_edge_penetration, *(
                    float(r.get("max_penetration_edge_m", 0.0)) for r in res.values()))
        self.lip_penetration = max(pen, 0.0)
        # the lips against the teeth: the rigid supports' penetration
        self.support_penetration = 0.0
        surface = getattr(pr, "surface", None)
        if surface is not None and not rest and getattr(surface, "supports", None):
            self.support_penetration = max(0.0, max(
                float(pr.support_penetration(j)) for j in range(len(surface.supports))))
        self.max_lip_penetration = max(self.max_lip_penetration, self.lip_penetration)
        self.max_support_penetration = max(self.max_support_penetration,
                                           self.support_penetration)
        return [m["upper_lip_protrusion"], m["lower_lip_protrusion"], m["aperture_height"],
                m["aperture_width"], max(self.lip_penetration, self.support_penetration)]

    def __call__(self, sim, rec) -> None:
        if self.landmarks is None:
            self._start(sim, rec.time, rec.dt)
        row = [float(rec.time), *self._values(sim)]
        self.rows.append(row)
        self.split.append((self.lip_penetration, self.support_penetration))
        self.max_penetration = max(self.max_penetration, row[-1])
        if self.table is not None:
            self.table.append(row)
        if self.frame_every and rec.step % self.frame_every == 0:
            u = self.nodal(sim)
            self.frames.append((float(rec.time), u))
            if sim.problem.mesh.comm.rank == 0:
                self.overlaps.append((float(rec.time), self.overlap(sim.mesh, u).max_depth))

    def overlap(self, md, u: np.ndarray):
        """The volumetric lip overlap at displacements u (all nodes); the largest is kept."""
        if self.overlap_check is None:
            self.overlap_check = SelfOverlap(md, lip_nodes(md), min_depth=OVERLAP_TOUCHING)
        r = lip_overlap(md, u, self.overlap_check)
        self.max_overlap = max(self.max_overlap or 0.0, r.max_depth)
        return r

    def nodal(self, sim) -> np.ndarray:
        """u at every mesh node (n_nodes, 3)."""
        if self.everywhere is None:
            self.everywhere = NodeDisplacements(sim.problem, sim.mesh.points)
        return self.everywhere.values()


def lip_nodes(md) -> np.ndarray:
    """The nodes whose overlap is measured: the lips' contact surfaces, else the lips."""
    sets = [md.node_sets[k] for k in ("upper_lip_contact", "lower_lip_contact")
            if k in md.node_sets]
    if not sets:
        sets = [md.node_sets["lips"]] if "lips" in md.node_sets else []
    return np.unique(np.concatenate(sets)) if sets else np.zeros(0, dtype=np.int64)


#: overlaps below this (m) count as touching: the rest mesh itself has 8.3 um (node index
#: 1631, a lower-lip contact node, where the lips' surfaces meet; 9.4 um at node 6038 by the
#: diagonal split of mesh/overlap.py)
OVERLAP_TOUCHING = 1e-5


def lip_overlap(md, u: np.ndarray, check: SelfOverlap | None = None):
    """:class:`~lambdamuscle.mesh.overlap.SelfOverlap` of the lip nodes (``check``: one
    prepared before) at displacements u (n_nodes, 3)."""
    check = check or SelfOverlap(md, lip_nodes(md), min_depth=OVERLAP_TOUCHING)
    return check(md.points + np.asarray(u))


def run_gesture(name: str, mesh_dir: str | Path, model: str = "dfm",
                out: str | Path = "out/gesture", t_end: float | None = None,
                dt: float | None = None, overwrite: bool = False, resume: bool = False,
                progress: bool | None = None, figures: bool = True,
                frame_every: int = 4, comm=MPI.COMM_WORLD) -> dict:
    """Run gesture ``name`` with the law ``model`` on the face data in ``mesh_dir`` into
    ``out``; returns the content of OUT/gesture.json (see the module docstring). A folder
    with results is refused unless ``overwrite``; ``resume`` continues the run in ``out``
    from its last checkpoint. ``frame_every``: a GIF frame every N steps (0: no GIF)."""
    wall0 = time.perf_counter()
    out = Path(out)
    m = gesture_model(name, model, mesh_dir, t_end=t_end, dt=dt,
                      progress=True if progress is None else progress)
    rec = _Recorder(out, resume, frame_every if figures else 0)
    res = run_model(m, None if resume else out, resume=out if resume else None,
                    progress=progress, comm=comm, overwrite=overwrite, on_step=rec,
                    files=FILES)
    sim = res.simulation
    run_wall = time.perf_counter() - wall0
    if rec.landmarks is None:  # nothing was stepped (e.g. resumed at t_end)
        rec._start(sim, res.time, 0.0)
    final = rec.rows[-1]
    summary = {k: float(v) for k, v in zip(JSON_KEYS, final[1:], strict=True)}
    summary |= {
        "muscles": [mu.name for mu in m.muscles],
        "wall_s": run_wall,
        "gesture": name, "description": GESTURES[name], "model": model,
        "model_file": str(m.file), "status": res.status, "time_s": res.time,
        "steps": res.steps, "newton_iterations": res.summary.get("newton_iterations_this_run"),
        "ranks": comm.size, "max_penetration_over_run_m": rec.max_penetration,
        "penetration_from": rec.source,
        "lip_lip_penetration_m": rec.lip_penetration,
        "lip_teeth_penetration_m": rec.support_penetration,
        "max_lip_lip_penetration_over_run_m": rec.max_lip_penetration,
        "max_lip_teeth_penetration_over_run_m": rec.max_support_penetration,
        "max_lip_lip_edge_penetration_over_run_m": rec.max_edge_penetration,
        "contact": rec.last_contact,
        "signal": res.signum,
        "rest": {k: float(v) for k, v in zip(JSON_KEYS, rec.rows[0][1:], strict=True)}
        if rec.rows and rec.rows[0][0] == 0.0 else None,
    }
    final_u = rec.nodal(sim)
    if comm.rank == 0:
        final_overlap = rec.overlap(sim.mesh, final_u)
        summary |= {"lip_overlap_m": final_overlap.max_depth,
                    "lip_overlap_node": final_overlap.deepest_node,
                    "max_lip_overlap_over_run_m": rec.max_overlap if rec.frames else None}
        np.savez_compressed(out / "final_state.npz", points=sim.mesh.points,
                            displacement=final_u)
        if figures:
            try:
                from lambdamuscle.experiments.gesture_figures import gesture_figures

                gesture_figures(out, sim.mesh, rec.landmarks, name, model, m, rec.rows,
                                final_u, rec.frames,
                                rec.split if len(rec.split) == len(rec.rows) else None,
                                [*rec.overlaps, (float(rec.rows[-1][0]),
                                                 final_overlap.max_depth)])
            except Exception as exc:  # pictures are a convenience: report, keep the run
                print(f"gesture pictures not drawn: {exc}", file=sys.stderr)
        summary["figures_wall_s"] = time.perf_counter() - wall0 - run_wall
        (out / "gesture.json").write_text(json.dumps(clean_json(summary), indent=2))
    summary = comm.bcast(summary, root=0)  # every rank returns rank 0's summary
    if res.status == "failed":
        raise GestureFailedError(res.report_text)
    return copy.deepcopy(summary)


def run_gesture_both(name: str, mesh_dir: str | Path, out: str | Path = "out/gesture",
                     **kwargs) -> dict:
    """The gesture with both laws, into OUT/dfm and OUT/hill (each as :func:`run_gesture`),
    and OUT/profile_both.png: the midsagittal lip profile at rest and at the end of both;
    OUT/gesture_both.json holds the two summaries. Returns {law: summary}."""
    out = Path(out)
    comm = kwargs.get("comm", MPI.COMM_WORLD)
    res = {law: run_gesture(name, mesh_dir, law, out / law, **kwargs) for law in LAWS}
    if comm.rank == 0:
        from lambdamuscle.experiments.gesture_figures import LAW_LABEL, compare_profiles
        from lambdamuscle.modelfile.meshbuild import build_mesh

        md = build_mesh(gesture_model(name, "dfm", mesh_dir))
        runs = [(LAW_LABEL[law], np.load(out / law / "final_state.npz")["displacement"])
                for law in LAWS]
        try:
            compare_profiles(md, runs, out / "profile_both.png",
                             f"{name} {GESTURES[name].split(':')[0]}, DFM and Hill")
        except Exception as exc:  # pictures are a convenience
            print(f"profile_both.png not drawn: {exc}", file=sys.stderr)
        (out / "gesture_both.json").write_text(json.dumps(clean_json(res), indent=2))
    comm.Barrier()
    return res
