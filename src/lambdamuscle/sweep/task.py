"""One run of a sweep, as a Dask task: the model file with the point's overrides, run into
its own folder by :func:`lambdamuscle.modelfile.run_model` (the path of ``lambdamuscle run
MODEL --set KEY=VALUE ... --out FOLDER --overwrite``) on one MPI rank, one thread.

The task never raises: a bad value (a :class:`ModelFileError`), a step that cannot be solved
and any other error give a row with ``status = "failed"`` and the error's first line. The
row is also written to ``FOLDER/sweep-run.json``; a later sweep skips the point when that
file says ``ok`` for the same overrides and the folder's manifest and ``summary.json`` say
the run finished (:func:`completed_row`).
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.run_folder import MANIFEST

__all__ = ["POINT_FILE", "THREAD_ENV", "completed_row", "run_point", "warm_up"]

POINT_FILE = "sweep-run.json"
#: set in every worker so that BLAS/OpenMP pools do not oversubscribe the cores
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1"}
_BASE = ("step", "time_s", "dt_s", "iterations", "residual_N", "update_m", "energy_J")


def _first_line(text: str) -> str:
    lines = [s.strip() for s in str(text).splitlines() if s.strip()]
    return lines[0] if lines else ""


def final_probes(results_csv: Path) -> dict[str, float]:
    """The probe columns of the last row of a run's results.csv ({} when there is none)."""
    try:
        with open(results_csv, newline="") as f:
            rows = list(csv.reader(f))
    except OSError:
        return {}
    if len(rows) < 2:
        return {}
    out = {}
    for name, value in zip(rows[0], rows[-1], strict=False):
        if name not in _BASE:
            try:
                out[name] = float(value)
            except ValueError:
                continue
    return out


def run_point(model_file: str, overrides: list[str], folder: str, index: int,
              params: dict) -> dict:
    """Run the model with ``overrides`` into ``folder``; the sweep-table row (never raises)."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    t0, c0 = time.perf_counter(), time.thread_time()
    out = Path(folder)
    row: dict = {"run": index, "folder": out.name, "status": "failed", "error": "",
                 "wall_s": 0.0, "cpu_s": 0.0, "steps": 0, "time_s": 0.0,
                 "newton_iterations": 0}
    try:
        from lambdamuscle._dolfinx import MPI
        from lambdamuscle.modelfile import ModelFileError, load_model, run_model

        try:
            model = load_model(model_file, list(overrides))
            res = run_model(model, out=out, progress=False, comm=MPI.COMM_SELF,
                            overwrite=True)
        except ModelFileError as exc:
            row["error"] = _first_line(str(exc))
        else:
            row.update(steps=res.steps, time_s=res.time,
                       newton_iterations=res.summary.get("newton_iterations_this_run", 0))
            if res.status == "finished":
                row["status"] = "ok"
            else:
                row["error"] = _first_line(res.report_text) or f"run {res.status}"
            row.update(final_probes(out / "results.csv"))
    except Exception as exc:  # a run's failure is data for the table, not a crash
        row["error"] = f"{type(exc).__name__}: {_first_line(str(exc))}"
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.thread_time() - c0  # the CPU time of the thread that ran it
    record = {"overrides": list(overrides), "params": params, "row": row}
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / POINT_FILE, json.dumps(record, indent=1, default=str))
    except OSError as exc:
        if row["status"] == "ok":
            row["status"] = "failed"
        row["error"] = row["error"] or f"cannot write {out / POINT_FILE}: {exc.strerror}"
    return row


def completed_row(folder: Path, overrides: list[str]) -> dict | None:
    """The recorded row of a finished run of these overrides in ``folder``, else None.

    Finished means: ``sweep-run.json`` says ok for the same overrides, the folder's manifest
    records ``results.csv`` and ``summary.json``, and ``summary.json`` says finished."""
    try:
        rec = json.loads((folder / POINT_FILE).read_text())
        files = json.loads((folder / MANIFEST).read_text()).get("files", [])
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(rec, dict) or rec.get("overrides") != list(overrides):
        return None
    row = rec.get("row")
    if not isinstance(row, dict) or row.get("status") != "ok":
        return None
    if not {"results.csv", "summary.json"} <= set(files):
        return None
    if not isinstance(summary, dict) or summary.get("status") != "finished":
        return None
    return row


def warm_up(model_file: str, overrides: list[str]) -> dict:
    """Make a fresh worker process ready to run: import DOLFINx and this package, load the
    model and build its problem once (the forms' compiled modules are loaded from the form
    cache, or compiled into it) on one rank, then drop it. The runs after it reuse the
    imported modules and loaded kernels, as a loop in one process does after its first run.
    Never raises (a model that cannot be built fails in its runs): returns the process id,
    the wall and CPU seconds spent, and the error's first line or ''."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    t0, c0 = time.perf_counter(), time.thread_time()
    error = ""
    try:
        from lambdamuscle._dolfinx import MPI
        from lambdamuscle.modelfile import load_model
        from lambdamuscle.modelfile.runner import prepare

        prepare(load_model(model_file, list(overrides)), comm=MPI.COMM_SELF)
    except Exception as exc:  # the runs report it
        error = f"{type(exc).__name__}: {_first_line(str(exc))}"
    return {"pid": os.getpid(), "wall_s": time.perf_counter() - t0,
            "cpu_s": time.thread_time() - c0, "error": error}
