"""Speed-up of ``lambdamuscle sweep`` on 2 Dask workers against a sequential loop, counted
from the cluster's start.

Run: .venv/bin/python benchmarks/sweep_speedup.py [--workers 2] [--nx 48] [--dt 0.1]
     [--out FILE.json]
Eight runs of the agonist-antagonist pair (examples/antagonist.toml, nx x 2 x 2 cells, steps
of ``--dt`` over its pseudo-time [0, 1]: a smaller dt is a longer run; grid: the
antagonist's sigma_max x the agonist's c) are done in one process: a sequential loop (the
sweep's own task function, one run after another), ``run_sweep`` on its own LocalCluster of
``--workers`` single-threaded processes (timed from the call, so the scheduler's and the
workers' start and their warm-up are counted), a plain process pool, and the sequential loop
again (the two loops bracket the rest, so a change in the machine's load shows). One run
first fills the form cache. Written to benchmarks/results/sweep_speedup.json: each phase's
wall time; the speed-up (mean sequential / sweep) to the last row and to the call's return
(the cluster closed), and after the first worker is ready; when each worker process
started and was ready; the load average through each phase and the CPU time other
processes took meanwhile (all busy CPU time, psutil, minus this process tree's), since the
machine is shared. The sweep's final probe values must equal the loop's.

Per run, the wall AND the CPU seconds of the thread that ran it are recorded in the loop
and in the workers (the CPU time does not grow when other processes take the cores; the
wall time does). Two checks say where a gap comes from:

- ``pool``: the same runs on a plain ``concurrent.futures`` pool of ``--workers`` spawned
  processes (warmed by the same function), no Dask: Dask's own share of the gap;
- ``parallel_kernel``: a fixed pure-CPU kernel (no memory traffic) timed alone and as
  ``--workers`` processes at once: ``scaling`` = workers x t_alone / t_together is what
  the cores give at best (2.0 for two free cores; near 1 when the "cores" are two
  hardware threads of one core, or another job holds one).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import logging
import multiprocessing as mp
import os
import tempfile
import threading
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import psutil  # noqa: E402

from lambdamuscle.bench.machine import describe  # noqa: E402
from lambdamuscle.sweep import expand_grid, parse_grid, run_sweep  # noqa: E402
from lambdamuscle.sweep.task import run_point, warm_up  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "examples" / "antagonist.toml"
RESULTS = REPO / "benchmarks" / "results" / "sweep_speedup.json"
GRID = ["muscles[1].parameters.sigma_max=0.8e5,1.0e5,1.2e5,1.4e5",
        "muscles[0].parameters.c=100,124"]


class Meter:
    """Load average samples and the CPU seconds of others over a phase."""

    def __init__(self):
        self.me = psutil.Process()

    def _ours(self) -> float:
        total = 0.0
        for p in [self.me, *self.me.children(recursive=True)]:
            try:
                t = p.cpu_times()
                total += t.user + t.system
            except psutil.Error:
                continue
        t = self.me.cpu_times()
        return total + t.children_user + t.children_system

    def __enter__(self):
        self.samples, self._stop = [], threading.Event()
        self.busy0 = _busy()
        self.ours0 = self._ours()
        self.t0 = time.perf_counter()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        while not self._stop.is_set():
            self.samples.append(os.getloadavg()[0])
            self._stop.wait(2.0)

    def stop(self, extra_ours: float = 0.0) -> dict:
        wall = time.perf_counter() - self.t0
        self._stop.set()
        self._thread.join()
        busy = _busy() - self.busy0
        ours = self._ours() - self.ours0 + extra_ours
        return {"wall_s": round(wall, 3), "loadavg_1min_mean": round(
            sum(self.samples) / max(len(self.samples), 1), 2),
            "loadavg_1min_max": round(max(self.samples, default=0.0), 2),
            "cpu_busy_s": round(busy, 2), "cpu_ours_s": round(ours, 2),
            "cpu_others_s": round(max(busy - ours, 0.0), 2),
            "others_cores_mean": round(max(busy - ours, 0.0) / wall, 2)}

    def __exit__(self, *exc):
        pass


def _busy() -> float:
    t = psutil.cpu_times()
    return t.user + t.nice + t.system + getattr(t, "irq", 0) + getattr(t, "softirq", 0)


def loop(points, over, root: Path) -> list[dict]:
    rows = []
    for p in points:
        rows.append(run_point(str(MODEL), [*over, *p.overrides], str(root / p.name),
                              p.index, p.params))
        assert rows[-1]["status"] == "ok", rows[-1]
    return rows


def _kernel(n: int = 3_000_000) -> tuple[float, float]:
    """A fixed pure-Python CPU load (integer arithmetic, no memory traffic): (wall, CPU) s."""
    t, c = time.perf_counter(), time.process_time()
    x = 0
    for i in range(n):
        x = (x * 31 + i) & 0xFFFF
    return time.perf_counter() - t, time.process_time() - c


def parallel_kernel(workers: int) -> dict:
    """The kernel alone, then ``workers`` copies at once in spawned processes."""
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(workers, mp_context=ctx) as ex:
        list(ex.map(_kernel, [1000] * workers))  # the processes started
        alone = ex.submit(_kernel).result()
        together = list(ex.map(_kernel, [3_000_000] * workers))
    t_together = max(w for w, _ in together)
    return {"alone_wall_s": round(alone[0], 3), "alone_cpu_s": round(alone[1], 3),
            "together_wall_s": [round(w, 3) for w, _ in together],
            "together_cpu_s": [round(c, 3) for _, c in together],
            "scaling": round(workers * alone[0] / t_together, 3),
            # CPU seconds per kernel together / alone: ~1 where each process has a core of
            # its own, ~workers where they share one core's throughput (hardware threads)
            "cpu_inflation": round(sum(c for _, c in together) / len(together) / alone[1],
                                   3)}


def _pool_run(args):
    return run_point(*args)


def pool(points, over, root: Path, workers: int) -> tuple[list[dict], float, float]:
    """The runs on a plain pool of spawned processes: rows, start + warm-up s, runs s."""
    ctx = mp.get_context("spawn")
    t = time.perf_counter()
    ex = cf.ProcessPoolExecutor(workers, mp_context=ctx)
    with ex:
        list(ex.map(warm_up, [str(MODEL)] * workers,
                    [[*over, *points[0].overrides]] * workers))
        start = time.perf_counter() - t
        t = time.perf_counter()
        rows = list(ex.map(_pool_run, [(str(MODEL), [*over, *p.overrides],
                                        str(root / p.name), p.index, p.params)
                                       for p in points]))
        runs = time.perf_counter() - t
    return rows, start, runs


def _per_run(rows) -> dict:
    wall = [round(r["wall_s"], 3) for r in rows]
    cpu = [round(r["cpu_s"], 3) for r in rows]
    return {"wall_s": wall, "cpu_s": cpu, "mean_wall_s": round(sum(wall) / len(wall), 3),
            "mean_cpu_s": round(sum(cpu) / len(cpu), 3)}


def idle_overhead(workers: int, seconds: float) -> dict:
    """CPU seconds the main process (scheduler, nannies, client) and each worker take while a
    local cluster of ``workers`` idles ``seconds``: with Dask's defaults and with the sweep's
    settings (LOCAL_CONFIG); what the event loops' periodic work takes from the runs."""
    import dask
    from distributed import Client, LocalCluster

    from lambdamuscle.sweep.engine import LOCAL_CONFIG

    def used(a, b):
        return (b.user + b.system) - (a.user + a.system)

    out = {"idle_s": seconds}
    for name, cfg in (("dask_defaults", {"distributed.worker.profile.enabled": False}),
                      ("sweep_settings", LOCAL_CONFIG)):
        with dask.config.set(cfg):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.CRITICAL)
            client = Client(cluster)
            client.wait_for_workers(workers)
            me = psutil.Process()
            kids = [k for k in me.children(recursive=True)
                    if k.pid in set(client.run(os.getpid).values())]
            k0, m0 = [k.cpu_times() for k in kids], me.cpu_times()
            time.sleep(seconds)
            k1, m1 = [k.cpu_times() for k in kids], me.cpu_times()
            client.close()
            cluster.close()
        out[name] = {"main_process_cpu_s": round(used(m0, m1), 3),
                     "worker_cpu_s": [round(used(a, b), 3) for a, b in zip(k0, k1,
                                                                            strict=True)]}
    return out


