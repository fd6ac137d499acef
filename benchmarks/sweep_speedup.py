"""Speed-up of ``lambdamuscle sweep`` on 2 Dask workers against a sequential loop.

Run: .venv/bin/python benchmarks/sweep_speedup.py [--workers 2] [--nx 48]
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
"""

from __future__ import annotations

import argparse
import json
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
from lambdamuscle.sweep.task import run_point  # noqa: E402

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nx", type=int, default=48)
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
    from distributed import Client, LocalCluster

    from lambdamuscle.sweep.task import THREAD_ENV
    with Meter() as m:
        t = time.perf_counter()
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, env=dict(THREAD_ENV))
        client = Client(cluster)
        start_s = time.perf_counter() - t
        t = time.perf_counter()
        res = run_sweep(MODEL, axes, tmp / "sweep", overrides=over, client=client,
                        progress=False)
        sweep_s = time.perf_counter() - t
        phases["sweep"] = m.stop()
    client.close()
    cluster.close()
    phases["sweep"].update(cluster_start_s=round(start_s, 3), runs_s=round(sweep_s, 3))
    assert res.failed == 0, res.rows
    with Meter() as m:
        loop(points, over, tmp / "seq2")
    phases["sequential_2"] = m.stop()
    for a, b in zip(seq, res.rows, strict=True):
        assert abs(a["junction_ux_m"] - b["junction_ux_m"]) <= 1e-12 * abs(a["junction_ux_m"])
    seq_mean = (phases["sequential_1"]["wall_s"] + phases["sequential_2"]["wall_s"]) / 2
    out = {
        "what": f"8 antagonist runs (nx={args.nx}, 2x2 cross-section), sequential loop vs "
                f"lambdamuscle sweep on a LocalCluster of {args.workers} workers",
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "warmup_s": round(warm, 3), "load_average_at_start": load_start, "phases": phases,
        "speedup_runs": round(seq_mean / phases["sweep"]["runs_s"], 3),
        "speedup_with_cluster_start": round(seq_mean / phases["sweep"]["wall_s"], 3),
        "run_wall_s_sequential": [round(r["wall_s"], 3) for r in seq],
        "run_wall_s_sweep": [round(r["wall_s"], 3) for r in res.rows],
        "target": ">= 1.7 on 2 workers", "machine": describe(),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1))
    for k, v in phases.items():
        print(f"{k:13s} wall {v['wall_s']:7.2f} s  load(1 min) mean {v['loadavg_1min_mean']:5.2f}"
              f" max {v['loadavg_1min_max']:5.2f}  others used {v['others_cores_mean']:4.2f} "
              "cores")
    print(f"sweep: cluster start {start_s:.2f} s, runs {sweep_s:.2f} s")
    print(f"speed-up (mean sequential / sweep runs) = {out['speedup_runs']:.2f}x; "
          f"with the cluster start {out['speedup_with_cluster_start']:.2f}x (target >= 1.7)")
    print(f"written {RESULTS}")


if __name__ == "__main__":
    main()
