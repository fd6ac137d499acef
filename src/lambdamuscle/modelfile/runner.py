"""Run a model: outputs as the run goes, checkpoints, resume, and the report of a failed
step. Steps are those of :func:`lambdamuscle.solvers.stepping.run_steps`; a resumed run
restarts it at the checkpoint's time with the step size the uninterrupted run would have
taken next, so both take the same steps and end in the same state. A kept (lagged) Newton
tangent is dropped at every checkpoint, as a resumed run has none: the two runs then factorise
at the same iterations and stay equal to round-off."""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI
from lambdamuscle.fem.boundary import BoundaryError
from lambdamuscle.fem.solid import ModelError
from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.checkpoint import (
    CheckpointError,
    latest_checkpoint,
    read_checkpoint,
    write_checkpoint,
)
from lambdamuscle.materials.base import MaterialError
from lambdamuscle.modelfile.build import Simulation, build_simulation, step_control
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.failure import WorstCells, failure_report, write_failure
from lambdamuscle.modelfile.meshbuild import build_mesh
from lambdamuscle.modelfile.model import Model
from lambdamuscle.modelfile.outputs import FieldSeries, Probes, ResultsTable
from lambdamuscle.muscle.fe_muscle import MuscleError
from lambdamuscle.muscle.signals import SignalError
from lambdamuscle.solvers.stepping import StepFailedError, run_steps

__all__ = ["RunResult", "check_output_folder", "output_folder", "prepare", "run_model"]

CHECKPOINTS = "checkpoints"


@dataclass
class RunResult:
    status: str  # finished or failed
    out: Path
    steps: int
    time: float
    report: dict | None = None
    report_text: str = ""
    summary: dict = field(default_factory=dict)


def output_folder(model: Model, out: str | Path | None = None) -> Path:
    if out is not None:
        return Path(out)
    if model.spec.output.folder is not None:
        return Path(model.spec.output.folder)
    return Path("out") / model.name


def check_output_folder(model: Model, folder: Path, field_name: str = "output.folder",
                        comm=MPI.COMM_WORLD) -> None:
    """The folder can be created and written (before anything is computed)."""
    err = None
    if comm.rank == 0:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".write_test_{id(folder)}"
            probe.write_text("ok")
            probe.unlink()
        except OSError as exc:
            err = exc.strerror or str(exc)
    err = comm.bcast(err, root=0)
    if err is not None:
        raise ModelFileError(f"the output folder cannot be written ({err}); choose another "
                             "with --out DIR or output.folder", file=model.file,
                             path=field_name, value=str(folder))


def prepare(model: Model, comm=MPI.COMM_WORLD) -> Simulation:
    """Mesh, sets, fibres and the compiled FE problem; input errors as ModelFileError."""
    md = build_mesh(model)
    try:
        sim = build_simulation(model, md, comm)
        sim.problem.build()
    except (ModelError, BoundaryError, MuscleError, MaterialError, SignalError) as exc:
        raise ModelFileError(f"the model cannot be built: {exc}", file=model.file) from None
    return sim


def _say(comm, text: str) -> None:
    if comm.rank == 0:
        print(text, file=sys.stderr, flush=True)


