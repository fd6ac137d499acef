"""The three time schemes on step commands and on the lips example, with and without damping:
which of them a new user's first dynamic model survives.

Run: PYTHONPATH=src .venv/bin/python benchmarks/time_schemes.py [--case NAME ...]
     [--scheme NAME ...] [--damping none rayleigh]

Cases (model files built here, run by ``run_model`` as ``lambdamuscle run`` runs them):

* ``defaults-dynamic``: ``lambdamuscle run --print-defaults`` (a 10 mm box, neo-Hookean
  mu = 5 kPa, a DFM muscle whose lambda* ramps 1 -> 0.9 over 1 s, dt = 0.1 s) made dynamic;
* ``fusiform-dfm-step``: a 3 cm fusiform muscle (radius 5 mm mid, 2 mm ends; neo-Hookean
  mu = 5 kPa, kappa = 1 MPa, rho = 1060 kg/m^3), one end fixed, the other free; DFM
  sigma_max = 100 kPa, k = c l0 (c = 112 /m, l0 = 3 cm), delay 10 ms; lambda* steps from 1.0
  to 0.85 at t = 0.05 s (within 1 ms); 0.3 s in 5 ms steps (cut-backs down to dt / 64,
  then the run counts as failed);
* ``fusiform-hill-step``: the same muscle with a Hill law (sigma_max = 100 kPa), excitation 0 -> 1
  at t = 0.05 s;
* ``lips-dfm``, ``lips-hill``: the bundled lips protrusion models, 0.3 s.

Damping ``none``: no Rayleigh damping; ``rayleigh``: C = 19 M + 0.055 K0 for the lips (their
own values), C = 10 M + 0.005 K0 for the fusiform muscle and the defaults' box. Each run
prints: scheme, damping, status, the time reached, accepted steps, cut-backs, Newton
iterations, wall time (s) and the reason of a failure.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import tomllib
from pathlib import Path

from lambdamuscle.modelfile import DEFAULTS_TOML, model_from_dict, run_model
from lambdamuscle.models import bundled_model_dict

SCHEMES = ("newmark", "generalized-alpha", "backward-euler")
STEP = [[0.0, 0.0], [0.05, 0.0], [0.051, 1.0], [10.0, 1.0]]


def fusiform(law: str, scheme: str, damping: bool) -> dict:
    if law == "dfm":
        muscle = {"law": "dfm", "parameters": {"sigma_max": 1e5, "c": 112.0, "l0": 0.03,
                                                "delay": 0.01},
                  "command": [[t, 1.0 - 0.15 * v] for t, v in STEP]}
    else:
        muscle = {"law": "hill", "parameters": {"sigma_max": 1e5}, "command": STEP,
                  "command_is": "excitation"}
    return {
        "title": f"fusiform {law} step",
        "mesh": {"generator": "fusiform",
                 "parameters": {"length": 0.03, "radius_mid": 0.005, "radius_end": 0.002}},
        "materials": [{"cell_set": "all", "law": "neo-hookean",
                       "parameters": {"mu": 5000.0, "kappa": 1e6}}],
        "muscles": [{"name": "muscle", "cell_set": "all", "fibres": "mesh", **muscle}],
        "boundary": [{"type": "fixed", "node_set": "xmin"}],
        "analysis": {"type": "dynamic", "scheme": scheme, "t_end": 0.3, "dt": 0.005,
                     "dt_min": 0.005 / 64,
                     "density": 1060.0,
                     "rayleigh_alpha": 10.0 if damping else 0.0,
                     "rayleigh_beta": 0.005 if damping else 0.0},
        "output": {"xdmf_every": 0, "progress": False},
    }


def lips(law: str, scheme: str, damping: bool) -> dict:
    raw = bundled_model_dict(f"lips_{law}")
    a = raw["analysis"]
    a.update(scheme=scheme, t_end=0.3)
    if not damping:
        a.update(rayleigh_alpha=0.0, rayleigh_beta=0.0)
    raw["output"] = {"xdmf_every": 0, "progress": False}
    return raw


def defaults(scheme: str, damping: bool) -> dict:
    raw = tomllib.loads(DEFAULTS_TOML)
    raw["analysis"].update(type="dynamic", scheme=scheme)
    if damping:
        raw["analysis"].update(rayleigh_alpha=10.0, rayleigh_beta=0.005)
    raw["output"] = {"xdmf_every": 0, "progress": False}
    return raw


CASES = {"defaults-dynamic": defaults,"fusiform-dfm-step": lambda s, d: fusiform("dfm", s, d),
         "fusiform-hill-step": lambda s, d: fusiform("hill", s, d),
         "lips-dfm": lambda s, d: lips("dfm", s, d),
         "lips-hill": lambda s, d: lips("hill", s, d)}


def run_one(case: str, scheme: str, damping: str) -> dict:
    raw = CASES[case](scheme, damping == "rayleigh")
    with tempfile.TemporaryDirectory() as tmp:
        model = model_from_dict(raw, Path(tmp) / f"{case}.toml")
        cuts = []
        t0 = time.perf_counter()
        res = run_model(model, out=Path(tmp) / "out", progress=False,
                        on_step=lambda sim, rec: cuts.append(rec.cuts))
        wall = time.perf_counter() - t0
    reason = res.report["reason"] if res.report else ""
    return {"case": case, "scheme": scheme, "damping": damping, "status": res.status,
            "time_reached": res.time, "t_end": raw["analysis"]["t_end"], "steps": res.steps,
            "cutbacks": sum(cuts), "newton": res.summary["newton_iterations_this_run"],
            "wall_s": wall, "reason": reason}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--scheme", nargs="+", default=list(SCHEMES), choices=SCHEMES)
    ap.add_argument("--damping", nargs="+", default=["none", "rayleigh"],
                    choices=("none", "rayleigh"))
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'case':20s} {'scheme':18s} {'damping':8s} {'status':8s} {'t reached':>9s} "
          f"{'steps':>5s} {'cuts':>4s} {'Newton':>6s} {'wall s':>7s}  reason", flush=True)
    for case in args.case:
        for damping in args.damping:
            for scheme in args.scheme:
                r = run_one(case, scheme, damping)
                rows.append(r)
                print(f"{case:20s} {scheme:18s} {damping:8s} {r['status']:8s} "
                      f"{r['time_reached']:9.3f} {r['steps']:5d} {r['cutbacks']:4d} "
                      f"{r['newton']:6d} {r['wall_s']:7.1f}  {r['reason'][:60]}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
