"""``lambdamuscle bench``: every case in fresh processes, with a warm-up process first.

For each case: a warm-up process (the small variant that compiles and caches the same forms;
its time is reported as ``warmup_s``), then the timed run on 1 rank, and with ``ranks`` N > 1
the same under ``mpiexec -n N`` with the speed-up against 1 rank (residual + tangent
assembly, and total wall) and the check that the answers agree to 1e-6 relative.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from lambdamuscle.bench import machine
from lambdamuscle.bench.cases import (
    CASES,
    DEFAULT_CASES,
    FACE_T_END,
    badin_missing_message,
    check_case_names,
)
from lambdamuscle.bench.cube import FEBIO, febio_per_iteration_s

SCHEMA = "lambdamuscle-bench/1"
ANSWER_RTOL = 1e-6
TARGETS = {
    "overhead_ratio_max": 1.3,
    "cube_wall_ratio_to_febio_max": 1.0,
    "face_wall_s_per_simulated_s_max": 60.0,
    "assembly_speedup_2_ranks_min": 1.6,
}
#: one BLAS/OpenMP thread per process unless the caller set otherwise (FEBio's figures are
#: for one thread; with ranks = cores, more threads would oversubscribe the cores)
DEFAULT_THREADS = "1"


def mpiexec_path() -> str:
    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    found = shutil.which("mpiexec")
    if not found:
        raise FileNotFoundError("mpiexec not found (next to the Python interpreter or on PATH)")
    return found


def worker_env() -> dict:
    env = dict(os.environ)
    for k in machine.THREAD_VARIABLES:
        env.setdefault(k, DEFAULT_THREADS)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_worker(case: str, ranks: int = 1, warmup: bool = False, t_end: float | None = None,
               timeout: float | None = None, repeats: int = 3,
               profile: str | None = None) -> dict:
    """One worker process; returns its JSON (status failed when the process died)."""
    with tempfile.TemporaryDirectory(prefix="lm_bench_") as tmp:
        out = Path(tmp) / "result.json"
        cmd = [sys.executable, "-m", "lambdamuscle.bench.worker", case, "--out", str(out),
               "--repeats", str(repeats)]
        if warmup:
            cmd.append("--warmup")
        if t_end is not None:
            cmd += ["--t-end", repr(float(t_end))]
        if profile:
            cmd += ["--profile", str(Path(profile).resolve())]
        if ranks > 1:
            cmd = [mpiexec_path(), "-n", str(ranks), *cmd]
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                  env=worker_env())
        except subprocess.TimeoutExpired:
            return {"case": case, "ranks": ranks, "status": "failed",
                    "message": f"timed out after {timeout:g} s", "process_wall_s": timeout}
        wall = time.perf_counter() - t0
        if out.exists():
            res = json.loads(out.read_text())
        else:
            tail = (proc.stdout + proc.stderr)[-3000:]
            res = {"case": case, "ranks": ranks, "status": "failed",
                   "message": f"worker exited with {proc.returncode} without a result: {tail}"}
        res["process_wall_s"] = wall
        res["command"] = " ".join(cmd[cmd.index("-m"):]) if "-m" in cmd else " ".join(cmd)
        return res


def relative_difference(a: dict, b: dict) -> float:
    """Largest |a - b| / max(|a|, |b|) over the keys both have (0 where both are 0)."""
    worst = 0.0
    for k in a.keys() & b.keys():
        x, y = float(a[k]), float(b[k])
        scale = max(abs(x), abs(y))
        if scale > 0.0:
            worst = max(worst, abs(x - y) / scale)
    return worst


def speedup(one: dict, many: dict) -> dict:
    s1, sn = one["split_total_s"], many["split_total_s"]
    a1, an = s1["residual"] + s1["tangent"], sn["residual"] + sn["tangent"]
    diff = relative_difference(one["answers"], many["answers"])
    return {"ranks": many["ranks"], "assembly": a1 / an if an > 0 else None,
            "residual": s1["residual"] / sn["residual"] if sn["residual"] > 0 else None,
            "tangent": s1["tangent"] / sn["tangent"] if sn["tangent"] > 0 else None,
            "factor_solve": (s1["factor"] + s1["solve"]) / (sn["factor"] + sn["solve"])
            if sn["factor"] + sn["solve"] > 0 else None,
            "total": one["wall_s"] / many["wall_s"] if many["wall_s"] > 0 else None,
            "same_newton_iterations": one["newton_iterations_all"]
            == many["newton_iterations_all"],
            "answers_max_relative_difference": diff, "answers_agree": diff <= ANSWER_RTOL}


def febio_comparison(case: str, res: dict, many: dict | None = None) -> dict | None:
    """The cube against FEBio: the whole run (FEBIO) and, per Newton iteration, against its
    quiet Pardiso figures: 1 rank against 1 thread and, with ``many`` (a 2-rank run), 2
    ranks against 2 threads (``per_iteration``: s, and the ratio: < 1 is faster)."""
    if not case.startswith("cube-") or res.get("status") != "ok":
        return None
    size = case.split("-")[1]
    if not size.isdigit():
        return None
    n = int(size)
    out: dict = {}
    ref = FEBIO.get(n)
    if ref is not None:
        out |= {"febio": ref, "wall_ratio": res["wall_s"] / ref["wall_s"],
                "newton_iteration_ratio": res["newton_iterations"] / ref["newton_iterations"],
                "time_per_iteration_ratio": res["iteration_s"]
                / (ref["wall_s"] / ref["newton_iterations"])}
    per = {}
    for run in (res, many):
        if run is None or run.get("status") != "ok" or run["ranks"] not in (1, 2):
            continue
        # a PARDISO run's threads (MKL_NUM_THREADS): 1 rank x 2 threads against 2 threads
        threads = int((run.get("memory") or {}).get("pardiso", {}).get("threads", 1))
        cores = run["ranks"] * threads
        febio = febio_per_iteration_s(n, cores)
        if febio is not None:
            key = f"{run['ranks']}_rank_vs_{cores}_thread" if threads == 1 else \
                f"{run['ranks']}_rank_{threads}_threads_vs_{cores}_threads"
            per[key] = {"lambdamuscle_s": run["iteration_s"], "febio_pardiso_s": febio,
                        "ratio": run["iteration_s"] / febio}
    if per:
        out["per_iteration"] = per
    return out or None


def evaluate_targets(cases: dict) -> list[dict]:
    """Each target of the issue, per case where it applies: value, limit, met."""
    out = []
    for name, c in cases.items():
        one = (c.get("runs") or {}).get("1")
        if not one or one.get("status") != "ok":
            continue
        out.append({"target": "overhead_ratio <= 1.3", "case": name,
                    "value": one["overhead_ratio"],
                    "met": one["overhead_ratio"] <= TARGETS["overhead_ratio_max"]})
        if (c.get("febio") or {}).get("wall_ratio") is not None:
            r = c["febio"]["wall_ratio"]
            out.append({"target": "cube wall time <= FEBio's (ratio <= 1)", "case": name,
                        "value": r, "met": r <= TARGETS["cube_wall_ratio_to_febio_max"]})
        for key, per in ((c.get("febio") or {}).get("per_iteration") or {}).items():
            out.append({"target": "time per Newton iteration < FEBio Pardiso's (ratio < 1)",
                        "case": name, "value": per["ratio"], "against": key,
                        "met": per["ratio"] < 1.0})
        if name in CASES and CASES[name].kind == "face":  # the dynamic face cases
            best = min((r for r in c["runs"].values() if r.get("status") == "ok"),
                       key=lambda r: r["wall_s"] / r["info"]["simulated_s"])
            per_s = best["wall_s"] / best["info"]["simulated_s"]
            out.append({"target": "face: 1 s simulated in <= 60 s wall (2 cores)", "case": name,
                        "value": per_s, "ranks": best["ranks"],
                        "note": f"wall per simulated second, from {best['info']['simulated_s']}"
                                " s simulated",
                        "met": per_s <= TARGETS["face_wall_s_per_simulated_s_max"]})
        sp = c.get("speedup")
        if sp and sp.get("ranks") == 2 and sp.get("assembly"):
            out.append({"target": "2 ranks: assembly speed-up >= 1.6", "case": name,
                        "value": sp["assembly"],
                        "met": sp["assembly"] >= TARGETS["assembly_speedup_2_ranks_min"]
                        and sp["answers_agree"]})
    return out


def run_bench(names: Sequence[str] | None = None, ranks: int = 1,
              json_out: str | Path | None = None, t_end: float | None = None,
              timeout: float | None = None, repeats: int = 3,
              log: Callable[[str], None] = print) -> dict:
    """Run the cases (default :data:`DEFAULT_CASES`) and write the JSON (when asked)."""
    cases = check_case_names(list(names) if names else list(DEFAULT_CASES))
    if ranks < 1:
        raise ValueError(f"ranks = {ranks} must be >= 1")
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    result = {"schema": SCHEMA, "started": started, "command": sys.argv,
              "ranks": [1] if ranks == 1 else [1, ranks], "targets_definition": TARGETS,
              "machine": machine.describe() | {
                  "load_average_start": machine.load_average(),
                  "busy_processes_start": machine.busy_processes()},
              "cases": {}}
    cpus = result["machine"]["usable_cpus"] or 1
    if ranks > cpus:
        log(f"bench: warning: {ranks} ranks on {cpus} usable CPUs (oversubscribed)")
    for case in cases:
        entry: dict = {"description": case.description}
        result["cases"][case.name] = entry
        if case.needs_badin:
            missing = badin_missing_message()
            if missing:
                entry.update({"status": "skipped", "message": missing})
                log(f"bench: {case.name}: skipped: {missing}")
                continue
        case_t_end = (t_end if t_end is not None else FACE_T_END) if case.kind == "face" \
            else None
        log(f"bench: {case.name}: warm-up (form compilation) ...")
        warm = run_worker(case.name, 1, warmup=True, timeout=timeout)
        entry["warmup_s"] = warm.get("process_wall_s")
        entry["warmup_status"] = warm.get("status")
        if warm.get("status") != "ok":
            entry.update({"status": warm.get("status"), "message": warm.get("message")})
            log(f"bench: {case.name}: warm-up {warm.get('status')}: {warm.get('message')}")
            continue
        entry["runs"] = {}
        for n in result["ranks"]:
            log(f"bench: {case.name}: {n} rank{'s' if n > 1 else ''} ...")
            res = run_worker(case.name, n, t_end=case_t_end, timeout=timeout, repeats=repeats)
            entry["runs"][str(n)] = res
            if res.get("status") != "ok":
                log(f"bench: {case.name} ({n} ranks): {res.get('status')}: "
                    f"{res.get('message')}")
                continue
            log(f"bench: {case.name} ({n} rank{'s' if n > 1 else ''}): "
                f"{res['newton_iterations']} Newton it., wall {res['wall_s']:.2f} s, "
                f"overhead_ratio {res['overhead_ratio']:.2f} (CPU time: "
                f"{res.get('overhead_ratio_cpu', float('nan')):.2f})")
        runs = entry["runs"]
        ok = {k: r for k, r in runs.items() if r.get("status") == "ok"}
        entry["status"] = "ok" if len(ok) == len(runs) else "failed"
        if "1" in ok and len(result["ranks"]) > 1 and str(ranks) in ok:
            entry["speedup"] = speedup(ok["1"], ok[str(ranks)])
        if "1" in ok:
            entry["febio"] = febio_comparison(case.name, ok["1"], ok.get("2"))
        if json_out is not None:  # keep what is measured so far
            _write(result, json_out)
    first = next((r for c in result["cases"].values() for r in (c.get("runs") or {}).values()
                  if r.get("status") == "ok"), None)
    if first:
        result["machine"]["petsc_version"] = first.get("petsc_version")
        result["machine"]["mpi_library"] = first.get("mpi_library")
        result["machine"]["worker_thread_environment"] = first.get("thread_environment")
    result["machine"]["load_average_end"] = machine.load_average()
    result["machine"]["busy_processes_end"] = machine.busy_processes()
    result["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    result["targets"] = evaluate_targets(result["cases"])
    if json_out is not None:
        _write(result, json_out)
    return result


def _write(result: dict, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(path)


def format_table(result: dict) -> str:
    """A Markdown table of the cases (1 rank; the N-rank columns where measured)."""
    head = ("| case | elements | dofs | steps | Newton it. | wall s | per it. s: residual / "
            "tangent / factor / solve / state / output / other | overhead_ratio | "
            "FEBio wall ratio | FEBio it. ratio | peak RSS MiB |")
    lines = [head, "| " + " | ".join(["---"] * 11) + " |"]
    speed = []
    for name, c in result["cases"].items():
        one = (c.get("runs") or {}).get("1")
        if not one or one.get("status") != "ok":
            lines.append(f"| {name} | {c.get('status')}: {c.get('message', '')[:60]} |"
                         + " |" * 9)
            continue
        p = one["per_iteration_s"]
        split = " / ".join(f"{p[k]:.4f}" for k in ("residual", "tangent", "factor", "solve",
                                                    "state", "output", "other"))
        fb = c.get("febio")
        ratios = (f"{fb['wall_ratio']:.2f} | {fb['newton_iteration_ratio']:.2f}"
                  if fb and "wall_ratio" in fb else "- | -")
        lines.append(
            f"| {name} | {one['elements']} | {one['dofs']} | {one['steps']} | "
            f"{one['newton_iterations']} | {one['wall_s']:.2f} | {split} | "
            f"{one['overhead_ratio']:.2f} | {ratios} | {one['peak_rss_mib']:.0f} |")
        sp = c.get("speedup")
        if sp:
            many = c["runs"][str(sp["ranks"])]
            speed.append(f"| {name} | {sp['ranks']} | {many['wall_s']:.2f} | "
                         f"{sp['assembly']:.2f} | {sp['factor_solve']:.2f} | "
                         f"{sp['total']:.2f} | {sp['answers_max_relative_difference']:.1e} |")
    if speed:
        lines += ["", "| case | ranks | wall s | assembly speed-up | factor+solve speed-up | "
                  "total speed-up | answers: max rel. difference |",
                  "| " + " | ".join(["---"] * 7) + " |", *speed]
    return "\n".join(lines)
