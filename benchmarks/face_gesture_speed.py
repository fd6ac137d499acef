"""The closure gesture /p/ (the ``face-gesture`` bench case: DFM or Hill OOM, the jaw closing,
lip-lip contact by the augmented Lagrangian, the teeth support) near the speed limit: where
the time goes, per step and per piece, for the ramp (t <= 0.15 s, the commands and the jaw
move) and the hold (the commands held), and the final gesture measures of Newton / contact
variants against the first variant, in one process.

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/face_gesture_speed.py --model dfm \
        --t-end 1.0 --variant default --json benchmarks/results/face_gesture_speed_dfm.json

Each ``--variant NAME[:KEY=VALUE,...]`` is a run of the bundled gesture file with
``analysis.newton`` changed (``contact.KEY=VALUE`` changes the ``[[contact]]`` block
instead); ``default`` keeps the file. Per variant: the wall time of the stepping loop (after
a 2-step warm-up of the same variant that compiles the forms), the process CPU time summed
over ranks, the load average; per step: Newton iterations, factorisations, augmentations,
Newton solves, the residual / tangent / factor / solve split and the contact's own time
(search + projection, tangent entries, residual entries: inside the residual and tangent
figures); the final protrusions, aperture height and width, and the largest contact
penetration over the run (full-contact points; the teeth support's apart), with their
differences from the first variant.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

import lambdamuscle  # noqa: F401  (sets up dolfinx)
from lambdamuscle._dolfinx import MPI
from lambdamuscle.bench.cases import badin_dir
from lambdamuscle.experiments.gestures import (
    NodeDisplacements,
    gesture_model_dict,
    gesture_model_path,
    slit_height,
)
from lambdamuscle.experiments.lip_measures import lip_landmarks, measure_lips
from lambdamuscle.modelfile import prepare
from lambdamuscle.modelfile.build import step_control
from lambdamuscle.modelfile.model import model_from_dict
from lambdamuscle.solvers.stepping import run_steps

RAMP_END = 0.15  # the closure's commands and jaw ramp over 0.15 s, then hold
PIECES = ("residual", "tangent", "factor", "solve")
CONTACT_PIECES = ("contact_update", "contact_tangent", "contact_residual")
MEASURES = ("upper_lip_protrusion", "lower_lip_protrusion", "aperture_height",
            "aperture_width")


def parse_variant(text: str) -> tuple[str, dict, dict]:
    name, _, rest = text.partition(":")
    newton, contact = {}, {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        try:
            v = json.loads(value)
        except json.JSONDecodeError:
            v = value
        if key.startswith("contact."):
            contact[key.removeprefix("contact.")] = v
        else:
            newton[key] = v
    return name, newton, contact


def _model(law: str, t_end: float, newton: dict, contact: dict):
    raw = gesture_model_dict("closure", law, badin_dir(), t_end=t_end, progress=False)
    raw["analysis"].setdefault("newton", {}).update(newton)
    for block in raw.get("contact", []):
        block.update(contact)
    raw.setdefault("output", {})["xdmf_every"] = 0
    raw["output"]["checkpoint_every"] = 0
    return model_from_dict(raw, gesture_model_path("closure", law))


class _Clock:
    """Per-step sums of the pieces, from wrappers around the solver's and contact's methods."""

    def __init__(self, pr):
        self.step = dict.fromkeys(PIECES + CONTACT_PIECES + ("solves", "factorisations"), 0.0)
        solver, cs = pr._solver, pr.contact
        self.solver = solver
        orig_solve = solver.solve

        def solve(*args, **kwargs):
            f0 = solver.factorisations
            res = orig_solve(*args, **kwargs)
            for k in PIECES:
                self.step[k] += res.timings.get(k, 0.0)
            self.step["solves"] += 1
            self.step["factorisations"] += solver.factorisations - f0
            return res

        solver.solve = solve
        for name, key in (("update", "contact_update"), ("coo_values", "contact_tangent"),
                          ("add_residual", "contact_residual")):
            if cs is not None:
                setattr(cs, name, self._timed(getattr(cs, name), key))

    def _timed(self, f, key):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                self.step[key] += time.perf_counter() - t0
        return wrapper

    def take(self) -> dict:
        out = dict(self.step)
        for k in self.step:
            self.step[k] = 0.0
        return out


def run_variant(law: str, t_end: float, newton: dict, contact: dict, comm,
                warmup: bool = False) -> dict:
    model = _model(law, 2 * 0.005 if warmup else t_end, newton, contact)
    sim = prepare(model, comm)
    pr = sim.problem
    pr.build()
    marks = lip_landmarks(sim.mesh, slit_height(sim.mesh))
    nodes = marks.nodes
    probe = NodeDisplacements(pr, sim.mesh.points[nodes])
    clock = _Clock(pr)
    steps: list[dict] = []
    state = {"m": None, "pen": 0.0, "pen_edge": 0.0, "teeth": 0.0}
    out_s = [0.0]

    def on_step(rec) -> None:
        t0 = time.perf_counter()
        row = clock.take()
        res = pr.contact_results()
        pos = dict(zip(nodes.tolist(), sim.mesh.points[nodes] + probe.values(), strict=True))
        state["m"] = measure_lips(marks, pos)
        for r in res.values():
            state["pen"] = max(state["pen"], r["max_penetration_m"])
            state["pen_edge"] = max(state["pen_edge"], r["max_penetration_edge_m"])
        pen_teeth = max((pr.support_penetration(j) for j in range(len(pr.surface.supports)))
                        if hasattr(pr.surface, "supports") else [0.0], default=0.0)
        state["teeth"] = max(state["teeth"], pen_teeth)
        row.update(step=rec.step, time=rec.time, dt=rec.dt, iterations=rec.iterations,
                   cuts=rec.cuts, wall=rec.wall,
                   augmentations=int(sum(pr.contact.augmentations)) if pr.contact else 0,
                   active_points=int(sum(r["active_points"] for r in res.values())),
                   penetration_m=max((r["max_penetration_m"] for r in res.values()),
                                     default=0.0),
                   linearised=bool(rec.newton.linearised) if rec.newton else False,
                   measures={k: state["m"].get(k) for k in MEASURES},
                   teeth_penetration_m=pen_teeth,
                   tangent_entries_dropped=max((int(r["tangent_entries_dropped"])
                                                for r in res.values()), default=0))
        steps.append(row)
        out_s[0] += time.perf_counter() - t0

    cpu0 = time.process_time()
    t0 = time.perf_counter()
    summary = run_steps(pr, step_control(model), on_step=on_step)
    wall = time.perf_counter() - t0
    cpu = comm.allreduce(time.process_time() - cpu0, op=MPI.SUM)
    m = state["m"] or {}
    out = {"wall_s": wall, "cpu_s_all_ranks": cpu, "output_s": out_s[0],
           "load_average_after": os.getloadavg(),
           "failed_attempts": summary.failed_attempts, "steps": steps,
           "contact_evaluations": pr.contact.evaluations if pr.contact else 0,
           "contact_reused": pr.contact.reused if pr.contact else 0,
           # the kd-tree candidate searches done and kept (FacetSearch), all passes
           "contact_searches": _searches(pr, "searches"),
           "contact_searches_kept": _searches(pr, "reused"),
           # the most contact tangent entries outside the extra pattern at a step's end
           "tangent_entries_dropped_max": max((s["tangent_entries_dropped"] for s in steps),
                                              default=0),
           "contact_pattern_entries": int(len(pr.contact._keys)) if pr.contact else 0,
           "answers": {**{k: m.get(k) for k in MEASURES},
                       "max_penetration_m": state["pen"],
                       "max_penetration_edge_m": state["pen_edge"],
                       "max_teeth_penetration_m": state["teeth"]}}
    out["phases"] = {name: _phase([s for s in steps if sel(s["time"])], t_end_phase)
                     for name, sel, t_end_phase in (
                         ("ramp", lambda t: t <= RAMP_END + 1e-12, min(RAMP_END, t_end)),
                         ("hold", lambda t: t > RAMP_END + 1e-12, max(t_end - RAMP_END, 0)),
                         ("all", lambda t: True, t_end))}
    pr._solver.destroy()
    return out


def _searches(pr, what: str) -> int:
    cs = pr.contact
    if cs is None or not hasattr(cs, "_searches"):
        return 0
    return int(sum(getattr(s, what) for p in cs._searches for s in p))


def _phase(steps: list[dict], simulated: float) -> dict:
    """Sums over the phase's steps, and seconds per simulated second by piece."""
    if not steps:
        return {"steps": 0}
    keys = PIECES + CONTACT_PIECES + ("wall", "iterations", "factorisations", "augmentations",
                                      "solves", "cuts")
    tot = {k: float(sum(s[k] for s in steps)) for k in keys}
    out = {"steps": len(steps), "simulated_s": simulated, **tot}
    if simulated > 0:
        out["per_simulated_s"] = {k: tot[k] / simulated for k in PIECES + CONTACT_PIECES
                                  + ("wall",)}
    return out


