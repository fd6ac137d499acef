"""Run a grid of model runs on Dask distributed and tabulate them.

By default a :class:`distributed.LocalCluster` of ``workers`` processes (default: the core
count), each one thread and one MPI rank, with the BLAS/OpenMP thread counts set to 1
(:data:`~lambdamuscle.sweep.task.THREAD_ENV`) so that ``workers`` runs use ``workers``
cores. With ``scheduler`` (an address such as ``tcp://10.0.0.5:8786``) the runs go to the
workers of an existing cluster, e.g. SLURM or PBS jobs started by ``dask-jobqueue`` (README:
"Sweeps"); the model file and ``out`` must then be on a file system the workers share.

The local cluster is not waited for: :func:`local_cluster` returns once the scheduler is up,
every run is submitted at once, and the scheduler hands each worker one run at a time as it
joins or frees up. Each local worker makes itself ready while it starts, before it joins
(:mod:`~lambdamuscle.sweep.preload`: imports and the model's problem built once), so the
start of one worker overlaps the other's first runs and no worker waits on a warm-up
barrier. Workers of an existing cluster get a warm-up task each first
(:func:`warm_workers`).

``DIR/sweep.csv`` holds one row per point (run number, folder, status ``ok``/``failed``,
the error's first line, wall time, steps, the swept values and the final probe values),
rewritten atomically after each run that finishes, so a killed sweep keeps what it did.
Points whose folder holds a finished run of the same overrides are not run again
(:func:`~lambdamuscle.sweep.task.completed_row`). ``DIR`` is locked for one sweep at a time.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lambdamuscle.io.atomic import atomic_write_text
from lambdamuscle.io.run_folder import FolderError, RunFolder
from lambdamuscle.sweep.grid import GridAxis, SweepError, SweepPoint, expand_grid
from lambdamuscle.sweep.task import THREAD_ENV, completed_row, run_point, warm_up

__all__ = ["SweepResult", "SweepTable", "local_cluster", "local_config", "run_sweep",
           "warm_workers"]

HEAD = ["run", "folder", "status", "error", "wall_s", "cpu_s", "steps", "time_s",
        "newton_iterations"]
#: Dask settings of the local cluster: one failure retried; no statistical profiler (it
#: samples each worker's task thread every 10 ms, taking the GIL from the run); one run sent
#: to a worker at a time (a worker never holds a run queued while another is idle), so work
#: stealing has nothing to move; and fewer periodic wake-ups of the event loops (the tick
#: 200 ms instead of 20 ms, the nannies' memory check 1 s instead of 0.1 s, the system
#: monitor 2 s instead of 0.5 s), which otherwise take CPU from the runs on a machine whose
#: cores the workers fill (benchmarks/sweep_speedup.py, ``idle_overhead``)
LOCAL_CONFIG = {"distributed.scheduler.allowed-failures": 1,
                "distributed.worker.profile.enabled": False,
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.scheduler.work-stealing": False,
                "distributed.admin.tick.interval": "200ms",
                "distributed.worker.memory.monitor-interval": "1s",
                "distributed.admin.system-monitor.interval": "2s"}


def _cell(v):
    if isinstance(v, float):
        return f"{v:.12g}"
    if isinstance(v, list | dict | tuple):
        return json.dumps(v)
    return v


class SweepTable:
    """``sweep.csv``: the rows by run number; columns HEAD, the swept keys, then the probe
    columns in the order first seen."""

    def __init__(self, path: Path, keys: Sequence[str]):
        self.path = Path(path)
        self.keys = list(keys)
        self.rows: dict[int, dict] = {}

    def add(self, row: dict, params: dict) -> None:
        self.rows[int(row["run"])] = {**row, **params}

    def columns(self) -> list[str]:
        cols = HEAD + self.keys
        for run in sorted(self.rows):
            cols += [c for c in self.rows[run] if c not in cols]
        return cols

    def text(self) -> str:
        cols = self.columns()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for run in sorted(self.rows):
            r = self.rows[run]
            w.writerow([_cell(r.get(c, "")) for c in cols])
        return buf.getvalue()

    def write(self) -> None:
        atomic_write_text(self.path, self.text())


@dataclass
class SweepResult:
    out: Path
    table: Path
    rows: list[dict]
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    points: list[SweepPoint] = field(default_factory=list)
    #: per worker: what making it ready took (:func:`~lambdamuscle.sweep.task.warm_up`)
    warm_up: list[dict] = field(default_factory=list)


def local_config() -> dict:
    """The Dask settings of the sweep's local cluster (:data:`LOCAL_CONFIG` and the BLAS
    thread counts set before each worker process is spawned). They must hold while the
    cluster's workers are created, i.e. for the cluster's life (:func:`local_cluster`)."""
    return {**LOCAL_CONFIG, "distributed.nanny.pre-spawn-environ": dict(THREAD_ENV)}


def local_cluster(n: int, warm: tuple[str, list[str]] | None = None):
    """A client of a LocalCluster of ``n`` single-threaded worker processes, and the
    cluster, returned once the scheduler is up while the workers still start (each runs
    :mod:`~lambdamuscle.sweep.preload` first: imports and, with ``warm = (model_file,
    overrides)``, the model's problem built once, before it joins). Runs submitted at once
    go to each worker as it joins. Call it inside ``dask.config.set(local_config())``."""
    from distributed import Client, LocalCluster

    from lambdamuscle.sweep import preload

    env = dict(THREAD_ENV)
    if warm is not None:
        env[preload.ENV] = json.dumps([str(warm[0]), list(warm[1])])
    cluster = LocalCluster(n_workers=0, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR, env=env,
                           preload=[preload.__name__])
    client = Client(cluster)  # before scale(): a client made after it waits for the workers
    cluster.scale(n)
    return client, cluster


def _client(scheduler: str | None, workers: int | None, warm=None):
    """A Dask client: to ``scheduler``, else to a :func:`local_cluster` of ``workers``."""
    from distributed import Client

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler!r}: cannot connect ({exc}); allowed: "
                             "the address of a running Dask scheduler, e.g. "
                             "tcp://HOST:8786") from None
    n = workers if workers is not None else (os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"--workers = {workers!r}: allowed: a whole number >= 1")
    return local_cluster(n, warm)


def warm_workers(client, model_file: Path, overrides: list[str]) -> list[dict]:
    """:func:`warm_up` once on each worker the client has now (as a task pinned to it, in
    the thread the runs use); what each took."""
    addresses = list(client.scheduler_info().get("workers", {}))
    futures = [client.submit(warm_up, str(model_file), overrides, workers=[a],
                             allow_other_workers=False, pure=False,
                             key=f"lambdamuscle-warm-{i}-{os.getpid()}-{id(overrides)}")
               for i, a in enumerate(addresses)]
    done = []
    for fut in futures:
        try:
            done.append(fut.result())
        except Exception as exc:  # a worker lost while warming: its runs will say so
            done.append({"error": f"{type(exc).__name__}: {exc}"})
    return done


def _progress(show: bool):
    if not show:
        return None
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from lambdamuscle.io.progress import console

    return Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("runs, {task.fields[failed]} failed"), TimeElapsedColumn(),
                    console=console)


def run_sweep(model_file: str | Path, axes: Sequence[GridAxis], out: str | Path, *,
              overrides: Sequence[str] = (), scheduler: str | None = None,
              workers: int | None = None, progress: bool | None = None,
              client=None, on_row: Callable[[dict], None] | None = None,
              warm: bool = True) -> SweepResult:
    """Run every point of the grid ``axes`` (each with ``overrides`` first) into
    ``out/<point name>`` and write ``out/sweep.csv``; see the module docstring.

    ``client``: an existing :class:`distributed.Client` to use (then ``scheduler`` and
    ``workers`` are not used). ``on_row(row)`` is called as each run finishes. ``warm``:
    first make each worker ready (:func:`~lambdamuscle.sweep.task.warm_up`: imports, the
    model's problem built once), so that no run carries a worker's start-up;
    ``result.warm_up`` records what each took."""
    model_file = Path(model_file).resolve()
    if not model_file.is_file():
        raise SweepError(f"MODEL.toml = {str(model_file)!r}: no such file")
    out = Path(out).resolve()
    points = expand_grid(axes)
    table = SweepTable(out / "sweep.csv", [ax.key for ax in axes])
    lock = RunFolder(out)
    try:
        lock.acquire(" ".join(sys.argv) or "lambdamuscle sweep")
    except FolderError as exc:
        raise SweepError(f"--out {str(out)!r}: {exc}") from None
    try:
        atomic_write_text(out / "sweep.json", json.dumps(
            {"model": str(model_file), "set": list(overrides),
             "grid": {ax.key: list(ax.texts) for ax in axes},
             "runs": [p.name for p in points]}, indent=1))
        todo, skipped = [], 0
        for p in points:
            row = completed_row(out / p.name, [*overrides, *p.overrides])
            if row is None:
                todo.append(p)
            else:
                table.add(row, p.params)
                skipped += 1
        table.write()
        result = SweepResult(out, table.path, [], skipped=skipped, points=points)
        if todo:
            _run(model_file, todo, out, list(overrides), table, result, scheduler, workers,
                 progress, client, on_row, warm)
        result.rows = [table.rows[r] for r in sorted(table.rows)]
        result.failed = sum(r.get("status") != "ok" for r in result.rows)
        return result
    finally:
        lock.release()


def _run(model_file: Path, todo: list[SweepPoint], out: Path, overrides: list[str],
         table: SweepTable, result: SweepResult, scheduler, workers, progress, client,
         on_row, warm: bool = True) -> None:
    import dask
    import distributed  # noqa: F401  (its defaults join dask.config before the set below)

    with contextlib.ExitStack() as stack:
        cluster = None
        if client is None:
            if scheduler is None:  # the local cluster's settings hold while it lives
                stack.enter_context(dask.config.set(local_config()))
            spec = (str(model_file), [*overrides, *todo[0].overrides]) if warm else None
            client, cluster = _client(scheduler, workers, spec)
            if cluster is not None:
                stack.callback(cluster.close)
            stack.callback(client.close)  # (callbacks run last first: the client first)
        if cluster is not None:
            _first_worker(client, cluster)
        if warm and cluster is None:  # existing workers: a warm-up task on each, first
            result.warm_up = warm_workers(client, model_file,
                                          [*overrides, *todo[0].overrides])
        _submit_and_collect(model_file, todo, out, overrides, table, result, progress,
                            client, on_row)
        if cluster is not None:  # what each worker's start-up warm-up took
            from lambdamuscle.sweep import preload

            try:
                result.warm_up = [r for r in client.run(preload.record).values() if r]
            except Exception as exc:  # a lost worker: the table has the runs
                result.warm_up = [{"error": f"{type(exc).__name__}: {exc}"}]


def _first_worker(client, cluster, poll_s: float = 1.0) -> None:
    """Wait until one local worker has joined (the runs cannot start before), or raise a
    SweepError when every worker failed to start (no run would ever be taken)."""
    from distributed.core import Status

    dead = (Status.failed, Status.closed, Status.closing, Status.closing_gracefully)
    while True:
        try:
            client.wait_for_workers(1, timeout=poll_s)
            return
        except TimeoutError:
            pass
        nannies = list(cluster.workers.values())
        if nannies and all(getattr(w, "status", None) in dead for w in nannies):
            raise SweepError("no local Dask worker could start (see the log above); check "
                             "that `python -c 'import lambdamuscle.sweep.preload'` works")


def _submit_and_collect(model_file: Path, todo: list[SweepPoint], out: Path,
                        overrides: list[str], table: SweepTable, result: SweepResult,
                        progress, client, on_row) -> None:
    """Submit every run at once (the scheduler hands each to a worker as one is free or
    joins) and write each row as it comes back."""
    from distributed import as_completed

    show = (sys.stderr.isatty() if progress is None else progress)
    bar = _progress(show)
    try:
        futures = {}
        for p in todo:
            fut = client.submit(run_point, str(model_file), [*overrides, *p.overrides],
                                str(out / p.name), p.index, p.params, pure=False,
                                key=f"lambdamuscle-sweep-{p.index}-{os.getpid()}-{id(out)}")
            futures[fut] = p
        failed = 0
        if bar is not None:
            bar.start()
            task = bar.add_task("sweep", total=len(todo), failed=0)
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # the worker died (a crash, memory): the run failed
                first = (str(exc).splitlines() or [""])[0]
                row = {"run": p.index, "folder": p.name, "status": "failed",
                       "error": f"the worker running it was lost ({type(exc).__name__}: "
                                f"{first})", "wall_s": float("nan")}
            table.add(row, p.params)
            table.write()
            result.ran += 1
            failed += row.get("status") != "ok"
            if bar is not None:
                bar.update(task, advance=1, failed=failed)
            if on_row is not None:
                on_row(row)
    finally:
        if bar is not None:
            bar.stop()
