"""Dask worker preload of the sweep's local cluster: each worker makes itself ready while it
starts, before it joins the scheduler, so that no worker idles on a warm-up barrier and the
runs go to each worker as soon as it is ready.

``LocalCluster(..., preload=[__name__])`` imports this module in every worker process and
calls :func:`dask_setup` there, before the worker registers with the scheduler. When the
environment variable :data:`ENV` holds ``[model_file, overrides]`` (JSON),
:func:`~lambdamuscle.sweep.task.warm_up` runs (imports DOLFINx and this package, loads the
model, builds its problem once); otherwise only the imports are done. What it took is kept
in the process for :func:`record` (``client.run(record)``).
"""

from __future__ import annotations

import json
import os
import time

__all__ = ["ENV", "dask_setup", "record"]

#: JSON ``[model_file, [override, ...]]`` of the model to warm up with
ENV = "LAMBDAMUSCLE_SWEEP_WARM_UP"
_RECORD: dict = {}


def _process_start() -> float:
    try:
        import psutil

        return psutil.Process().create_time()
    except Exception:  # psutil missing or the process table unreadable: not recorded
        return float("nan")


def dask_setup(worker=None) -> None:
    """Warm this worker process up (never raises; an error is recorded and the runs report
    it). Records ``pid``, ``wall_s``/``cpu_s`` of the warm-up, ``error``, the Unix times
    ``process_started`` and ``ready`` (same host clock as the client's), and the process's
    CPU seconds before the warm-up (``cpu_before_s``: Python, Dask and the worker's start)
    and when ready (``process_cpu_s``)."""
    from lambdamuscle.sweep.task import THREAD_ENV, warm_up

    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    spec = os.environ.get(ENV, "")
    before = time.process_time()  # the process's CPU so far: Python, Dask, the worker
    t0, c0 = time.perf_counter(), time.thread_time()
    if spec:
        try:
            model, overrides = json.loads(spec)
            rec = warm_up(str(model), [str(o) for o in overrides])
        except (ValueError, TypeError) as exc:
            rec = {"pid": os.getpid(), "wall_s": time.perf_counter() - t0,
                   "cpu_s": time.thread_time() - c0,
                   "error": f"{ENV} = {spec[:200]!r}: {exc}; allowed: JSON "
                            "[model_file, [override, ...]]"}
    else:
        error = ""
        try:
            import lambdamuscle._dolfinx  # noqa: F401
            import lambdamuscle.modelfile  # noqa: F401
        except Exception as exc:  # the runs report it
            error = f"{type(exc).__name__}: {exc}"
        rec = {"pid": os.getpid(), "wall_s": time.perf_counter() - t0,
               "cpu_s": time.thread_time() - c0, "error": error}
    rec.update(process_started=_process_start(), ready=time.time(), model=bool(spec),
               cpu_before_s=before, process_cpu_s=time.process_time())
    _RECORD.clear()
    _RECORD.update(rec)


def record() -> dict:
    """What :func:`dask_setup` took in this process ({} when it did not run here)."""
    return dict(_RECORD)
