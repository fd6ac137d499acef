"""Speed-up of ``lambdamuscle sweep`` on 2 Dask workers against a sequential loop.

Run: .venv/bin/python benchmarks/sweep_speedup.py [--workers 2] [--nx 48] [--out FILE.json]
Eight runs of the agonist-antagonist pair (examples/antagonist.toml, nx x 2 x 2 cells;
grid: the antagonist's sigma_max x the agonist's c) are done three times in one process:
a sequential loop (the sweep's own task function, one run after another), the sweep on a
LocalCluster of ``--workers`` single-threaded processes, and the sequential loop again (the
two loops bracket the sweep, so a change in the machine's load shows). One warm-up run
first fills the form cache. Printed and written to benchmarks/results/sweep_speedup.json:
each phase's wall time, the speed-up (mean sequential / sweep; the sweep with and without
starting the cluster), the load average through each phase, and the CPU time other
processes took meanwhile (all busy CPU time, psutil, minus this process tree's), since the
machine is shared. The sweep's final probe values must equal the loop's.

Per run, the wall AND the CPU seconds of the thread that ran it are recorded in the loop
and in the workers (the CPU time does not grow when other processes take the cores; the
wall time does), with the workers first made ready (``warm_workers``: imports, the model's
problem built once; timed apart). Two checks say where a gap comes from:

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
from lambdamuscle.sweep.engine import LOCAL_CONFIG, warm_workers  # noqa: E402
from lambdamuscle.sweep.task import THREAD_ENV, run_point, warm_up  # noqa: E402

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nx", type=int, default=48)
    ap.add_argument("--out", type=Path, default=RESULTS, help="the JSON written")
    args = ap.parse_args()
    over = [f"mesh.parameters.nx={args.nx}", "mesh.parameters.ny=2", "mesh.parameters.nz=2"]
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
    import dask
    from distributed import Client, LocalCluster

    with Meter() as m:
        t = time.perf_counter()
        with dask.config.set({**LOCAL_CONFIG,
                              "distributed.nanny.pre-spawn-environ": dict(THREAD_ENV)}):
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                   processes=True, dashboard_address=None,
                                   env=dict(THREAD_ENV))
        client = Client(cluster)
        start_s = time.perf_counter() - t
        t = time.perf_counter()
        warmed = warm_workers(client, MODEL, [*over, *points[0].overrides])
        warm_s = time.perf_counter() - t
        t = time.perf_counter()
        res = run_sweep(MODEL, axes, tmp / "sweep", overrides=over, client=client,
                        progress=False, warm=False)
        sweep_s = time.perf_counter() - t
        phases["sweep"] = m.stop()
    client.close()
    cluster.close()
    phases["sweep"].update(cluster_start_s=round(start_s, 3), warm_up_s=round(warm_s, 3),
                           runs_s=round(sweep_s, 3),
                           warm_up_per_worker=[{k: (round(v, 3) if isinstance(v, float)
                                                    else v) for k, v in w.items()}
                                               for w in warmed])
    assert res.failed == 0, res.rows
    with Meter() as m:
        prow, pool_start, pool_s = pool(points, over, tmp / "pool", args.workers)
        phases["pool"] = m.stop()
    phases["pool"].update(start_and_warm_up_s=round(pool_start, 3), runs_s=round(pool_s, 3))
    assert all(r["status"] == "ok" for r in prow), prow
    with Meter() as m:
        seq2 = loop(points, over, tmp / "seq2")
    phases["sequential_2"] = m.stop()
    kernel = parallel_kernel(args.workers)
    for a, b, c in zip(seq, res.rows, prow, strict=True):
        for other in (b, c):
            assert abs(a["junction_ux_m"] - other["junction_ux_m"]) <= \
                1e-12 * abs(a["junction_ux_m"])
    seq_mean = (phases["sequential_1"]["wall_s"] + phases["sequential_2"]["wall_s"]) / 2
    out = {
        "what": f"8 antagonist runs (nx={args.nx}, 2x2 cross-section), sequential loop vs "
                f"lambdamuscle sweep on a LocalCluster of {args.workers} workers",
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "warmup_s": round(warm, 3), "load_average_at_start": load_start, "phases": phases,
        "speedup_runs": round(seq_mean / phases["sweep"]["runs_s"], 3),
        "speedup_with_warm_up": round(seq_mean / (phases["sweep"]["runs_s"] + warm_s), 3),
        "speedup_with_cluster_start": round(seq_mean / phases["sweep"]["wall_s"], 3),
        "speedup_pool_runs": round(seq_mean / pool_s, 3),
        "per_run": {"sequential_1": _per_run(seq), "sweep": _per_run(res.rows),
                    "pool": _per_run(prow), "sequential_2": _per_run(seq2)},
        "parallel_kernel": kernel,
        "target": ">= 1.7 on 2 workers", "machine": describe(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    for k, v in phases.items():
        print(f"{k:13s} wall {v['wall_s']:7.2f} s  load(1 min) mean {v['loadavg_1min_mean']:5.2f}"
              f" max {v['loadavg_1min_max']:5.2f}  others used {v['others_cores_mean']:4.2f} "
              "cores")
    print(f"sweep: cluster start {start_s:.2f} s, warm-up {warm_s:.2f} s, runs {sweep_s:.2f} s;"
          f" plain pool: start + warm-up {pool_start:.2f} s, runs {pool_s:.2f} s")
    for k, v in out["per_run"].items():
        print(f"  per run {k:13s} wall {v['mean_wall_s']:6.3f} s  CPU {v['mean_cpu_s']:6.3f} s")
    print(f"parallel kernel: {args.workers} at once give {kernel['scaling']:.2f}x one "
          f"(alone {kernel['alone_wall_s']:.2f} s, together {kernel['together_wall_s']} s; "
          f"CPU per kernel x{kernel['cpu_inflation']:.2f} together)")
    print(f"speed-up (mean sequential / sweep runs) = {out['speedup_runs']:.2f}x; with the "
          f"warm-up {out['speedup_with_warm_up']:.2f}x; with the cluster start "
          f"{out['speedup_with_cluster_start']:.2f}x; plain pool {out['speedup_pool_runs']:.2f}x"
          " (target >= 1.7)")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
