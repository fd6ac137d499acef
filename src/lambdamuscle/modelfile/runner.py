"""Run a model: outputs as the run goes, checkpoints, resume, and the report of a failed
step. Steps are those of :func:`lambdamuscle.solvers.stepping.run_steps`; a resumed run
restarts it at the checkpoint's time with the step size the uninterrupted run would have
taken next, so both take the same steps and end in the same state. A kept (lagged) Newton
tangent is dropped at every checkpoint, as a resumed run has none: the two runs then factorise
at the same iterations and stay equal to round-off."""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI, PETSc
from lambdamuscle.fem.boundary import BoundaryError
from lambdamuscle.fem.solid import ModelError
from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.checkpoint import (
    LATEST,
    CheckpointError,
    clean_temporaries,
    file_name,
    read_checkpoint,
    write_checkpoint,
)
from lambdamuscle.io.run_folder import FolderError, RunFolder
from lambdamuscle.materials.base import MaterialError
from lambdamuscle.modelfile.build import Simulation, build_simulation, step_control
from lambdamuscle.modelfile.errors import ModelFileError
from lambdamuscle.modelfile.failure import WorstCells, failure_report, write_failure
from lambdamuscle.modelfile.interrupt import StopRequests
from lambdamuscle.modelfile.meshbuild import build_mesh
from lambdamuscle.modelfile.model import Model
from lambdamuscle.modelfile.outputs import FieldSeries, Probes, ResultsTable
from lambdamuscle.muscle.fe_muscle import MuscleError
from lambdamuscle.muscle.signals import SignalError
from lambdamuscle.solvers.stepping import StepFailedError, run_steps

__all__ = ["RunResult", "check_output_folder", "output_folder", "prepare", "run_model"]

CHECKPOINTS = "checkpoints"
#: the names a run writes at the top of its folder
PACKAGE_NAMES = ("results.csv", "summary.json", "failure.json", "failure.txt",
                 "displacement.xdmf", "fields", CHECKPOINTS)


@dataclass
class RunResult:
    status: str  # finished, failed or interrupted
    out: Path
    steps: int
    time: float
    report: dict | None = None
    report_text: str = ""
    summary: dict = field(default_factory=dict)
    #: the simulation in its final state (the last converged one after a failure)
    simulation: Simulation | None = None
    #: the signal that stopped an interrupted run (SIGINT 2, SIGTERM 15), else 0
    signum: int = 0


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
    except (RuntimeError, PETSc.Error) as exc:  # the initial state's solves (dynamics)
        what = f"PETSc error {exc.ierr}" if isinstance(exc, PETSc.Error) else str(exc)
        raise ModelFileError(f"the initial state cannot be solved ({what}); check the "
                             "material and muscle parameters (a value that overflows gives "
                             "inf) and the densities", file=model.file) from None
    return sim


def _say(comm, text: str) -> None:
    if comm.rank == 0:
        print(text, file=sys.stderr, flush=True)


def _unrecorded_results(out: Path) -> list[str]:
    """Files a run would replace or delete (results, snapshots, checkpoints) that are
    still there after --overwrite removed the manifest's files: not known to be ours."""
    found = [n for n in PACKAGE_NAMES if (out / n).is_file()]
    for sub, patterns in (("fields", ("step_*.xdmf", "step_*.h5")),
                          (CHECKPOINTS, ("ckpt_*.npz", LATEST))):
        for pat in patterns:
            found += sorted(f"{sub}/{f.name}" for f in (out / sub).glob(pat))
    return found


def _folder_error(model: Model, field_name: str, out: Path, problem: str) -> ModelFileError:
    return ModelFileError(problem, file=model.file, path=field_name, value=str(out))


def _claim_folder(model: Model, out: Path, field_name: str, resume: bool, overwrite: bool,
                  comm) -> RunFolder | None:
    """Lock the folder (rank 0) and, for a fresh run, refuse earlier results unless
    ``overwrite`` (which removes only the files of the manifest)."""
    err, notes, rf = None, [], None
    if comm.rank == 0:
        rf = RunFolder(out)
        try:
            rf.acquire(" ".join(sys.argv) or "lambdamuscle run")
            notes += rf.notes
            rf.load_manifest()
            if not resume:
                found = rf.foreign_entries()
                if found and overwrite:
                    removed = rf.remove_written()
                    if removed:
                        notes.append(f"{out}: --overwrite removed {len(removed)} file(s) an "
                                     "earlier run wrote")
                    found = _unrecorded_results(out)
                    if found:
                        err = (f"holds {', '.join(found)}, which lambdamuscle did not record "
                               "writing (no manifest entry), so --overwrite leaves them; "
                               "remove them yourself or choose another folder")
                elif found:
                    shown = ", ".join(found[:6]) + (", ..." if len(found) > 6 else "")
                    err = (f"the folder is not empty ({shown}); a fresh run does not mix its "
                           "results with others: give --overwrite to replace the files an "
                           "earlier lambdamuscle run wrote there (nothing else is removed), "
                           "--resume DIR to continue that run from its checkpoint, or "
                           "choose another folder")
        except FolderError as exc:
            err = str(exc)
        except OSError as exc:
            err = f"the output folder cannot be used ({exc.strerror or exc})"
        if err is not None and rf is not None:
            rf.release()
    err, notes = comm.bcast((err, notes), root=0)
    for n in notes:
        _say(comm, f"run: note: {n}")
    if err is not None:
        raise _folder_error(model, field_name, out, err)
    return rf


