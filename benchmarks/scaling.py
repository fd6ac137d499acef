"""Scaling of Newton's linear solves on the muscle cube: direct (MUMPS LU on the condensed S)
against iterative (GMRES + Schur fieldsplit with GAMG, solvers/krylov.py), time and memory
against unknowns.

Each run is one ``lambdamuscle.bench.worker`` process (the bench's timers; cube cases
``cube-N`` and ``cube-N-iter``, 1 or 2 ranks, to pseudo-time ``--t-end``: 10 t_end of the
cube's steps of 0.1) writing its JSON into RUNS; runs already there are read, not repeated.
The figure and the fits use the runs to t_end <= ``--t-end`` (default 0.2: one or two steps,
so that the big cases fit in the time of a shared machine). From them:
``results/scaling.json`` (per run: unknowns, wall time, Newton iterations, wall and CPU time
per Newton iteration, Krylov iterations per Newton iteration, peak memory of every rank, the
answers and their difference from the direct run of the same N and t_end) and
``results/scaling.png`` (log-log: time per Newton iteration and peak memory per rank against
unknowns, with n^1 and n^1.2 drawn through the smallest iterative run). The exponent of time
per Newton iteration from the smallest to the largest run of a path and rank count is fitted
on the two ends.

Run one at a time (the big cases use most of the machine):

    .venv/bin/python benchmarks/scaling.py run cube-20-iter:1 cube-50-iter:2 ... [--t-end T]
    .venv/bin/python benchmarks/scaling.py plot [--t-end T]

RUNS defaults to benchmarks/results/scaling_runs (``--runs DIR``); with another RUNS,
scaling.json and scaling.png are written into RUNS, not results/.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
RUNS = RESULTS / "scaling_runs"
ANSWER_KEYS = ("reaction_x_N", "P11_Pa", "u_nodal_norm_m")


def run_one(case: str, ranks: int, runs: Path, t_end: float) -> Path:
    """One worker run of ``case`` on ``ranks`` ranks to ``t_end`` into
    runs/CASE_npR_tT.json (kept if there)."""
    out = runs / f"{case}_np{ranks}_t{t_end:g}.json"
    if out.exists():
        return out
    runs.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "lambdamuscle.bench.worker", case, "--out", str(out),
           "--repeats", "1", "--t-end", repr(t_end)]
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpiexec"), "-n", str(ranks), *cmd]
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1",
               LAMBDAMUSCLE_BENCH_FIELD_DIR=str(runs / "fields"))
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env)
    print(f"{case} on {ranks} rank(s): rc {proc.returncode}, {time.perf_counter() - t0:.0f} s")
    return out


def _row(d: dict) -> dict:
    its = max(int(d.get("newton_iterations_all", 0)), 1)
    info = d.get("info", {})
    kry = info.get("krylov", {})
    rss = info.get("peak_rss_mib_per_rank") or [d.get("peak_rss_mib")]
    return {
        "case": d["case"], "ranks": d["ranks"], "status": d["status"],
        "t_end": float(info.get("t_end", 1.0)),
        "solver": info.get("solver", "direct"), "method": kry.get("method", "ReducedSolve (MUMPS)"),
        "unknowns": d.get("dofs"), "elements": d.get("elements"),
        "wall_s": d.get("wall_s"), "newton_iterations": its, "steps": d.get("steps"),
        "failed_attempts": d.get("failed_attempts"),
        "iteration_wall_s": d["wall_s"] / its,
        # the Newton loop's process CPU per Newton iteration, summed over the ranks (the
        # bench's timers): the figure least sensitive to the other jobs on the machine
        "iteration_cpu_s_all_ranks": d.get("iteration_cpu_s_all_ranks"),
        # the whole worker's CPU (construction, build, the reference solve included)
        "iteration_cpu_s_per_rank": d.get("cpu_s", math.nan) / d["ranks"] / its,
        # wall per Newton iteration times the share of a core the worker got on average
        # (its CPU over its wall time): the Newton part's CPU per iteration, less sensitive
        # to the other jobs than the wall time
        "iteration_cpu_share_s": d["wall_s"] / its * d.get("cpu_s_per_wall_s_per_rank",
                                                            math.nan),
        "load_average_start_end": [d.get("load_average_start"), d.get("load_average_end")],
        "split_per_iteration_s": d.get("per_iteration_s"),
        "krylov_per_newton_iteration": kry.get("krylov_per_newton_iteration"),
        "krylov_per_solve_max": kry.get("krylov_per_solve_max"),
        "krylov_iterations": kry.get("krylov_iterations"),
        "krylov_accepted_at_max_it": kry.get("accepted_at_max_it"),
        "krylov_retries": kry.get("retries"),
        "peak_rss_mib_per_rank": rss,
        "answers": d.get("answers"),
        "P11_relative_error_to_closed_form": _closed_form_error(d),
        "load_average": [d.get("load_average_start"), d.get("load_average_end")],
    }


def _field_difference(runs: Path, r: dict, ref: dict) -> float | None:
    """|u - u_direct| / |u_direct| over the nodes, from the displacement fields the runs
    saved (LAMBDAMUSCLE_BENCH_FIELD_DIR = RUNS/fields), None when one is missing."""
    import numpy as np

    def load(row):
        f = runs / "fields" / f"{row['case']}_np{row['ranks']}_t{row['t_end']:g}_u.npz"
        return np.load(f) if f.exists() else None

    a, b = load(r), load(ref)
    if a is None or b is None or a["X"].shape != b["X"].shape:
        return None
    return float(np.linalg.norm(a["u"] - b["u"]) / np.linalg.norm(b["u"]))


def _closed_form_error(d: dict) -> float | None:
    """|P11 - P11_closed| / P11_closed at the run's final stretch 1 + 0.5 t_end (the cube is
    in homogeneous uniaxial tension: both paths must give the closed form)."""
    from lambdamuscle import analytic
    from lambdamuscle.bench.cube import PARAMS, STRETCH

    t_end = float(d.get("info", {}).get("t_end", 1.0))
    p11 = d.get("answers", {}).get("P11_Pa")
    if p11 is None:
        return None
    exact = float(analytic.uniaxial("blemker", PARAMS, 1.0 + (STRETCH - 1.0) * t_end).P11)
    return abs(p11 - exact) / abs(exact)


def collect(runs: Path, t_end: float) -> dict:
    rows = []
    for f in sorted(runs.glob("*.json")):
        d = json.loads(f.read_text())
        if d.get("status") != "ok" or d.get("warmup"):
            print(f"skip {f.name}: {d.get('status')} {d.get('message', '')}")
            continue
        rows.append(_row(d))
    direct = {(r["unknowns"], r["t_end"]): r for r in rows if r["solver"] == "direct"}
    for r in rows:
        ref = direct.get((r["unknowns"], r["t_end"]))
        if r["solver"] != "direct" and ref is not None:
            r["relative_difference_to_direct"] = {
                k: abs(r["answers"][k] - ref["answers"][k]) / abs(ref["answers"][k])
                for k in ANSWER_KEYS if k in r["answers"] and k in ref["answers"]}
            field = _field_difference(runs, r, ref)
            if field is not None:
                r["relative_difference_to_direct"]["u_field"] = field
    fits = {}
    for solver in ("iterative", "direct"):
        for ranks in (1, 2):
            pts = sorted((r["unknowns"], r["iteration_wall_s"], r["iteration_cpu_s_per_rank"],
                          r["iteration_cpu_share_s"], r["krylov_per_newton_iteration"] or 0.0)
                         for r in rows if r["solver"] == solver and r["ranks"] == ranks
                         and r["t_end"] <= t_end and r["status"] == "ok")
            if len(pts) >= 2 and pts[-1][0] > pts[0][0]:
                (n0, w0, c0, s0, k0), (n1, w1, c1, s1, k1) = pts[0], pts[-1]

                def slope(a, b, n0=n0, n1=n1):
                    ok = a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)
                    return math.log(b / a) / math.log(n1 / n0) if ok else None

                fits[f"{solver}_np{ranks}"] = {
                    "from_unknowns": n0, "to_unknowns": n1,
                    "wall_exponent": slope(w0, w1),
                    "cpu_share_exponent": slope(s0, s1),
                    "cpu_exponent_whole_worker": slope(c0, c1),
                    "krylov_per_newton_iteration_exponent": slope(k0, k1)}
    machine = {}
    mfile = RESULTS / "machine.json"
    if mfile.exists():
        machine = json.loads(mfile.read_text())
    return {"runs": rows, "t_end_of_the_fits": t_end,
            "exponents_time_per_newton_iteration": fits, "machine": machine,
            "note": "the machine (2 cores) was shared with other jobs: see load_average"}


def plot(data: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in data["runs"] if r["t_end"] <= data["t_end_of_the_fits"]]
    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.5))
    style = {("direct", 1): ("tab:blue", "o", "-"), ("direct", 2): ("tab:blue", "s", "--"),
             ("iterative", 1): ("tab:red", "o", "-"), ("iterative", 2): ("tab:red", "s", "--"),
             ("gamg", 1): ("tab:gray", "^", ":"), ("gamg", 2): ("tab:gray", "v", ":")}
    for (solver, ranks), (color, marker, ls) in style.items():
        pts = sorted((r["unknowns"], r["iteration_wall_s"], max(r["peak_rss_mib_per_rank"]),
                      r["iteration_cpu_share_s"])
                     for r in rows if r["solver"] == solver and r["ranks"] == ranks)
        if not pts:
            continue
        n, t, m, c = zip(*pts, strict=True)
        label = f"{solver}, {ranks} rank{'s' if ranks > 1 else ''}"
        ax_t.plot(n, t, color=color, marker=marker, ls=ls, label=label + ", wall")
        ax_t.plot(n, c, color=color, marker=marker, ls=ls, mfc="none", alpha=0.5, lw=0.8,
                  label=label + ", CPU share")
        ax_m.plot(n, m, color=color, marker=marker, ls=ls, label=label)
    it_ranks = min((r["ranks"] for r in rows if r["solver"] == "iterative"), default=1)
    it = sorted((r["unknowns"], r["iteration_cpu_share_s"]) for r in rows
                if r["solver"] == "iterative" and r["ranks"] == it_ranks)
    if it:
        n0, t0 = it[0]
        n_hi = max(r["unknowns"] for r in rows)
        ns = [n0, n_hi]
        for p, ls in ((1.0, ":"), (1.2, "-.")):
            ax_t.plot(ns, [t0 * (x / n0) ** p for x in ns], color="k", ls=ls, lw=0.8,
                      label=f"n^{p:g}")
    ax_t.set(xscale="log", yscale="log", xlabel="unknowns of K",
             ylabel="time per Newton iteration (s)",
             title="time per Newton iteration (cube, runs to t <= "
                   f"{data['t_end_of_the_fits']:g})")
    ax_m.set(xscale="log", yscale="log", xlabel="unknowns of K",
             ylabel="peak memory of the largest rank (MiB)", title="peak memory per rank")
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    for ax in (ax_t, ax_m):
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    lo, hi = ax_t.get_ylim()
    ax_t.set_ylim(lo, hi * (hi / lo) ** 0.6)  # room above the curves for the legend
    ax_t.legend(fontsize=6.5, loc="upper left", ncol=2,
                title="CPU share: wall x the worker's CPU / wall", title_fontsize=6.5)
    ax_m.legend(fontsize=8, loc="upper left")
    ax_t.yaxis.set_minor_formatter(NullFormatter())
    ax_m.yaxis.set_minor_formatter(FormatStrFormatter("%.0f"))
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def table(data: dict) -> str:
    """A Markdown table of the runs (for the READMEs)."""
    lines = ["| case | t_end | ranks | unknowns | Newton its | wall (s) | s / Newton it | "
             "CPU s / Newton it (all ranks) | Krylov / Newton it | peak MiB per rank | "
             "rel. diff. to direct (reaction, u) | P11 rel. error to closed form |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in sorted(data["runs"], key=lambda r: (r["t_end"], r["solver"], r["ranks"],
                                                 r["unknowns"])):
        kry = r["krylov_per_newton_iteration"]
        rel = r.get("relative_difference_to_direct", {})
        diff = None if not rel else (f"{rel.get('reaction_x_N', math.nan):.1e}, "
                                     f"{rel.get('u_field', math.nan):.1e}")
        rss = "/".join(f"{m:.0f}" for m in r["peak_rss_mib_per_rank"])
        cpu = r.get("iteration_cpu_s_all_ranks")
        cpu = "" if cpu is None else f"{cpu:.2f}"
        lines.append(f"| {r['case']} | {r['t_end']:g} | {r['ranks']} | {r['unknowns']} | "
                     f"{r['newton_iterations']} | {r['wall_s']:.0f} | "
                     f"{r['iteration_wall_s']:.2f} | {cpu} | "
                     f"{'' if kry is None else f'{kry:.0f}'} | "
                     f"{rss} | {'' if diff is None else diff} | "
                     f"{r['P11_relative_error_to_closed_form']:.1e} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/scaling.py")
    p.add_argument("action", choices=("run", "plot"))
    p.add_argument("specs", nargs="*", help="CASE:RANKS, e.g. cube-50-iter:2 (run)")
    p.add_argument("--runs", type=Path, default=RUNS)
    p.add_argument("--t-end", type=float, default=0.2)
    args = p.parse_args(argv)
    if args.action == "run":
        for spec in args.specs:
            case, _, ranks = spec.partition(":")
            run_one(case, int(ranks or 1), args.runs, args.t_end)
    data = collect(args.runs, args.t_end)
    # results/ holds the figures of results/scaling_runs; another RUNS keeps its own
    out = RESULTS if args.runs.resolve() == RUNS.resolve() else args.runs
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(json.dumps(data, indent=1))
    plot(data, out / "scaling.png")
    print(table(data))
    print(json.dumps(data["exponents_time_per_newton_iteration"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