def run_model(model: Model, out: str | Path | None = None, resume: str | Path | None = None,
              progress: bool | None = None, comm=MPI.COMM_WORLD) -> RunResult:
    spec_out = model.spec.output
    if resume is not None:
        out = Path(resume)
        field_name = "--resume"
        if not out.is_dir():
            raise ModelFileError("no such folder to resume", file=model.file, path="--resume",
                                 value=str(out))
        try:
            info = latest_checkpoint(out / CHECKPOINTS)
        except CheckpointError as exc:
            raise ModelFileError(str(exc), file=model.file, path="--resume",
                                 value=str(out)) from None
        if info is None:
            raise ModelFileError(f"no checkpoint in {out / CHECKPOINTS} (checkpoints are "
                                 "written when output.checkpoint_every > 0)",
                                 file=model.file, path="--resume", value=str(out))
        if info.get("meta", {}).get("identity") != model.identity():
            raise ModelFileError("the checkpoint was written for a different model (its mesh, "
                                 "materials, muscles, boundary or analysis differ); resume "
                                 "with the model file that started the run", file=model.file,
                                 path="--resume", value=str(out))
    else:
        out = output_folder(model, out)
        field_name = "--out" if out != output_folder(model) else "output.folder"
    out = Path(out)
    check_output_folder(model, out, field_name, comm)
    wall0 = time.perf_counter()
    sim = prepare(model, comm)
    pr = sim.problem
    ck_dir = out / CHECKPOINTS
    a = model.spec.analysis
    step0, t0, dt0 = 0, 0.0, a.dt
    if resume is not None:
        try:
            ck = read_checkpoint(ck_dir, comm=comm)
        except CheckpointError as exc:
            raise ModelFileError(str(exc), file=model.file, path="--resume",
                                 value=str(out)) from None
        pr.restore_state(ck.state)
        pr.set_time(ck.time)
        step0, t0 = ck.step, ck.time
        dt0 = float(np.clip(ck.meta["dt_next"], a.dt_min_value, a.dt_max_value))
        if t0 >= a.t_end * (1 - 1e-12):
            _say(comm, f"run: the checkpoint is at t = {t0:g} s >= t_end; nothing to do")
            return RunResult("finished", out, step0, t0)
    elif comm.rank == 0:
        shutil.rmtree(ck_dir, ignore_errors=True)
        for name in ("failure.json", "failure.txt", "summary.json"):
            (out / name).unlink(missing_ok=True)
    if comm.rank == 0:  # temporaries of atomic writes interrupted by a kill
        for f in out.glob(".*.tmp"):
            f.unlink(missing_ok=True)
    comm.Barrier()
    probes = Probes(pr, spec_out.probes)
    table = ResultsTable(out / "results.csv", probes.columns(), comm,
                         step0 if resume is not None else None)
    series = FieldSeries(pr, out, step0 if resume is not None else None) \
        if spec_out.xdmf_every > 0 else None
    if resume is None:
        table.append([0, 0.0, 0.0, 0, 0.0, 0.0, 0.0, *probes.values()])
        if series is not None:
            series.write(0, 0.0)
    control = step_control(model, t_start=t0, dt=dt0)
    stepped = pr
    if a.newton.continuation == "pseudo-transient":
        from lambdamuscle.solvers.continuation import ContinuedProblem

        stepped = ContinuedProblem(pr, a.dt)
    worst = WorstCells(sim)
    state = {"step": step0, "time": t0, "dt_next": dt0, "newton": 0, "steps": 0}
    eps = 1e-12 * a.t_end

    def checkpoint(step: int, t: float) -> None:
        write_checkpoint(ck_dir, step, t, pr.save_state(),
                         {"identity": model.identity(), "dt_next": state["dt_next"],
                          "model_file": str(model.file), "t_end": a.t_end}, comm=comm,
                         keep=spec_out.keep_checkpoints)
        if pr.solver is not None:
            pr.solver.invalidate_tangent()  # as a run resumed from here starts without one

    written = {"csv": step0, "xdmf": step0}

    def on_step(rec) -> None:
        step = step0 + rec.step
        if rec.cuts:
            state["dt_next"] = rec.dt
        elif rec.iterations <= control.easy_iterations:
            state["dt_next"] = state["dt_next"] * control.grow
        state["dt_next"] = float(np.clip(state["dt_next"], control.dt_min, control.dt_max))
        state.update(step=step, time=rec.time, newton=state["newton"] + rec.iterations,
                     steps=state["steps"] + 1)
        last = rec.time >= a.t_end - eps
        res = rec.newton
        row = [step, rec.time, rec.dt, rec.iterations,
               rec.residual_norms[-1] if rec.residual_norms else 0.0,
               res.update_norms[-1] if res is not None and res.update_norms else 0.0,
               res.energy_norms[-1] if res is not None and res.energy_norms else 0.0]
        state["row"] = row
        if step % spec_out.csv_every == 0 or last:
            table.append([*row, *probes.values()])
            written["csv"] = step
        if series is not None and (step % spec_out.xdmf_every == 0 or last):
            series.write(step, rec.time)
            written["xdmf"] = step
        if spec_out.checkpoint_every and (step % spec_out.checkpoint_every == 0 or last):
            checkpoint(step, rec.time)
        if bar is not None:
            bar.step(rec)

    show = spec_out.progress if progress is None else progress
    bar = None
    status, rep, text = "finished", None, ""
    try:
        if show and comm.rank == 0 and sys.stderr.isatty():
            from lambdamuscle.io.progress import StepProgress
            with StepProgress(model.spec.title or model.name, a.t_end) as bar:
                run_steps(stepped, control, on_step=on_step, on_failure_details=worst)
        else:
            run_steps(stepped, control, on_step=on_step, on_failure_details=worst)
    except StepFailedError as exc:
        status = "failed"
        rep = failure_report(exc, state["step"] + 1, state["step"], state["time"], worst.last,
                             model, out)
        # the last converged state (restored by the stepper) completes the outputs
        if written["csv"] != state["step"]:
            table.append([*state["row"], *probes.values()])
        if series is not None and written["xdmf"] != state["step"]:
            series.write(state["step"], state["time"])
        if spec_out.checkpoint_every:
            checkpoint(state["step"], state["time"])
        table.flush()
        if comm.rank == 0:
            text = write_failure(out, rep)
    summary = {
        "status": status, "model": str(model.file), "title": model.spec.title,
        "identity": model.identity(), "resumed_from_step": step0 if resume is not None else None,
        "steps": state["step"], "time": state["time"], "t_end": a.t_end,
        "steps_this_run": state["steps"], "newton_iterations_this_run": state["newton"],
        "cells": sim.mesh.num_cells, "ranks": comm.size,
        "dofs": pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs,
        "wall_s": time.perf_counter() - wall0, "warnings": list(model.warnings),
    }
    if comm.rank == 0:
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    return RunResult(status, out, state["step"], state["time"], rep, text, summary)