def contact_replay(t_end: float, comm) -> dict:
    """The contact evaluation alone: the closure DFM run to ``t_end`` records the lip
    surfaces' displacements at every evaluation; those states are then evaluated again
    (search, projection, nodal normals, both passes) with a fresh search and projections
    from the facet centres at every state, and with the kept search and warm starts (the
    defaults), 3 rounds each; CPU time per evaluation (this rank) and the largest difference
    of the gaps of the points within h of the other surface."""
    from lambdamuscle.fem.contact_search import FacetSearch, nodal_normals

    model = _model("dfm", t_end, {}, {})
    pr = prepare(model, comm).problem
    pr.build()
    cs = pr.contact
    rec: list[np.ndarray] = []
    gather = cs._gather_u

    def spy(surface):
        u = gather(surface)
        rec.append(u.copy())
        return u

    cs._gather_u = spy
    run_steps(pr, step_control(model))
    cs._gather_u = gather
    a, b = cs.surfaces[0]
    states: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(0, len(rec) - 1, 2):
        if not states or not (np.array_equal(rec[i], states[-1][0])
                              and np.array_equal(rec[i + 1], states[-1][1])):
            states.append((rec[i], rec[i + 1]))
    _, h, radius = cs._eps[0]
    tol = cs.pairs[0].tangential_tolerance * h

    def evaluate(kept: bool) -> list[np.ndarray]:
        cs.warm_start = kept
        cs._searches = [[FacetSearch(move=cs.search_move * h if kept else 0.0)
                         for _ in cs._passes(0)]]
        cs._last_proj = [[None for _ in cs._passes(0)]]
        out = []
        for ua, ub in states:
            x = {id(a): a.X + ua, id(b): b.X + ub}
            for k, (s, m, *_) in enumerate(cs._passes(0)):
                _, _, _, _, g, near = cs._closest(0, k, x[id(s)], x[id(m)], radius, tol)
                nodal_normals(s.facets, x[id(s)], len(s.X))
                # the points within h of the other surface (those that can touch)
                out.append(np.where(near & (np.abs(g) <= h), g, 0.0))
        return out

    out = {"t_end": t_end, "evaluations": len(states), "rounds": {}}
    for _ in range(3):
        for name, kept in (("fresh_search_cold_projection", False),
                           ("kept_search_warm_projection", True)):
            c0 = time.process_time()
            gaps = evaluate(kept)
            out["rounds"].setdefault(name, []).append(
                (time.process_time() - c0) / len(states) * 1e3)
            out.setdefault("gaps", {})[name] = gaps
    ref, got = out["gaps"].pop("fresh_search_cold_projection"), out["gaps"].pop(
        "kept_search_warm_projection")
    out.pop("gaps")
    out["max_gap_difference_m"] = float(max(np.abs(x - y).max() for x, y in
                                            zip(ref, got, strict=True)))
    out["cpu_ms_per_evaluation"] = {k: float(np.median(v)) for k, v in out["rounds"].items()}
    out["searches"] = [int(s.searches) for s in cs._searches[0]]
    out["searches_kept"] = [int(s.reused) for s in cs._searches[0]]
    out["load_average_after"] = os.getloadavg()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--contact-replay", type=float, default=None, metavar="T",
                   help="only time the contact evaluation over the states of a T s run "
                        "(1 rank)")
    p.add_argument("--model", choices=("dfm", "hill"), default="dfm")
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--variant", action="append", default=None)
    p.add_argument("--json", required=True)
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    if args.contact_replay is not None:
        out = contact_replay(args.contact_replay, comm)
        if comm.rank == 0:
            print(json.dumps({k: v for k, v in out.items() if k != "rounds"}, default=float))
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1, default=float))
        return
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    result = {"model": args.model, "t_end": args.t_end, "ranks": comm.size,
              "load_average_start": os.getloadavg(), "variants": {}}
    ref = None
    for name, newton, contact in variants:
        run_variant(args.model, args.t_end, newton, contact, comm, warmup=True)
        r = run_variant(args.model, args.t_end, newton, contact, comm)
        r["newton"], r["contact"] = newton, contact
        if ref is None:
            ref = r["answers"]
        r["difference_from_first"] = {k: (None if r["answers"][k] is None or ref[k] is None
                                          else float(r["answers"][k] - ref[k]))
                                      for k in ref}
        result["variants"][name] = r
        if comm.rank == 0:
            ph = r["phases"]
            print(f"{name}: wall {r['wall_s']:.1f} s, cpu {r['cpu_s_all_ranks']:.1f} s, "
                  f"its {ph['all']['iterations']:.0f}, fact {ph['all']['factorisations']:.0f}"
                  f", aug {ph['all']['augmentations']:.0f}, solves {ph['all']['solves']:.0f}"
                  f", answers {r['answers']}", flush=True)
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(result, indent=1, default=float))
    if comm.rank == 0:
        print(json.dumps({n: {k: v["phases"][k].get("per_simulated_s") for k in
                              ("ramp", "hold")} for n, v in result["variants"].items()},
                         indent=1, default=float))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
