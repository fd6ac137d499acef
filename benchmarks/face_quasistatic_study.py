"""Issue 19 study: the quasi-static Badin face (examples/face_quasistatic.toml) along its load
path, with the smallest eigenvalues of the condensed tangent S at every converged step and
where their eigenvectors live. States are saved (numpy) so later studies start from them.

Measured 2026-12-16 on the shared 2-core machine (issue 19):
- plain Newton (quadrature degree 2): lambda_min(S) = 0.1035, 0.1016, 0.0991, 0.0974, 0.0952,
  0.0489 N/m at a = 0.1, 0.2, 0.3, 0.35, 0.3547, 0.35508; S symmetric to 2e-16. At 0.35508 the
  lowest mode has 73 % of its norm within 5 mm of (56.9, -25.4, 97.1) mm (a mouth corner),
  62 % on the nodes of 8 cells (hexahedra 862 733 847 732 867 850 865, wedge 3029). The step
  beyond stalls at |R| ~ 1e-7 N: a limit point of the discrete path.
- --set analysis.quadrature_degree=4 (all cells): no stall there (a = 0.4, 0.5 in 5 Newton
  iterations, lambda_min 0.0971, 0.0949); --wedge-degree 4 (the wedges only): the stall moves
  to a = 0.35566. The fold is a mesh-scale instability of the corner cells, its load level
  set by the quadrature of the hexahedra there more than by the wedges'.
- --continuation from a = 0.355078: a = 1 in 25 steps, 251 iterations, continuation steps at
  a = 0.3676, 0.3895, 0.6021, 0.7194 (43, 30, 48, 54 iterations), lambda_min >= 0.0920 at
  every reported a.
- compare (dynamic run examples/face_quasistatic_dynamic.toml, t = 3 s, and the equilibrium
  at a = 1 reached from it): quasi-static a = 1 against that rest state: lip points 0.17 % and
  0.054 %, rms nodal difference 0.033 %, largest 1.01 % of the 11.8 mm largest displacement
  (a node at the other mouth corner, (57.4, 22.3, 98.7) mm); the dynamic state at t = 3 s is
  still 37 % (largest nodal) from its rest state.

    PYTHONPATH=src .venv/bin/python benchmarks/face_quasistatic_study.py path \
        --out out/face_qs_study [--set KEY=VALUE ...] [--continuation] [--start NPZ KEY]
    PYTHONPATH=src .venv/bin/python benchmarks/face_quasistatic_study.py compare \
        --qs out/face_qs_study/states.npz t1.000000000 \
        --dynamic out/face_dynamic/checkpoints/ckpt_000300.npz
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "face_quasistatic.toml"


def build(overrides, wedge_degree: int | None = None):
    """The model (with overrides) and its built problem. ``wedge_degree``: the tissue wedges
    (degenerate hexahedra) become a region of their own, integrated with that quadrature
    degree, the other cells with the model's."""
    from lambdamuscle.modelfile import load_model, prepare

    model = load_model(MODEL, overrides=list(overrides))
    if wedge_degree is None:
        return model, prepare(model)
    import dataclasses

    from lambdamuscle.modelfile.build import build_simulation
    from lambdamuscle.modelfile.meshbuild import build_mesh

    md = build_mesh(model)
    wedge = np.array([len(set(c)) < 8 for c in md.cells])
    tissue = md.cell_sets["tissue"]
    md.cell_sets["wedge_tissue"] = np.intersect1d(tissue, np.flatnonzero(wedge))
    md.cell_sets["tissue"] = np.setdiff1d(tissue, md.cell_sets["wedge_tissue"])
    t = next(m for m in model.materials if m.cell_set == "tissue")
    model.materials.append(dataclasses.replace(t, cell_set="wedge_tissue"))
    sim = build_simulation(model, md)
    pr = sim.problem
    tag = len(model.materials) - 1
    base = pr._dx

    def dx(subdomain_id=None, **kw):
        if subdomain_id == tag:
            kw["metadata"] = {"quadrature_degree": wedge_degree}
        return base(subdomain_id, **kw)

    pr._dx = dx
    pr.build()
    print(f"wedge region: {len(md.cell_sets['wedge_tissue'])} tissue wedges at quadrature "
          f"degree {wedge_degree}, the rest at {pr.quadrature_degree}", flush=True)
    return model, sim


