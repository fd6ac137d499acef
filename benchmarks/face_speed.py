"""The Badin face near the speed limit: iterations per step and why, and the final lip
positions of Newton variants against a tight-tolerance reference, in one process.

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/face_speed.py --model dfm \
        --t-end 1.0 --variant reference:rtol=1e-10 --variant default \
        --variant fast:rtol=1e-5 --json out/face_speed.json

Each ``--variant NAME[:KEY=VALUE,...]`` is a run of the bundled face model file with
``analysis.newton`` (and ``predictor=...`` for ``analysis.predictor``) changed; ``default``
keeps the file. Keys ``mat_mumps_icntl_N`` / ``mat_mumps_cntl_N`` make
``analysis.newton.petsc_options`` the default MUMPS options plus these (e.g.
``blr:mat_mumps_icntl_35=2,mat_mumps_cntl_7=1e-6``: MUMPS's block low-rank factorisation).
Per variant: wall time of the stepping loop (the problem built and its forms compiled
beforehand by a 2-step warm-up of the same variant), Newton iterations per step,
factorisations, the residual / tangent / factor / solve split, the lip displacements at the
end and their difference from the first variant (the reference; or, with ``--reference
FILE.json:VARIANT``, from that variant of an earlier run), relative to the reference
protrusion; the process CPU time summed over ranks (less sensitive to a loaded machine than
the wall time), factorisations, tangent ages and residual norms per step. The order is
repeated ``--repeats`` times, alternating the variants, so the machine's load hits all
alike.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import lambdamuscle  # noqa: F401  (sets up dolfinx)
from lambdamuscle._dolfinx import MPI
from lambdamuscle.bench import machine
from lambdamuscle.bench.cases import badin_dir
from lambdamuscle.bench.instrument import RunTimer
from lambdamuscle.experiments.protrusion import (
    LipProbe,
    ProtrusionSettings,
    protrusion_simulation,
)
from lambdamuscle.models.face_setup import badin_setup
from lambdamuscle.solvers.newton import DEFAULT_PETSC_OPTIONS


def parse_variant(text: str) -> tuple[str, dict, dict]:
    name, _, rest = text.partition(":")
    newton, analysis = {}, {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        try:
            v = json.loads(value)
        except json.JSONDecodeError:
            v = value
        if key.startswith("mat_mumps_"):
            newton.setdefault("petsc_options", dict(DEFAULT_PETSC_OPTIONS))[key] = v
            continue
        (analysis if key in ("predictor",) else newton)[key] = v
    return name, newton, analysis


def run_variant(setup, model: str, t_end: float, dt: float, newton: dict, analysis: dict,
                comm) -> dict:
    s = ProtrusionSettings(model=model, t_end=t_end, dt=dt, show_progress=False,
                           newton=dict(newton))
    if analysis:
        import lambdamuscle.experiments.protrusion as prot

        base = prot.protrusion_model

        def patched(setup_, s_):
            m = base(setup_, s_)
            for k, v in analysis.items():
                setattr(m.spec.analysis, k, v)
            return m

        prot.protrusion_model = patched
        try:
            sim, control = protrusion_simulation(setup, s, comm)
        finally:
            prot.protrusion_model = base
    else:
        sim, control = protrusion_simulation(setup, s, comm)
    pr = sim.problem
    probe = LipProbe(pr, setup.mesh.points[[setup.upper_lip_node, setup.lower_lip_node]])
    rows = []
    timer = RunTimer()
    cpu0 = time.process_time()
    summary = timer.run(pr, control, on_step=lambda rec: rows.append((rec.time,
                                                                       *probe.values())))
    split = {k: float(comm.allreduce(v, op=MPI.MAX)) for k, v in timer.split().items()}
    its = [s.iterations for s in summary.steps]
    lin = [s.newton.linearised for s in summary.steps
           if s.newton is not None and hasattr(s.newton, "linearised")]
    wall = float(comm.allreduce(timer.wall_s, op=MPI.MAX))
    cpu = float(comm.allreduce(time.process_time() - cpu0, op=MPI.SUM))
    return {"wall_s": wall, "wall_s_per_simulated_s": wall / t_end, "steps": len(its),
            "newton_iterations": int(sum(its)), "iterations_per_step": its,
            "mean_iterations_per_step": float(np.mean(its)) if its else 0.0,
            "residual_assemblies": timer.residual_assemblies,
            "factorisations": int(sum(s.newton.factorisations for s in summary.steps
                                      if s.newton is not None)),
            "factorisations_per_step": [s.newton.factorisations if s.newton is not None
                                        else 0 for s in summary.steps],
            "tangent_age_per_step": [getattr(s.newton, "tangent_age", 0)
                                     if s.newton is not None else 0 for s in summary.steps],
            "residual_norms_per_step": [list(map(float, s.residual_norms))
                                        for s in summary.steps],
            "cpu_s_all_ranks": cpu,
            "failed_attempts": summary.failed_attempts, "split_total_s": split,
            "upper_lip_dx_m": rows[-1][1], "lower_lip_dx_m": rows[-1][2],
            "trajectory": rows, "linearised_steps": int(sum(lin)) if lin else None}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--model", choices=("dfm", "hill"), default="dfm")
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--dt", type=float, default=0.005)
    p.add_argument("--variant", action="append", default=[])
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", default=None)
    p.add_argument("--reference", default=None,
                   help="FILE.json[:VARIANT]: compare with that variant of an earlier run "
                   "(the same model, t-end and dt) instead of the first variant of this one")
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    variants = [parse_variant(v) for v in (args.variant or ["default"])]
    setup = badin_setup(badin_dir())
    out = {"machine": machine.describe() if hasattr(machine, "describe") else {},
           "load_average_start": machine.load_average(), "ranks": comm.size,
           "model": args.model, "t_end": args.t_end, "dt": args.dt, "variants": {}}
    for _name, newton, analysis in variants:  # warm-up: forms compiled, caches filled
        run_variant(setup, args.model, 2 * args.dt, args.dt, newton, analysis, comm)
    for rep in range(args.repeats):
        for name, newton, analysis in variants:
            t0 = time.perf_counter()
            res = run_variant(setup, args.model, args.t_end, args.dt, newton, analysis, comm)
            res["process_s"] = time.perf_counter() - t0
            res["settings"] = {"newton": newton, "analysis": analysis}
            out["variants"].setdefault(name, []).append(res)
            if comm.rank == 0:
                print(f"{name} (repeat {rep}): wall {res['wall_s']:.2f} s, "
                      f"{res['mean_iterations_per_step']:.2f} it./step, "
                      f"{res['factorisations']} factorisations, upper "
                      f"{res['upper_lip_dx_m'] * 1e3:.5f} mm, lower "
                      f"{res['lower_lip_dx_m'] * 1e3:.5f} mm", flush=True)
    ref = out["variants"][variants[0][0]][0]
    if args.reference:
        path, _, vname = args.reference.partition(":")
        earlier = json.loads(Path(path).read_text())
        for key in ("model", "t_end", "dt"):
            if earlier[key] != out[key]:
                raise SystemExit(f"--reference {path}: {key} = {earlier[key]!r}, this run "
                                 f"{out[key]!r}")
        vname = vname or next(iter(earlier["variants"]))
        ref = earlier["variants"][vname][0]
        out["reference"] = {"file": path, "variant": vname,
                            "upper_lip_dx_m": ref["upper_lip_dx_m"],
                            "lower_lip_dx_m": ref["lower_lip_dx_m"]}
    for runs in out["variants"].values():
        for r in runs:
            r["upper_lip_relative_difference"] = abs(r["upper_lip_dx_m"]
                                                     - ref["upper_lip_dx_m"]) \
                / abs(ref["upper_lip_dx_m"])
            r["lower_lip_relative_difference"] = abs(r["lower_lip_dx_m"]
                                                     - ref["lower_lip_dx_m"]) \
                / abs(ref["lower_lip_dx_m"])
            tr, tref = np.array(r["trajectory"]), np.array(ref["trajectory"])
            if tr.shape == tref.shape:
                scale = np.abs(tref[:, 1:]).max()
                r["trajectory_max_difference_relative"] = float(
                    np.abs(tr[:, 1:] - tref[:, 1:]).max() / scale)
    out["load_average_end"] = machine.load_average()
    if comm.rank == 0:
        for name, runs in out["variants"].items():
            r = runs[-1]
            print(f"{name}: best wall {min(x['wall_s'] for x in runs):.2f} s, "
                  f"{r['mean_iterations_per_step']:.2f} it./step, upper diff "
                  f"{r['upper_lip_relative_difference']:.2e}, lower diff "
                  f"{r['lower_lip_relative_difference']:.2e}, trajectory diff "
                  f"{r.get('trajectory_max_difference_relative', float('nan')):.2e}")
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
