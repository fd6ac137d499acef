"""Cost of one inverse on the Badin face (examples/inverse_badin_face_dfm.toml: the
orbicularis oris lambda* for 2 mm of upper-lip protrusion, quasi-static, teeth contact)
against one forward equilibrium solve of the same model.

A forward equilibrium solve is what one trial by hand costs: the model's quasi-static run
from rest with lambda* ramped to a value (the forward check's run, with the answer). The
inverse starts from the model's own run (lambda* = 0.85) and is timed alone: its forward
solves (Newton from the last equilibrium), the sensitivity factorisations and solves. Forms
are compiled before anything is timed.

    .venv/bin/python benchmarks/inverse_face.py [BADIN_DIR] [--json OUT.json] [--fd-check]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from lambdamuscle.inverse.modelrun import forward_check, prepare_inverse
from lambdamuscle.modelfile import load_model
from lambdamuscle.modelfile.inverse_spec import parse_inverse

ROOT = Path(__file__).parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", nargs="?", default=str(ROOT.parent / "shared/data/badin-face"))
    p.add_argument("--json", default=None)
    p.add_argument("--fd-check", action="store_true",
                   help="also compare d protrusion / d lambda* with a central difference "
                        "(h = 1e-5) at the answer")
    a = p.parse_args()
    model = load_model(ROOT / "examples/inverse_badin_face_dfm.toml",
                       [f'data_folder="{Path(a.data).resolve()}"'])
    spec = parse_inverse(model.raw["inverse"])
    t0 = time.perf_counter()
    inv, targets, start = prepare_inverse(model, spec)
    setup = time.perf_counter() - t0
    res = inv.solve()
    # the first forward check compiles nothing new but builds the mesh and forms again;
    # run it twice and keep the second
    forward_check(model, res.commands, targets)
    t1 = time.perf_counter()
    fc = forward_check(model, res.commands, targets)
    fwd_total = time.perf_counter() - t1
    c = res.cost
    out = {
        "lambda_star": res.commands["orbicularis_oris"],
        "protrusion_mm": res.targets["upper_lip.protrusion"]["achieved"] * 1e3,
        "forward_check_protrusion_mm":
            fc["targets"]["upper_lip.protrusion"]["achieved"] * 1e3,
        "inverse": {"wall_s": c["wall_s"], "evaluations": res.evaluations,
                    "forward_solves": c["forward_solves"],
                    "newton_iterations": c["newton_iterations"],
                    "factorisations": c["factorisations"],
                    "newton_factorisations": c["newton_factorisations"],
                    "sensitivity_factorisations": c["sensitivity_factorisations"]},
        "forward_equilibrium": {"wall_s_with_setup": fwd_total, "run_wall_s": fc["wall_s"],
                                "steps": fc["steps"],
                                "newton_iterations": fc["newton_iterations"],
                                "factorisations": fc["newton_iterations"]},
        "start": start, "setup_s": setup,
    }
    out["ratio"] = {
        "wall": c["wall_s"] / fc["run_wall_s"],
        "factorisations": c["factorisations"] / fc["newton_iterations"],
        "newton_iterations": c["newton_iterations"] / fc["newton_iterations"],
    }
    if a.fd_check:
        import numpy as np

        th = np.array([res.controls["orbicularis_oris"]])
        exact = float(inv.value_jacobian(th)[0, 0])
        h = 1e-5
        fd = float((inv.values(th + h)[0] - inv.values(th - h)[0]) / (2 * h))
        out["derivative_check"] = {"exact": exact, "central_difference": fd,
                                   "relative_difference": abs(exact - fd) / abs(fd)}
    text = json.dumps(out, indent=2)
    print(text)
    if a.json:
        Path(a.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