def _resume_checkpoint(model: Model, out: Path, comm):
    """The checkpoint to resume from (the newest intact one), checked against the model."""
    if not out.is_dir():
        raise ModelFileError("no such folder to resume", file=model.file, path="--resume",
                             value=str(out))
    ck_dir = out / CHECKPOINTS
    if comm.rank == 0:
        clean_temporaries(ck_dir)
    comm.Barrier()
    try:
        ck = read_checkpoint(ck_dir, comm=comm)
    except CheckpointError as exc:
        if "no checkpoint (" in str(exc) or not ck_dir.is_dir():
            raise ModelFileError(f"no checkpoint in {ck_dir} (checkpoints are written when "
                                 "output.checkpoint_every > 0, and when a run fails or is "
                                 "interrupted)", file=model.file, path="--resume",
                                 value=str(out)) from None
        raise ModelFileError(str(exc), file=model.file, path="--resume",
                             value=str(out)) from None
    if ck.note:
        _say(comm, f"run: note: {ck.note}")
    if ck.meta.get("identity") != model.identity():
        raise ModelFileError("the checkpoint was written for a different model (its mesh, "
                             "materials, muscles, boundary or analysis differ); resume "
                             "with the model file that started the run", file=model.file,
                             path="--resume", value=str(out))
    dt_next = ck.meta.get("dt_next")
    if isinstance(dt_next, bool) or not isinstance(dt_next, int | float) or \
            not math.isfinite(dt_next) or dt_next <= 0:
        raise ModelFileError(f"{ck.path}: damaged (meta dt_next = {dt_next!r}; allowed: a "
                             "finite step size > 0)", file=model.file, path="--resume",
                             value=str(out))
    return ck


def run_model(model: Model, out: str | Path | None = None, resume: str | Path | None = None,
              progress: bool | None = None, comm=MPI.COMM_WORLD,
              overwrite: bool = False,
              on_step: Callable[[Simulation, object], None] | None = None,
              files: tuple[str, ...] = ()) -> RunResult:
    """Run ``model`` into ``out`` (or output.folder), or continue the run in ``resume``.

    One run per folder (a lock); a fresh run refuses a folder that is not empty unless
    ``overwrite``, which removes only the files earlier runs recorded in the manifest
    (io/run_folder.py). A step that cannot be solved, SIGINT and SIGTERM all end with the
    outputs of the last converged step, a checkpoint of it and the summary.
    ``on_step(simulation, record)`` is called after each accepted step (after the outputs
    of that step). ``files``: names (relative to the folder) of further files the caller
    writes there, recorded in the manifest before the run starts (so ``--overwrite``
    replaces them too)."""
    ck = None
    if resume is not None:
        out = Path(resume)
        field_name = "--resume"
        ck = _resume_checkpoint(model, out, comm)
    else:
        out = output_folder(model, out)
        field_name = "--out" if out != output_folder(model) else "output.folder"
    out = Path(out)
    check_output_folder(model, out, field_name, comm)
    rf = _claim_folder(model, out, field_name, resume is not None, overwrite, comm)
    try:
        return _run(model, out, ck, progress, comm, rf, on_step, files)
    finally:
        if rf is not None:
            rf.release()


