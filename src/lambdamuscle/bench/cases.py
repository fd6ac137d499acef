"""The benchmark cases: how each is built, run (through a :class:`RunTimer`) and answered.

- ``cube-N`` (N = 3, 10, 20, 30, 40, 50, 60): the muscle cube (:mod:`lambdamuscle.bench.cube`),
  10 equal quasi-static steps to stretch 1.5; answers: reaction on x = 1, average P11, the
  L2 norm of the displacement. ``cube-N-iter``: the same with Newton's iterative linear solve
  (GMRES + fieldsplit Schur / GAMG, solvers/krylov.py), ``cube-N-gamg``: GMRES + GAMG on the
  condensed displacement system; their info holds the Krylov iterations. ``cube-N-pardiso``:
  the direct solve with MKL PARDISO's factorisation (``direct_solver = "pardiso"``; one rank,
  MUMPS on several; threads as MKL_NUM_THREADS says, 1 by the bench's default). Every cube case
  records the peak memory of each rank at the end of the run (before the reference
  factorisation).
- ``face-dfm``, ``face-hill``: the Badin face, dynamic lip protrusion (experiments/protrusion
  building blocks, backward Euler, the face command's dt = 0.005 s) to t_end = 0.5 s; the
  lip probe is read every step (timed as output), nothing is written; answers: the final
  x-displacement of the upper and lower lip points.
- ``face-quasistatic``: the Badin face at full activation, quasi-static
  (``examples/face_quasistatic.toml``: Hill ring, activation 0 -> 1 over the pseudo-time
  [0, 1], full Newton, dt 0.1 with cut-back, pseudo-transient continuation past the fold near
  a = 0.355); answers: the x-displacement of the lip points at a = 1 and the steps solved by
  continuation.
- ``face-gesture``: the closure gesture /p/ (``gesture_closure_dfm.toml`` of
  :mod:`lambdamuscle.experiments.gestures`: DFM OOM, the jaw closing, lip-lip and lip-teeth
  contact), dynamic, 1 s simulated; the lip measures are read every step (timed as output),
  nothing is written; answers: the final protrusions, aperture height and width and the
  largest contact penetration.
- ``antagonist``: the 3D agonist-antagonist pair to equilibrium (experiments/antagonist,
  default settings); answers: junction displacement / L0 and the wall force.

A warm-up variant of each case (``warmup=True``) compiles the same forms on a small model
(cube N = 2; antagonist with 2 cells per muscle and 2 steps; face: 2 steps; face-quasistatic:
one step to a = 0.1; face-gesture: 2 steps).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

BADIN_NODE_FILE = "badinface_oop_csa_midsagittal.node"
FACE_T_END = 0.5
FACE_DT = 0.005  # the face command's default time step
GESTURE_T_END = 1.0


@dataclass(frozen=True)
class Case:
    name: str
    kind: str          # "cube" | "face" | "face-qs" | "face-gesture" | "antagonist"
    description: str
    n: int = 0         # cube resolution
    model: str = ""    # face muscle law
    solver: str = "direct"  # cube: "direct" | "iterative" | "gamg" | "pardiso" (direct)

    @property
    def needs_badin(self) -> bool:
        return self.kind in ("face", "face-qs", "face-gesture")


CASES: dict[str, Case] = {
    "cube-3": Case("cube-3", "cube", "muscle cube, 3^3 hex, 10 quasi-static steps (tiny, tests)",
                   n=3),
    "cube-10": Case("cube-10", "cube", "muscle cube, 10^3 hex, 10 quasi-static steps", n=10),
    "cube-20": Case("cube-20", "cube", "muscle cube, 20^3 hex, 10 quasi-static steps", n=20),
    "cube-30": Case("cube-30", "cube", "muscle cube, 30^3 hex, 10 quasi-static steps", n=30),
    **{f"cube-{n}": Case(f"cube-{n}", "cube", f"muscle cube, {n}^3 hex, 10 quasi-static "
                         "steps", n=n) for n in (40, 50, 60)},
    **{f"cube-{n}-iter": Case(f"cube-{n}-iter", "cube", f"muscle cube, {n}^3 hex, 10 "
                              "quasi-static steps, GMRES + fieldsplit Schur (GAMG on u)",
                              n=n, solver="iterative") for n in (3, 10, 20, 30, 40, 50, 60)},
    **{f"cube-{n}-gamg": Case(f"cube-{n}-gamg", "cube", f"muscle cube, {n}^3 hex, 10 "
                              "quasi-static steps, GMRES + GAMG on the condensed S",
                              n=n, solver="gamg") for n in (10, 20)},
    **{f"cube-{n}-pardiso": Case(f"cube-{n}-pardiso", "cube", f"muscle cube, {n}^3 hex, 10 "
                                 "quasi-static steps, MKL PARDISO factorisation (1 rank)",
                                 n=n, solver="pardiso") for n in (3, 10, 20, 30)},
    "face-dfm": Case("face-dfm", "face", "Badin face, DFM orbicularis oris, dynamic "
                     "protrusion", model="dfm"),
    "face-hill": Case("face-hill", "face", "Badin face, Hill orbicularis oris, dynamic "
                      "protrusion", model="hill"),
    "face-quasistatic": Case("face-quasistatic", "face-qs", "Badin face, Hill orbicularis "
                             "oris, quasi-static to full activation (examples/"
                             "face_quasistatic.toml)", model="hill"),
    "face-gesture": Case("face-gesture", "face-gesture", "Badin face, closure gesture /p/ "
                         "(DFM OOM, jaw closing, lip contact), dynamic, 1 s", model="dfm"),
    "antagonist": Case("antagonist", "antagonist", "3D agonist-antagonist pair to "
                       "equilibrium (10 quasi-static steps)"),
}
CASE_NAMES = tuple(CASES)
DEFAULT_CASES = ("cube-10", "cube-20", "antagonist", "face-hill", "face-dfm")


class UnknownCaseError(ValueError):
    pass


def get_case(name: str) -> Case:
    try:
        return CASES[name]
    except KeyError:
        raise UnknownCaseError(f"unknown benchmark case {name!r}; known cases: "
                               f"{', '.join(CASE_NAMES)}") from None


def check_case_names(names) -> list[Case]:
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise UnknownCaseError(
            f"unknown benchmark case{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(u) for u in unknown)}; known cases: {', '.join(CASE_NAMES)}")
    return [CASES[n] for n in names]


def badin_dir() -> Path:
    """LAMBDAMUSCLE_BADIN_DIR, else ../shared/data/badin-face beside the repository (the
    checkout holding this package), else beside the working directory."""
    env = os.environ.get("LAMBDAMUSCLE_BADIN_DIR")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[3]
    for root in (repo, Path.cwd()):
        cand = (root / ".." / "shared" / "data" / "badin-face").resolve()
        if (cand / BADIN_NODE_FILE).exists():
            return cand
    return (repo / ".." / "shared" / "data" / "badin-face").resolve()


def badin_missing_message() -> str | None:
    d = badin_dir()
    if (d / BADIN_NODE_FILE).exists():
        return None
    return (f"the Badin face data is not at {d} (no {BADIN_NODE_FILE}); it lives in "
            "../shared/data/badin-face beside the repository, or set LAMBDAMUSCLE_BADIN_DIR")


@dataclass
class CaseOutcome:
    problem: object
    answers: dict
    info: dict          # case-specific figures (simulated time, settings)
    construct_s: float  # meshes, spaces, problem objects before the build


def execute(case: Case, timer, comm=None, warmup: bool = False,
            t_end: float | None = None) -> CaseOutcome:
    """Build and run ``case`` through ``timer`` (a :class:`~lambdamuscle.bench.instrument.
    RunTimer`); returns the problem and its answers."""
    if comm is None:
        from lambdamuscle._dolfinx import MPI
        comm = MPI.COMM_WORLD
    runners: dict[str, Callable] = {"cube": _cube, "face": _face, "face-qs": _face_quasistatic,
                                    "face-gesture": _face_gesture, "antagonist": _antagonist}
    return runners[case.kind](case, timer, comm, warmup, t_end)


def _cube(case, timer, comm, warmup, t_end):
    import resource

    from lambdamuscle.bench.cube import cube_answers, cube_control, cube_problem

    t0 = time.perf_counter()
    linear = {"iterative": "iterative", "gamg": "iterative"}.get(case.solver, "direct")
    pr = cube_problem(2 if warmup else case.n, comm, linear_solver=linear,
                      petsc_options={"pc_type": "gamg"} if case.solver == "gamg" else None,
                      direct_solver="pardiso" if case.solver == "pardiso" else "mumps")
    construct = time.perf_counter() - t0
    t_end = 1.0 if t_end is None else float(t_end)
    timer.run(pr, cube_control(t_end))
    info = {"simulated": f"pseudo-time 0..{t_end:g}, stretch {1 + 0.5 * t_end:g}",
            "solver": case.solver, "t_end": t_end}
    lin = pr._solver.linear
    if getattr(lin, "iterative", False):
        summary = lin.krylov_summary()
        its = max(timer.newton_iterations_all, 1)
        summary["krylov_per_newton_iteration"] = summary["krylov_iterations"] / its
        info["krylov"] = {k: float(comm.allreduce(float(v), op=_max_op()))
                          for k, v in summary.items()}
        info["krylov"]["method"] = type(lin).__name__
    # KiB on Linux; every rank's peak before the bench's reference factorisation
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    info["peak_rss_mib_per_rank"] = comm.allgather(rss)
    folder = os.environ.get("LAMBDAMUSCLE_BENCH_FIELD_DIR")
    if folder and not warmup:
        _save_displacement(pr, Path(folder) / f"{case.name}_np{comm.size}_t{t_end:g}_u.npz")
    return CaseOutcome(pr, cube_answers(pr), info, construct)


def _save_displacement(pr, path: Path) -> None:
    """The nodal displacements with their node coordinates, from every rank, sorted by
    coordinate (the same order for any partition), into ``path`` (.npz: X, u)."""
    import numpy as np

    from lambdamuscle.solvers.krylov import displacement_dofs

    dofs, X = displacement_dofs(pr.W)
    u = pr.w.x.array[dofs].reshape(len(X), -1)
    comm = pr.mesh.comm
    parts = comm.gather((X, u), root=0)
    if comm.rank == 0:
        X = np.concatenate([p[0] for p in parts])
        u = np.concatenate([p[1] for p in parts])
        order = np.lexsort(np.round(X / X.max() * 1e6).T[::-1])
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, X=X[order], u=u[order])


def _max_op():
    from lambdamuscle._dolfinx import MPI

    return MPI.MAX


def _face_t_end(t_end: float | None, default: float, warmup: bool, warmup_t_end: float
                ) -> float:
    """The simulated time of a face case (the warm-up's, the given one or the default),
    after checking the face data is there."""
    missing = badin_missing_message()
    if missing:
        raise FileNotFoundError(missing)
    if warmup:
        return warmup_t_end
    return default if t_end is None else float(t_end)


def _face(case, timer, comm, warmup, t_end):
    from lambdamuscle.experiments.protrusion import (
        LipProbe,
        ProtrusionSettings,
        protrusion_simulation,
    )
    from lambdamuscle.models.face_setup import badin_setup

    t_end = _face_t_end(t_end, FACE_T_END, warmup, 2 * FACE_DT)
    t0 = time.perf_counter()
    setup = badin_setup(badin_dir())
    s = ProtrusionSettings(model=case.model, t_end=t_end, dt=FACE_DT, show_progress=False)
    sim, control = protrusion_simulation(setup, s, comm)
    pr = sim.problem
    construct = time.perf_counter() - t0
    probe = LipProbe(pr, setup.mesh.points[[setup.upper_lip_node, setup.lower_lip_node]])
    rows: list[tuple[float, float, float]] = []

    def on_step(rec) -> None:
        up, lo = probe.values()
        rows.append((rec.time, up, lo))

    timer.run(pr, control, on_step=on_step)
    up, lo = rows[-1][1:] if rows else (0.0, 0.0)
    # forward (-x) positive, as in protrusion.csv
    return CaseOutcome(pr, {"upper_lip_protrusion_m": -float(up),
                            "lower_lip_protrusion_m": -float(lo)},
                       {"simulated_s": t_end, "dt_s": s.dt,
                        "scheme": sim.model.spec.analysis.scheme,
                        "model": case.model, "badin_dir": str(badin_dir())}, construct)


FACE_QS_MODEL = Path(__file__).resolve().parents[3] / "examples" / "face_quasistatic.toml"


def _face_quasistatic(case, timer, comm, warmup, t_end):
    from lambdamuscle.modelfile import load_model, prepare
    from lambdamuscle.modelfile.build import step_control
    from lambdamuscle.solvers.continuation import ContinuedProblem

    t_end = _face_t_end(t_end, 1.0, warmup, 0.1)
    t0 = time.perf_counter()
    overrides = [f'data_folder="{badin_dir()}"', f"analysis.t_end={t_end}",
                 "output.xdmf_every=0"]
    model = load_model(FACE_QS_MODEL, overrides)
    sim = prepare(model, comm)
    pr = ContinuedProblem(sim.problem, model.spec.analysis.dt)
    construct = time.perf_counter() - t0
    sets = sim.mesh.node_sets
    up, lo = (int(sets[n][0]) for n in ("upper_lip_point", "lower_lip_point"))
    from lambdamuscle.experiments.protrusion import LipProbe

    probe = LipProbe(sim.problem, sim.mesh.points[[up, lo]])
    timer.run(pr, step_control(model))
    ux_up, ux_lo = probe.values()
    return CaseOutcome(sim.problem, {"upper_lip_dx_m": float(ux_up),
                                     "lower_lip_dx_m": float(ux_lo),
                                     "continuation_steps": len(pr.fallbacks)},
                       {"simulated": f"pseudo-time 0..{t_end:g} (activation)",
                        "model": str(FACE_QS_MODEL), "badin_dir": str(badin_dir())},
                       construct)


def _face_gesture(case, timer, comm, warmup, t_end):
    from lambdamuscle.experiments.gestures import NodeDisplacements, gesture_model, slit_height
    from lambdamuscle.experiments.lip_measures import lip_landmarks, measure_lips
    from lambdamuscle.modelfile import prepare
    from lambdamuscle.modelfile.build import step_control

    t_end = _face_t_end(t_end, GESTURE_T_END, warmup, 2 * FACE_DT)
    t0 = time.perf_counter()
    model = gesture_model("closure", case.model, badin_dir(), t_end=t_end, progress=False)
    model.spec.output.xdmf_every = 0
    sim = prepare(model, comm)
    pr = sim.problem
    construct = time.perf_counter() - t0
    marks = lip_landmarks(sim.mesh, slit_height(sim.mesh))
    nodes = marks.nodes
    probe = NodeDisplacements(pr, sim.mesh.points[nodes])
    state = {"m": None, "pen": 0.0}

    def on_step(rec) -> None:
        pos = dict(zip(nodes.tolist(), sim.mesh.points[nodes] + probe.values(), strict=True))
        state["m"] = measure_lips(marks, pos)
        res = pr.contact_results()
        state["pen"] = max([state["pen"], *(r["max_penetration_m"] for r in res.values())])

    timer.run(pr, step_control(model), on_step=on_step)
    m = state["m"] or {}
    return CaseOutcome(pr, {"upper_lip_protrusion_m": m.get("upper_lip_protrusion"),
                            "lower_lip_protrusion_m": m.get("lower_lip_protrusion"),
                            "aperture_height_m": m.get("aperture_height"),
                            "aperture_width_m": m.get("aperture_width"),
                            "max_penetration_m": state["pen"]},
                       {"simulated_s": t_end, "dt_s": model.spec.analysis.dt,
                        "scheme": model.spec.analysis.scheme, "model": str(model.file),
                        "badin_dir": str(badin_dir())}, construct)


def _antagonist(case, timer, comm, warmup, t_end):
    from lambdamuscle.experiments import antagonist as ant

    s = ant.AntagonistSettings()
    if warmup:
        s.cells_per_muscle, s.steps = 2, 2
    captured = {}
    t0 = time.perf_counter()

    def stand_in(pr, control, on_step=None, **kwargs):
        captured["construct"] = time.perf_counter() - t0
        captured["problem"] = pr
        return timer.run(pr, control, on_step=on_step, **kwargs)

    original = ant.run_steps
    ant.run_steps = stand_in  # run_antagonist_3d looks run_steps up at call time
    try:
        res = ant.run_antagonist_3d(s, comm)
    finally:
        ant.run_steps = original
    return CaseOutcome(captured["problem"], {"x_3d": float(res["x_3d"]),
                                             "force_N": float(res["force_N"])},
                       {"settings": {"r": s.r, "c": s.c, "cells_per_muscle": s.cells_per_muscle,
                                     "steps": s.steps}}, captured["construct"])
