"""Free vibration of a neo-Hookean bar: energy drift and period error of each time scheme.

Run: .venv/bin/python benchmarks/free_vibration.py [--formulation displacement|mixed]
     [--steps 10 20 40 80] [--periods 3] [--n 4 1 1]

The bar (40 x 10 x 10 mm, one octant: symmetry planes x = 0, y = 0, z = 0; mu = 10 kPa,
kappa = 1 MPa, rho = 1000 kg/m^3) vibrates in its first (axial) mode of K phi = w^2 M phi
(K the tangent of the formulation at the reference state, p and J condensed for the mixed
one), started with the mode shape as initial velocity. Two runs per scheme and time step
dt = T1 / steps (T1 = 2 pi / w):

* period error: small amplitude (linear regime), relative error W^-1 w - 1 of the measured
  frequency W (fit of the modal coordinate), and the amplitude decay per period;
* energy drift: large amplitude (peak velocity 0.3 m/s, ~3 % stretch), max |E - E0| / E0
  over the run, E = kinetic + strain energy (the numerical dissipation for the dissipative
  schemes).

``ratio`` columns are the error at the previous (twice larger) dt over the error at this dt:
~4 for a second-order scheme, ~2 for a first-order one (the ratio of the decay column is
that of the logarithmic decrement: ~2 for backward Euler, ~8 for generalized-alpha, whose
low-mode damping is O((w dt)^3)).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from lambdamuscle.fem.boundary import Dirichlet
from lambdamuscle.fem.dynamics import Dynamics, fit_oscillation, modal_analysis
from lambdamuscle.fem.fe_mesh import create_fe_mesh
from lambdamuscle.fem.solid import MaterialRegion, SolidProblem
from lambdamuscle.materials import make_material
from lambdamuscle.mesh.generators import box_mesh
from lambdamuscle.solvers.newton import NewtonOptions
from lambdamuscle.solvers.stepping import StepControl, run_steps

L, B, RHO, MU, KAPPA = 0.04, 0.01, 1000.0, 1e4, 1e6
SCHEMES = [("newmark", {}), ("generalized-alpha", {"rho_inf": 0.8}),
           ("generalized-alpha", {"rho_inf": 0.5}), ("backward-euler", {})]


def bar(formulation: str, n, dynamics=None) -> SolidProblem:
    fm = create_fe_mesh(box_mesh(L, B, B, *n))
    mat = make_material("neo-hookean", mu=MU, kappa=KAPPA)
    bcs = [Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("zmin", 2)]
    return SolidProblem(fm, [MaterialRegion("all", mat)], formulation=formulation,
                        dirichlet=bcs, dynamics=dynamics,
                        newton=NewtonOptions(rtol=1e-10, atol=1e-12))


def run(formulation, n, scheme, opts, v0, dt, t_end, record):
    pr = bar(formulation, n, Dynamics(RHO, scheme, v0=v0, **opts))
    dyn = pr.dynamics
    pr.build()
    out = [record(dyn)]
    s = run_steps(pr, StepControl(t_end=t_end, dt=dt, grow=1.0),
                  on_step=lambda r: out.append(record(dyn)))
    return out, s


def ratio(prev: float | None, cur: float, floor: float = 1e-5) -> str:
    """prev / cur, or '-' where either is at the noise level."""
    if prev is None or min(prev, cur) <= floor:
        return "     -"
    return f"{prev / cur:6.2f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--formulation", default="displacement", choices=["displacement", "mixed"])
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 20, 40, 80],
                    help="time steps per period of the first mode")
    ap.add_argument("--periods", type=float, default=3.0)
    ap.add_argument("--n", type=int, nargs=3, default=[4, 1, 1], help="hexahedra per side")
    args = ap.parse_args()

    modes = modal_analysis(bar(args.formulation, args.n, Dynamics(RHO)).dynamics, 1,
                           stiffness="tangent")
    w = modes.omega[0]
    T1 = 2 * math.pi / w
    phi = modes.vectors[:, 0] / np.abs(modes.vectors[:, 0]).max()
    E_bar = 9 * KAPPA * MU / (3 * KAPPA + MU)
    print(f"{args.formulation} formulation, {args.n} hexahedra: first mode w = {w:.3f} rad/s, "
          f"T1 = {T1 * 1e3:.4f} ms (slender-bar closed form 4 L / sqrt(E/rho) = "
          f"{4 * L / math.sqrt(E_bar / RHO) * 1e3:.4f} ms); {args.periods:g} periods\n")
    print("scheme                 steps/T  w*dt    period_err  ratio  decay/period  ratio"
          "  energy_drift  ratio  newton/step  wall_s")
    for scheme, opts in SCHEMES:
        name = scheme + (f"({opts['rho_inf']})" if opts else "")
        prev_p = prev_e = prev_d = None
        for steps in args.steps:
            dt = T1 / steps
            t0 = time.perf_counter()
            q, _ = run(args.formulation, args.n, scheme, opts, 1e-4 * phi, dt,
                       args.periods * T1, lambda d: modes.coordinates(d.u_n.x.array)[0])
            W, decay = fit_oscillation(q, dt, skip=min(10, steps // 2))
            perr = w / W - 1.0
            E, s = run(args.formulation, args.n, scheme, opts, 0.3 * phi, dt,
                       args.periods * T1, lambda d: d.total_energy())
            E = np.asarray(E)
            drift = float(np.abs(E - E[0]).max() / E[0])
            its = s.newton_iterations / max(len(s.steps), 1)
            dec = 1 - math.exp(-decay * T1)
            print(f"{name:22s} {steps:7d}  {w * dt:6.3f}  {perr:+11.3e} {ratio(prev_p, abs(perr))}"
                  f"  {dec:12.3e} {ratio(prev_d, decay * T1)}  {drift:12.3e} "
                  f"{ratio(prev_e, drift)}  {its:11.2f}  {time.perf_counter() - t0:6.2f}",
                  flush=True)
            prev_p, prev_e, prev_d = abs(perr), drift, decay * T1
        print()


if __name__ == "__main__":
    main()