def _run(model: Model, out: Path, ck, progress, comm, rf: RunFolder | None,
         user_hook: Callable[[Simulation, object], None] | None = None,
         files: tuple[str, ...] = ()) -> RunResult:
    spec_out = model.spec.output
    resumed = ck is not None
    wall0 = time.perf_counter()
    sim = prepare(model, comm)
    pr = sim.problem
    ck_dir = out / CHECKPOINTS
    a = model.spec.analysis
    step0, t0, dt0 = 0, 0.0, a.dt
    if resumed:
        pr.restore_state(ck.state)
        pr.set_time(ck.time)
        step0, t0 = ck.step, ck.time
        dt0 = float(np.clip(ck.meta["dt_next"], a.dt_min_value, a.dt_max_value))
        if t0 >= a.t_end * (1 - 1e-12):
            _say(comm, f"run: the checkpoint is at t = {t0:g} s >= t_end; nothing to do")
            return RunResult("finished", out, step0, t0, simulation=sim)
    if comm.rank == 0:  # temporaries of atomic writes interrupted by a kill
        for name in PACKAGE_NAMES:
            for f in out.glob(f".{name}.*.tmp"):
                f.unlink(missing_ok=True)

    def record(*names) -> None:
        if rf is not None:
            rf.add(*names)

    record("results.csv", "summary.json", *files)
    comm.Barrier()
    probes = Probes(pr, spec_out.probes)
    table = ResultsTable(out / "results.csv", probes.columns(), comm,
                         step0 if resumed else None)
    series = None
    if spec_out.xdmf_every > 0:
        record("displacement.xdmf", "fields/.partial/")
        series = FieldSeries(pr, out, step0 if resumed else None)

    def write_fields(step: int, t: float) -> None:
        record(f"fields/step_{step:06d}.xdmf", f"fields/step_{step:06d}.h5")
        series.write(step, t)

    if not resumed:
        table.append([0, 0.0, 0.0, 0, 0.0, 0.0, 0.0, *probes.values()])
        if series is not None:
            write_fields(0, 0.0)
    control = step_control(model, t_start=t0, dt=dt0)
    stepped = pr
    if a.newton.continuation == "pseudo-transient":
        from lambdamuscle.solvers.continuation import ContinuedProblem

        stepped = ContinuedProblem(pr, a.dt)
    worst = WorstCells(sim)
    state = {"step": step0, "time": t0, "dt_next": dt0, "newton": 0, "steps": 0,
             "row": [step0, t0, 0.0, 0]}
    eps = 1e-12 * a.t_end
    checkpointed = {"step": step0 if resumed else -1}

    def checkpoint(step: int, t: float) -> None:
        record(f"{CHECKPOINTS}/{LATEST}", *(f"{CHECKPOINTS}/{file_name(step, r, comm.size)}"
                                            for r in range(comm.size)))
        write_checkpoint(ck_dir, step, t, pr.save_state(),
                         {"identity": model.identity(), "dt_next": state["dt_next"],
                          "model_file": str(model.file), "t_end": a.t_end}, comm=comm,
                         keep=spec_out.keep_checkpoints)
        checkpointed["step"] = step
        if pr.solver is not None:
            pr.solver.invalidate_tangent()  # as a run resumed from here starts without one

    written = {"csv": step0, "xdmf": step0}
    stop = StopRequests(comm)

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
            write_fields(step, rec.time)
            written["xdmf"] = step
        if spec_out.checkpoint_every and (step % spec_out.checkpoint_every == 0 or last):
            checkpoint(step, rec.time)
        if user_hook is not None:
            user_hook(sim, rec)
        if bar is not None:
            bar.step(rec)
        signum = stop.requested()
        if signum:
            raise _StopRequestedError(signum)

    def complete_outputs() -> None:
        """The last converged state (restored by the stepper) completes the outputs."""
        if written["csv"] != state["step"]:
            table.append([*state["row"], *probes.values()])
        if series is not None and written["xdmf"] != state["step"]:
            write_fields(state["step"], state["time"])
        if checkpointed["step"] != state["step"]:
            checkpoint(state["step"], state["time"])
        table.flush()

    show = spec_out.progress if progress is None else progress
    bar = None
    status, rep, text, signum = "finished", None, "", 0
    with stop:
        try:
            if show and comm.rank == 0 and sys.stderr.isatty():
                from lambdamuscle.io.progress import StepProgress
                with StepProgress(model.spec.title or model.name, a.t_end) as bar:
                    run_steps(stepped, control, on_step=on_step, on_failure_details=worst)
            else:
                run_steps(stepped, control, on_step=on_step, on_failure_details=worst)
        except StepFailedError as exc:
            status = "failed"
            rep = failure_report(exc, state["step"] + 1, state["step"], state["time"],
                                 worst.last, model, out, worst.j_range)
            complete_outputs()
            record("failure.json", "failure.txt")
            if comm.rank == 0:
                text = write_failure(out, rep)
        except _StopRequestedError as exc:
            status, signum = "interrupted", exc.signum
            complete_outputs()
    summary = {
        "status": status, "model": str(model.file), "title": model.spec.title,
        "identity": model.identity(), "resumed_from_step": step0 if resumed else None,
        "steps": state["step"], "time": state["time"], "t_end": a.t_end,
        "steps_this_run": state["steps"], "newton_iterations_this_run": state["newton"],
        "cells": sim.mesh.num_cells, "ranks": comm.size,
        "dofs": pr.W.dofmap.index_map.size_global * pr.W.dofmap.index_map_bs,
        "wall_s": time.perf_counter() - wall0, "warnings": list(model.warnings),
    }
    if signum:
        summary["signal"] = signal.Signals(signum).name
    if comm.rank == 0:
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    return RunResult(status, out, state["step"], state["time"], rep, text, summary,
                     simulation=sim, signum=signum)


class _StopRequestedError(Exception):
    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
