"""Orbicularis oris ring study on the Badin face: which ring and which boundary conditions
make the lips protrude (move towards -x) under a quasi-static full activation?

Each case: the face of ``lambdamuscle.models.badin_face`` (Mooney-Rivlin c10 = 2500 Pa,
c20 = 1175 Pa, kappa = 1e6 Pa, mixed u/p/J), a Hill law (sigma_max = 0.1 MPa, no f_V) on
the ring's cells with a prescribed activation a = t ramped 0 -> 1 in pseudo-time
(a quasi-static muscle: no inertia, no activation dynamics), fibres along the closed
loop through each ring's element centroids (wedges skipped, as in ArtiSynth). Reported: the
final displacement (mm) of

- ``inner``: the most anterior midsagittal node of ``lip_free_nodes`` above / below the slit
  (the face command's lip points before they moved to the front; these lie on the mucosal
  (posterior) surface of the lips, at the mouth slit);
- ``front``: the most anterior midsagittal node of each lip's skin/vermilion (labrale
  superius / inferius): min x of all midsagittal nodes within 15 mm above / below the slit,
  the face command's lip points (``FaceModelData.upper_lip_node`` / ``lower_lip_node``).

Also: ``slit``, the smallest vertical gap (mm) across the mouth slit at the midline after the
run (negative: the lips overlap; the model has no lip-lip contact), ``post+x``, the largest
backward motion of the posterior lip surface, and ``drift``, the largest change of the lip
points over the last 0.1 s (how close to rest the end state is).

Boundary-condition variants (``--bcs``): ``default`` (edge, nose, zygomatic, jaw fixed, lips
free), ``nojaw`` (jaw nodes free), ``teeth_x`` (the posterior lip surface, i.e. the nodes of
``lip_free_nodes`` on boundary faces whose outward normal has n_x > 0.5, held in x only, as
the teeth and gums would), ``teeth_band_x`` (same, only 12 mm either side of the slit and
|y| < 20 mm: the incisor/canine crowns), ``glued`` (that posterior surface held in x, y, z).
Before the runs it prints the geometry of each ring: closure, tilt, where it passes the lip
points, the fibre / loop-tangent agreement and the per-vertex pull T (t_i - t_{i-1}) of a
uniformly tensed loop, summed over its central 20 mm (|y| < 10 mm) at each lip: its x-sign
says whether the ring's straightening pulls that lip backwards.

Run (serial, about 30-60 s per case):
    .venv/bin/python benchmarks/ring_study.py --mesh-dir ../shared/data/badin-face \
        --out /tmp/ring_study [--rings 7M 6M+7M+8M] [--bcs default teeth_x] [--steps 8]
Without --rings/--bcs it runs the built-in case list (``CASES``). Writes OUT/ring_study.csv
and OUT/geometry.csv and prints a table.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from lambdamuscle.fem.boundary import fixed
from lambdamuscle.fem.dynamics import Dynamics
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials.isotropic import MooneyRivlin
from lambdamuscle.mesh.fibres import loop_through_centroids, ring_fibres
from lambdamuscle.mesh.quality import valid_wedge_mask
from lambdamuscle.mesh.sets import boundary_face_normals
from lambdamuscle.models.badin_face import FIXED_SETS, load_badin_face
from lambdamuscle.muscle.fe_muscle import Muscle
from lambdamuscle.muscle.params import HillParams
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

BOTH_LIPS = ("6D", "6M", "6S", "7D", "7M", "7S", "8D", "8M", "8S", "87M")
UNIONS = ("6M+7M+8M", "6S+6M+6D+7S+7M+7D+8S+8M+8D")
CASES = ([(r, "default") for r in BOTH_LIPS + UNIONS]
         + [("7M", b) for b in ("nojaw", "teeth_x", "teeth_band_x", "glued")]
         + [("7M", "default+smooth")]
         + [(u, "teeth_x") for u in UNIONS])
BCS = ("default", "nojaw", "teeth_x", "teeth_band_x", "glued", "default+smooth")
MID = 0.5e-3  # |y| below this: midsagittal node


# ------------------------------------------------------------------ geometry
def inner_lip_points(md, z_slit):
    """The most anterior midsagittal free lip node above / below the slit height."""
    p = md.points
    lips = md.node_sets["lips"]
    mid = lips[np.abs(p[lips, 1]) < MID]
    up, lo = mid[p[mid, 2] > z_slit], mid[p[mid, 2] < z_slit]
    return int(up[np.argmin(p[up, 0])]), int(lo[np.argmin(p[lo, 0])])


def posterior_lip_nodes(md, z_slit, band=None):
    """Nodes of the free lip set on exterior faces facing backwards (n_x > 0.5)."""
    fn, n = boundary_face_normals(md)
    lips = md.node_sets["lips"]
    keep = (n[:, 0] > 0.5) & np.all(np.isin(fn, lips), axis=1)
    nodes = np.unique(fn[keep])
    if band is not None:
        p = md.points[nodes]
        nodes = nodes[(np.abs(p[:, 2] - z_slit) < band) & (np.abs(p[:, 1]) < 0.020)]
    return nodes


def slit_gap(md, z_slit, u=None):
    """Smallest vertical gap (m) across the mouth slit at the midline: between the nodes of
    the upper lip's downward faces and the lower lip's upward faces (|n_z| > 0.6, within
    4 mm of the slit), paired where their x differ by < 2 mm. Negative: the lips overlap
    (there is no lip-lip contact in the model)."""
    fn, n = boundary_face_normals(md)
    x = md.points if u is None else md.points + u
    near = np.abs(md.points[fn].mean(axis=1)[:, 2] - z_slit) < 0.004
    n_z = 0.6
    mid = np.abs(md.points[fn].mean(axis=1)[:, 1]) < 0.002
    top = np.unique(fn[near & mid & (n[:, 2] < -n_z)])
    bot = np.unique(fn[near & mid & (n[:, 2] > n_z)])
    top, bot = top[np.abs(md.points[top, 1]) < MID], bot[np.abs(md.points[bot, 1]) < MID]
    dx = np.abs(x[top, 0][:, None] - x[bot, 0][None, :])
    gap = x[top, 2][:, None] - x[bot, 2][None, :]
    return float(np.where(dx < 2e-3, gap, np.inf).min()) if len(top) and len(bot) else np.nan


def ring_cells(md, ring):
    return np.unique(np.concatenate([md.cell_sets["oop_" + r] for r in ring.split("+")]))


def _r(v, n):
    return tuple(round(float(x), n) for x in v)


def ring_geometry(md, ring, pts):
    """Per ring: closure, tilt, midline passage and loop-tension pull at the midline."""
    rows = []
    for r in ring.split("+"):
        name = "oop_" + r
        cells = md.cell_sets[name]
        wedge = valid_wedge_mask(md.cells[cells])[0]
        loop = loop_through_centroids(md, name)
        seg = np.roll(loop, -1, axis=0) - loop
        length = np.linalg.norm(seg, axis=1)
        t = seg / length[:, None]
        pull = t - np.roll(t, 1, axis=0)  # force on vertex i of a loop of unit tension
        centre = loop.mean(axis=0)
        _, _, vt = np.linalg.svd(loop - centre)
        normal = vt[2] * np.sign(vt[2][0] or 1.0)
        fib = ring_fibres(md, name)
        cen = md.cell_centroids()[cells]
        k = cKDTree(loop).query(cen)[1]
        # the fibre against the loop tangent at the nearest vertex (mean of the two segments)
        tv = t[k] + t[k - 1]
        tv /= np.linalg.norm(tv, axis=1)[:, None]
        align = np.abs(np.einsum("ij,ij->i", fib, tv))
        midv = np.flatnonzero(np.abs(loop[:, 1]) < 10e-3)  # the central 20 mm of each lip
        upv, lov = midv[loop[midv, 2] > centre[2]], midv[loop[midv, 2] < centre[2]]
        row = {"ring": r, "cells": len(cells), "wedges": int(wedge.sum()),
               "loop_vertices": len(loop), "max_gap_mm": 1e3 * length.max(),
               "mean_gap_mm": 1e3 * length.mean(),
               "closing_gap_mm": 1e3 * length[-1],
               "normal": np.round(normal, 3).tolist(),
               "tilt_from_frontal_deg": float(np.degrees(np.arccos(abs(normal[0])))),
               "fibre_loop_alignment_min": float(align.min()),
               "fibre_loop_alignment_mean": float(align.mean())}
        for lip, v, key in (("upper", upv, "upper_front"), ("lower", lov, "lower_front")):
            if len(v) == 0:
                continue
            c = loop[v].mean(axis=0)
            f = pull[v].sum(axis=0)
            # axial (x-y) curvature: depth of the midline ahead of the ring's lateral ends
            half = loop[(loop[:, 2] > centre[2]) if lip == "upper" else (loop[:, 2] < centre[2])]
            row[f"{lip}_mid_xz_mm"] = _r(1e3 * c[[0, 2]], 1)
            row[f"{lip}_mid_minus_point_mm"] = _r(1e3 * (c - pts[key])[[0, 2]], 1)
            row[f"{lip}_forward_bulge_mm"] = round(float(1e3 * (half[:, 0].max() - c[0])), 1)
            row[f"{lip}_pull_dir"] = _r(f / np.linalg.norm(f), 2)
        rows.append(row)
    return rows


# ------------------------------------------------------------------ one case
def build_mesh(base, ring, bc, z_slit):
    md = base.copy()
    md.cell_sets = dict(base.cell_sets)
    md.node_sets = dict(base.node_sets)
    cells = ring_cells(md, ring)
    md.cell_sets["muscle"] = cells
    md.cell_sets["tissue"] = np.setdiff1d(np.arange(md.num_cells), cells)
    fib = np.tile([0.0, 1.0, 0.0], (md.num_cells, 1))
    done = np.zeros(md.num_cells, dtype=bool)
    for r in ring.split("+"):
        c = md.cell_sets["oop_" + r]
        f = ring_fibres(md, "oop_" + r, smooth=bc.endswith("+smooth"))
        new = ~done[c]  # a cell in two rings keeps the first ring's direction
        fib[c[new]] = f[new]
        done[c] = True
    md.cell_fibres = fib
    sets = [s for s in FIXED_SETS if not (bc == "nojaw" and s == "jaw")]
    bcs = [d for s in sets for d in fixed(s)]
    if bc in ("teeth_x", "teeth_band_x", "glued"):
        nodes = posterior_lip_nodes(md, z_slit, band=0.012 if bc == "teeth_band_x" else None)
        md.node_sets["teeth"] = nodes
        bcs += fixed("teeth", (0,) if bc.endswith("_x") else (0, 1, 2))
    return md, bcs


def run_case(base, ring, bc, probe_nodes, z_slit, a):
    """One case; ``a``: the parsed CLI options (mode, steps, t_end, dt, ramp, sigma_max)."""
    md, bcs = build_mesh(base, ring, bc, z_slit)
    fm = create_fe_mesh(md)
    tissue = MooneyRivlin(c10=2500.0, c20=1175.0, kappa=1.0e6)
    if a.mode == "static":
        t_end, dt, ramp = 1.0, 1.0 / a.steps, [(0.0, 0.0), (1.0, a.a_final), (2.0, a.a_final)]
    else:
        t_end, dt = a.t_end, a.dt
        ramp = [(0.0, 0.0), (a.ramp, 1.0), (t_end + 1.0, 1.0)]
    law = HillParams(sigma_max=a.sigma_max, activation=ramp, force_velocity=False,
                     name="orbicularis oris")
    dynamics = (Dynamics(1040.0, scheme="backward-euler", rayleigh_alpha=19.0,
                         rayleigh_beta=0.055, initial_acceleration="zero")
                if a.mode == "dynamic" else None)
    pr = SolidProblem(fm, [MaterialRegion("tissue", tissue), MaterialRegion("muscle", tissue)],
                      dirichlet=bcs, newton=NewtonOptions(rtol=1e-8), dynamics=dynamics)
    # the activation is prescribed: the muscle is quasi-static (no f_V) in both modes
    pr.add_muscle(Muscle("oop", "muscle", law), dynamic=False)
    V, mapping = pr.displacement_space()
    d, idx = cKDTree(V.tabulate_dof_coordinates()).query(md.points)
    if d.max() > 1e-9:
        raise RuntimeError("mesh nodes and displacement dofs do not match")
    probe = np.array(list(probe_nodes.values()))
    history = []

    def on_step(rec):
        u = pr.w.x.array[mapping].reshape(-1, 3)[idx]
        history.append((rec.time, u[probe].copy()))

    t0 = time.perf_counter()
    summary = run_steps(pr, StepControl(t_end=t_end, dt=dt, dt_max=dt, dt_min=dt / 256),
                        on_step=on_step)
    wall = time.perf_counter() - t0
    un = pr.w.x.array[mapping].reshape(-1, 3)[idx]
    post = posterior_lip_nodes(md, z_slit)
    row = {"ring": ring, "bc": bc, "mode": a.mode, "muscle_cells": len(md.cell_sets["muscle"]),
           "steps": len(summary.steps), "newton": summary.newton_iterations,
           "cuts": summary.failed_attempts, "wall_s": round(wall, 1)}
    for key, n in probe_nodes.items():
        for i, c in enumerate("xyz"):
            row[f"{key}_d{c}_mm"] = 1e3 * un[n, i]
    # how far from rest the end state is: the probes' largest change over the last 0.1 s
    t_last = history[-1][0]
    old = next((u for t, u in reversed(history) if t <= t_last - 0.1 + 1e-9), history[0][1])
    row["probe_change_last_0.1s_mm"] = 1e3 * float(np.abs(history[-1][1] - old).max())
    # the posterior (mucosal) lip surface: how far it moves backwards into the teeth
    row["posterior_max_dx_mm"] = 1e3 * un[post, 0].max()
    row["posterior_mean_dx_mm"] = 1e3 * un[post, 0].mean()
    row["slit_gap_mm"] = 1e3 * slit_gap(md, z_slit, un)
    return row


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mesh-dir", default="../shared/data/badin-face")
    ap.add_argument("--out", default="/tmp/ring_study")
    ap.add_argument("--rings", nargs="*", help="rings, '+' for a union (e.g. 6M+7M+8M)")
    ap.add_argument("--bcs", nargs="*", choices=BCS, help="boundary-condition variants")
    ap.add_argument("--mode", choices=("dynamic", "static"), default="dynamic",
                    help="dynamic: backward Euler with the face's inertia and Rayleigh damping "
                    "to near rest (default; the quasi-static ramp loses convergence near "
                    "a = 0.56 for 7M); static: quasi-static ramp a = 0 -> --a-final")
    ap.add_argument("--steps", type=int, default=8, help="static: load steps")
    ap.add_argument("--a-final", type=float, default=0.5, help="static: final activation")
    ap.add_argument("--t-end", type=float, default=0.6, help="dynamic: end time (s)")
    ap.add_argument("--dt", type=float, default=0.04, help="dynamic: time step (s)")
    ap.add_argument("--ramp", type=float, default=0.2, help="dynamic: activation ramp (s)")
    ap.add_argument("--sigma-max", type=float, default=1.0e5, help="Pa")
    ap.add_argument("--geometry-only", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    face = load_badin_face(a.mesh_dir, "7M")
    base = face.mesh
    z_slit = face.z_slit
    up_in, lo_in = inner_lip_points(base, z_slit)
    probes = {"upper_inner": up_in, "lower_inner": lo_in,
              "upper_front": face.upper_lip_node, "lower_front": face.lower_lip_node}
    p = base.points
    print("lip points (mm):")
    for k, n in probes.items():
        print(f"  {k:12s} node {n + 1:5d}  x = {1e3 * p[n, 0]:6.2f}  y = {1e3 * p[n, 1]:5.2f}"
              f"  z = {1e3 * p[n, 2]:6.2f}")
    post = posterior_lip_nodes(base, z_slit)
    band = posterior_lip_nodes(base, z_slit, 0.012)
    print(f"posterior lip surface: {len(post)} nodes (x {1e3 * p[post, 0].min():.1f}.."
          f"{1e3 * p[post, 0].max():.1f} mm); incisor band: {len(band)} nodes; slit z = "
          f"{1e3 * z_slit:.1f} mm; midline slit gap at rest {1e3 * slit_gap(base, z_slit):.2f} mm")
    rings = a.rings if a.rings else sorted({r for r, _ in CASES}, key=lambda s: (len(s), s))
    pts = {k: p[n] for k, n in probes.items()}
    geo = [g for r in dict.fromkeys(x for ring in rings for x in ring.split("+"))
           for g in ring_geometry(base, r, pts)]
    print("\nring geometry (mm; pull_dir: direction of the tension force on the midline "
          "vertices, +x = backwards):")
    for g in geo:
        print(f"  {g['ring']:4s} cells {g['cells']:2d} wedges {g['wedges']} gaps max "
              f"{g['max_gap_mm']:.1f} (closing {g['closing_gap_mm']:.1f}) tilt "
              f"{g['tilt_from_frontal_deg']:.0f} deg, fibre.tangent min "
              f"{g['fibre_loop_alignment_min']:.2f} | upper mid x,z {g.get('upper_mid_xz_mm')}"
              f" (rel. front pt {g.get('upper_mid_minus_point_mm')}) bulge "
              f"{g.get('upper_forward_bulge_mm')} pull {g.get('upper_pull_dir')} | lower mid "
              f"{g.get('lower_mid_xz_mm')} (rel. {g.get('lower_mid_minus_point_mm')}) bulge "
              f"{g.get('lower_forward_bulge_mm')} pull {g.get('lower_pull_dir')}")
    with open(out / "geometry.csv", "w", newline="") as f:
        keys = list(dict.fromkeys(k for g in geo for k in g))
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(geo)
    if a.geometry_only:
        return 0
    if a.rings or a.bcs:
        cases = [(r, b) for r in (a.rings or ["7M"]) for b in (a.bcs or ["default"])]
    else:
        cases = CASES
    rows = []
    path = out / "ring_study.csv"
    hdr = (f"{'ring':28s} {'bc':15s} {'up_in dx':>8s} {'lo_in dx':>8s} {'up_fr dx':>8s} "
           f"{'up_fr dz':>8s} {'lo_fr dx':>8s} {'lo_fr dz':>8s} {'post+x':>7s} {'it':>4s}"
           f" {'s':>5s} {'drift':>6s} {'slit':>6s}")
    print("\n" + hdr)
    for ring, bc in cases:
        try:
            r = run_case(base, ring, bc, probes, z_slit, a)
        except Exception as exc:  # a failed case is reported, the study goes on
            print(f"{ring:28s} {bc:15s} FAILED: {exc}"[:300])
            continue
        rows.append(r)
        print(f"{ring:28s} {bc:15s} {r['upper_inner_dx_mm']:8.3f} {r['lower_inner_dx_mm']:8.3f}"
              f" {r['upper_front_dx_mm']:8.3f} {r['upper_front_dz_mm']:8.3f}"
              f" {r['lower_front_dx_mm']:8.3f} {r['lower_front_dz_mm']:8.3f}"
              f" {r['posterior_max_dx_mm']:7.2f} {r['newton']:4d} {r['wall_s']:5.0f}"
              f" {r['probe_change_last_0.1s_mm']:6.3f} {r['slit_gap_mm']:6.2f}",
              flush=True)
        with open(path, "w", newline="") as f:  # rewritten after each case
            w = csv.DictWriter(f, list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    print(f"\nwrote {path} and {out / 'geometry.csv'} (displacements in mm; -x = protrusion)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