def thread_loop(points, over, root: Path) -> list[dict]:
    """The loop in a second thread of this process (as a worker runs its tasks, no Dask):
    whether a run costs more CPU off the main thread."""
    box: list = []
    th = threading.Thread(target=lambda: box.append(loop(points, over, root)))
    th.start()
    th.join()
    return box[0]


def sweep_phase(axes, over, root: Path, workers: int) -> tuple:
    """``run_sweep`` on its own local cluster, timed from the call (cluster start included)
    to the last row, and to the return (cluster closed); per worker, when it was ready."""
    stamps = []
    main_cpu0 = time.process_time()
    t_call, unix_call = time.perf_counter(), time.time()
    res = run_sweep(MODEL, axes, root, overrides=over, workers=workers, progress=False,
                    on_row=lambda row: stamps.append(time.perf_counter()))
    t_return = time.perf_counter()
    ready = sorted(w["ready"] - unix_call for w in res.warm_up if "ready" in w)
    started = sorted(w["process_started"] - unix_call for w in res.warm_up
                     if "process_started" in w)
    last_row = max(stamps) - t_call
    timing = {"to_last_row_s": round(last_row, 3), "call_s": round(t_return - t_call, 3),
              # the scheduler, the nannies and the client: CPU the workers do not get
              "main_process_cpu_s": round(time.process_time() - main_cpu0, 3),
              "close_s": round(t_return - max(stamps), 3),
              "worker_process_started_s": [round(x, 3) for x in started],
              "worker_ready_s": [round(x, 3) for x in ready],
              "runs_after_first_ready_s": round(last_row - ready[0], 3) if ready else None,
              "warm_up_per_worker": [{k: (round(v, 3) if isinstance(v, float) else v)
                                      for k, v in w.items()} for w in res.warm_up]}
    return res, timing


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nx", type=int, default=48)
    ap.add_argument("--dt", type=float, default=0.1,
                    help="the step of the antagonist's pseudo-time [0, 1]: the run length "
                         "(default 0.1: 10 steps)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="the JSON written")
    ap.add_argument("--no-pool", action="store_true", help="skip the plain-pool phase")
    ap.add_argument("--idle", type=float, default=10.0,
                    help="seconds of the idle-cluster overhead check (0: skip; default 10)")
    ap.add_argument("--no-thread", action="store_true",
                    help="skip the loop in a second thread")
    args = ap.parse_args()
    over = [f"mesh.parameters.nx={args.nx}", "mesh.parameters.ny=2", "mesh.parameters.nz=2",
            f"analysis.dt={args.dt!r}"]
    axes = parse_grid(GRID)
    points = expand_grid(axes)
    tmp = Path(tempfile.mkdtemp(prefix="sweep_speedup_"))
    load_start = list(os.getloadavg())
    t = time.perf_counter()
    run_point(str(MODEL), [*over, *points[0].overrides], str(tmp / "warmup"), 0, {})
    warm = time.perf_counter() - t
    phases = {}
    with Meter() as m:
        seq = loop(points, over, tmp / "seq1")
    phases["sequential_1"] = m.stop()
    with Meter() as m:
        res, timing = sweep_phase(axes, over, tmp / "sweep", args.workers)
        phases["sweep"] = m.stop()
    phases["sweep"].update(timing)
    assert res.failed == 0, res.rows
    prow, pool_start, pool_s = [], float("nan"), float("nan")
    if not args.no_pool:
        with Meter() as m:
            prow, pool_start, pool_s = pool(points, over, tmp / "pool", args.workers)
            phases["pool"] = m.stop()
        phases["pool"].update(start_and_warm_up_s=round(pool_start, 3),
                              runs_s=round(pool_s, 3))
        assert all(r["status"] == "ok" for r in prow), prow
    trow = []
    if not args.no_thread:
        with Meter() as m:
            trow = thread_loop(points, over, tmp / "thread")
        phases["thread_loop"] = m.stop()
    with Meter() as m:
        seq2 = loop(points, over, tmp / "seq2")
    phases["sequential_2"] = m.stop()
    kernel = parallel_kernel(args.workers)
    idle = idle_overhead(args.workers, args.idle) if args.idle > 0 else None
    for i, a in enumerate(seq):
        for other in (res.rows[i], *(rows[i] for rows in (prow, trow) if rows)):
            assert abs(a["junction_ux_m"] - other["junction_ux_m"]) <= \
                1e-12 * abs(a["junction_ux_m"])
    seq_mean = (phases["sequential_1"]["wall_s"] + phases["sequential_2"]["wall_s"]) / 2
    seq_cpu = sum(r["cpu_s"] for r in seq + seq2) / 2
    sw = phases["sweep"]
    # CPU-bound estimate (each worker a core of its own, the main process's CPU shared out):
    # what the speed-up from the cluster's start would be on a quiet machine; a model, not
    # a measurement, for runs measured under load
    ready_cpu = [w["process_cpu_s"] for w in res.warm_up if "process_cpu_s" in w]
    runs_cpu = sum(r["cpu_s"] for r in res.rows)
    est = (seq_cpu / (sum(ready_cpu) / len(ready_cpu) + (runs_cpu + sw["main_process_cpu_s"])
                      / args.workers)) if ready_cpu else None
    out = {
        "what": f"8 antagonist runs (nx={args.nx}, 2x2 cross-section, dt={args.dt}), "
                f"sequential loop vs lambdamuscle sweep on its own LocalCluster of "
                f"{args.workers} workers, timed from the cluster's start",
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "warmup_s": round(warm, 3), "load_average_at_start": load_start, "phases": phases,
        "sequential_mean_wall_s": round(seq_mean, 3),
        "sequential_mean_run_s": round(seq_mean / len(points), 3),
        "sequential_cpu_s": round(seq_cpu, 3),
        "speedup_from_cluster_start": round(seq_mean / sw["to_last_row_s"], 3),
        "speedup_whole_call": round(seq_mean / sw["call_s"], 3),
        "speedup_runs_after_first_worker_ready": (
            round(seq_mean / sw["runs_after_first_ready_s"], 3)
            if sw["runs_after_first_ready_s"] else None),
        "cpu_bound_estimate": {
            "what": "loop CPU / (a worker's CPU to be ready + (the runs' CPU in the workers + "
                    "the main process's CPU) / workers)",
            "worker_ready_cpu_s": [round(c, 3) for c in ready_cpu],
            "sweep_runs_cpu_s": round(runs_cpu, 3),
            "speedup_from_cluster_start": round(est, 3) if est else None},
        "speedup_pool_with_start": (round(seq_mean / (pool_start + pool_s), 3)
                                    if prow else None),
        "speedup_pool_runs": round(seq_mean / pool_s, 3) if prow else None,
        "per_run": {"sequential_1": _per_run(seq), "sweep": _per_run(res.rows),
                    **({"pool": _per_run(prow)} if prow else {}),
                    **({"thread_loop": _per_run(trow)} if trow else {}),
                    "sequential_2": _per_run(seq2)},
        "parallel_kernel": kernel, "idle_overhead": idle,
        "target": ">= 1.7 on 2 workers, from the cluster's start", "machine": describe(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    for k, v in phases.items():
        print(f"{k:13s} wall {v['wall_s']:7.2f} s  load(1 min) mean {v['loadavg_1min_mean']:5.2f}"
              f" max {v['loadavg_1min_max']:5.2f}  others used {v['others_cores_mean']:4.2f} "
              "cores")
    print(f"sweep: workers started at {sw['worker_process_started_s']} s, ready at "
          f"{sw['worker_ready_s']} s, last row at {sw['to_last_row_s']:.2f} s, returned at "
          f"{sw['call_s']:.2f} s (main process CPU {sw['main_process_cpu_s']:.2f} s); plain "
          f"pool: start + warm-up {pool_start:.2f} s, runs {pool_s:.2f} s")
    for k, v in out["per_run"].items():
        print(f"  per run {k:13s} wall {v['mean_wall_s']:6.3f} s  CPU {v['mean_cpu_s']:6.3f} s")
    print(f"parallel kernel: {args.workers} at once give {kernel['scaling']:.2f}x one "
          f"(alone {kernel['alone_wall_s']:.2f} s, together {kernel['together_wall_s']} s; "
          f"CPU per kernel x{kernel['cpu_inflation']:.2f} together)")
    print(f"run length {seq_mean / len(points):.2f} s: speed-up from the cluster's start "
          f"{out['speedup_from_cluster_start']:.2f}x (whole call, cluster closed: "
          f"{out['speedup_whole_call']:.2f}x; runs after the first worker is ready "
          f"{out['speedup_runs_after_first_worker_ready']:.2f}x); plain pool with its start "
          f"{out['speedup_pool_with_start']}x, runs only {out['speedup_pool_runs']}x"
          " (target >= 1.7)")
    if idle:
        print(f"idle cluster, {args.idle:g} s: CPU of the main process / workers with Dask's "
              f"defaults {idle['dask_defaults']['main_process_cpu_s']} / "
              f"{idle['dask_defaults']['worker_cpu_s']} s, with the sweep's settings "
              f"{idle['sweep_settings']['main_process_cpu_s']} / "
              f"{idle['sweep_settings']['worker_cpu_s']} s")
    print(f"CPU-bound estimate of the speed-up from the cluster's start: "
          f"{out['cpu_bound_estimate']['speedup_from_cluster_start']}x (workers ready after "
          f"{out['cpu_bound_estimate']['worker_ready_cpu_s']} s CPU)")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