def u_dof_nodes(pr):
    """For each dof of w: the node coordinates and the component (u dofs only, else -1)."""
    V0, m0 = pr.W.sub(0).collapse()
    m0 = np.asarray(m0).ravel()
    X = V0.tabulate_dof_coordinates()
    comp = -np.ones(len(pr.w.x.array), dtype=int)
    node = -np.ones(len(pr.w.x.array), dtype=int)
    bs = V0.dofmap.index_map_bs
    comp[m0] = np.tile(np.arange(bs), len(m0) // bs)
    node[m0] = np.repeat(np.arange(len(m0) // bs), bs)
    return X, node, comp


def cmd_path(args):
    from lambdamuscle.modelfile.build import step_control
    from lambdamuscle.solvers.stability import smallest_eigenpairs
    from lambdamuscle.solvers.stepping import StepFailedError, run_steps

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model, sim = build(args.set, args.wedge_degree)
    pr = sim.problem
    pr.build()
    X, node, comp = u_dof_nodes(pr)
    t_start = 0.0
    if args.start:
        saved = np.load(args.start[0])
        pr.w.x.array[:] = saved[args.start[1]]
        t_start = float(args.start[1][1:])
        pr.set_time(t_start)
    control = step_control(model, t_start=t_start, dt=args.dt)
    problem = pr
    if args.continuation:
        from lambdamuscle.solvers.continuation import ContinuedProblem

        problem = ContinuedProblem(pr, model.spec.analysis.dt,
                                   log=lambda m: print(m, flush=True))
    rows, states = [], {}

    def on_step(rec):
        t0 = time.perf_counter()
        states[f"t{rec.time:.9f}"] = pr.w.x.array.copy()
        np.savez(out / "states.npz", **states)
        if args.k == 0:
            print(json.dumps({"t": rec.time, "dt": rec.dt, "iterations": rec.iterations}),
                  flush=True)
            return
        sp = smallest_eigenpairs(pr.solver, k=args.k)
        v = np.abs(sp.vectors[0])
        i = int(np.argmax(v))
        where = X[node[i]].tolist()
        # the share of the mode's norm within 5 mm of its peak
        d = np.linalg.norm(X[node[node >= 0]] - X[node[i]], axis=1)
        vv = v[node >= 0]
        share = float(np.sum(vv[d < 5e-3] ** 2) / np.sum(vv ** 2))
        row = {"t": rec.time, "dt": rec.dt, "iterations": rec.iterations,
               "eigenvalues": sp.eigenvalues.tolist(), "asymmetry": sp.asymmetry,
               "mode_peak_xyz_m": where, "mode_share_within_5mm": share,
               "eig_s": time.perf_counter() - t0}
        rows.append(row)
        np.save(out / "mode0.npy", sp.vectors[0])
        print(json.dumps(row), flush=True)

    t0 = time.perf_counter()
    try:
        run_steps(problem, control, on_step=on_step)
        status = "finished"
    except StepFailedError as exc:
        status = f"failed: {exc}"
    np.savez(out / "states.npz", **states)
    (out / "path.json").write_text(json.dumps({"status": status, "steps": rows,
                                               "wall_s": time.perf_counter() - t0}, indent=1))
    print(status[:400])


def cmd_compare(args):
    """The quasi-static a = 1 state against the dynamic run: the dynamic state at its last
    checkpoint, and the rest state it creeps to (the equilibrium at a = 1 that Newton, with
    the continuation fallback, reaches from that state)."""
    from lambdamuscle.solvers.continuation import pseudo_transient_solve
    from lambdamuscle.solvers.stability import smallest_eigenpairs

    model, sim = build(args.set)
    pr = sim.problem
    pr.build()
    X, node, comp = u_dof_nodes(pr)
    u_dofs = np.flatnonzero(comp >= 0)
    dyn = np.load(args.dynamic)["a0"]
    rest_file = Path(args.dynamic).with_suffix(".rest.npy")
    pr.set_time(1.0)
    if rest_file.exists():
        rest = np.load(rest_file)
        pr.w.x.array[:] = rest
        res = None
    else:
        pr.w.x.array[:] = dyn
        res = pr.solve()
        if not res.converged:
            pr.w.x.array[:] = dyn
            res = pseudo_transient_solve(pr.solver)
        rest = pr.w.x.array.copy()
        np.save(rest_file, rest)
    lam = smallest_eigenpairs(pr.solver, k=2).eigenvalues.tolist()
    qs = np.load(args.qs[0])[args.qs[1]] if args.qs else rest

    def nodal(w):
        u = np.zeros((len(X), 3))
        u[node[u_dofs], comp[u_dofs]] = w[u_dofs]
        return u

    u_qs, u_dyn, u_rest = nodal(qs), nodal(dyn), nodal(rest)
    scale = np.linalg.norm(u_rest, axis=1).max()
    from scipy.spatial import cKDTree

    tree = cKDTree(X)  # mesh point -> node of the displacement space
    ids = {n: int(tree.query(sim.mesh.points[sim.mesh.node_sets[n][0]])[1])
           for n in ("upper_lip_point", "lower_lip_point")}

    def diff(a, b):
        d = np.linalg.norm(a - b, axis=1)
        out = {"max_nodal_diff_rel": float(d.max() / scale),
               "max_nodal_diff_at_mm": (X[int(np.argmax(d))] * 1e3).round(1).tolist(),
               "rms_nodal_diff_rel": float(np.sqrt(np.mean(d ** 2)) / scale)}
        for n, i in ids.items():
            out[n + "_rel"] = float(np.linalg.norm(a[i] - b[i]) / np.linalg.norm(b[i]))
        return out

    report = {"rest_newton": None if res is None else {
                  "converged": res.converged, "iterations": res.iterations,
                  "residuals": res.residual_norms[-3:], "reason": res.reason},
              "rest_lambda_min": lam, "max_nodal_displacement_rest_m": float(scale),
              "quasi_static_vs_rest": diff(u_qs, u_rest),
              "dynamic_last_vs_rest": diff(u_dyn, u_rest),
              "lip_points_m": {n: {"quasi_static": u_qs[i].tolist(), "rest": u_rest[i].tolist(),
                                   "dynamic_last": u_dyn[i].tolist()} for n, i in ids.items()}}
    print(json.dumps(report, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("path")
    p.add_argument("--out", default="out/face_qs_study")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--k", type=int, default=4, help="eigenvalues a step (0: none)")
    p.add_argument("--start", nargs=2, metavar=("STATES.npz", "KEY"),
                   help="start from a saved state (KEY: t<time>)")
    p.add_argument("--dt", type=float, default=None)
    p.add_argument("--wedge-degree", type=int, default=None,
                   help="quadrature degree of the tissue wedges only")
    p.add_argument("--continuation", action="store_true",
                   help="fall back to pseudo-transient continuation")
    p.set_defaults(func=cmd_path)
    c = sub.add_parser("compare")
    c.add_argument("--qs", nargs=2, metavar=("STATES.npz", "KEY"))
    c.add_argument("--dynamic", required=True, help="a checkpoint .npz of the dynamic run")
    c.add_argument("--set", action="append", default=[])
    c.add_argument("--json", default=None)
    c.set_defaults(func=cmd_compare)
    args = ap.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    sys.exit(main())
