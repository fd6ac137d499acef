"""Lip-lip contact on the Badin face: fig3's protrusion (the bundled face model file, 7M ring,
dynamic, 1 s) with and without the ``[[contact]] lips`` entry (commented out in the bundled
files; ``LIPS`` here), per law.

Records per run: the lips' final max penetration (the two-pass node-to-surface gap, also
measured without contact, where nothing stops it), the contact force and active points at
the end, the teeth support's largest penetration over the run, the final lip protrusions,
steps, Newton iterations and the wall time per step. Every case runs in this one process
(forms compiled once by a first short run that is not timed).

    .venv/bin/python benchmarks/contact_study.py [BADIN_DIR] [--laws dfm,hill]
        [--t-end 1.0] [--factor F] [--teeth-factor F] [--cases off,on] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from lambdamuscle.experiments.protrusion import ProtrusionSettings, protrusion_model_dict
from lambdamuscle.fem.contact import ContactPair, ContactSet
from lambdamuscle.modelfile.model import model_from_dict
from lambdamuscle.modelfile.runner import run_model
from lambdamuscle.models import bundled_model_path
from lambdamuscle.models.face_setup import badin_setup

ROOT = Path(__file__).parents[1]
#: the [[contact]] entry of the bundled face model files (commented out there)
LIPS = {"name": "lips", "surface_a": "upper_lip_contact", "surface_b": "lower_lip_contact",
        "method": "penalty", "modulus": "15 kPa", "factor": 100.0}


def _lips_meter(problem):
    """The lips pair evaluated on a problem without contact (for the 'off' runs)."""
    pair = ContactPair("lips", "upper_lip_contact", "lower_lip_contact", modulus=15e3)
    cs = ContactSet(problem, [pair])
    cs.build()
    return cs


def run_case(setup, law: str, contact: bool, t_end: float, factor: float | None,
             out: Path, teeth_factor: float | None = None) -> dict:
    s = ProtrusionSettings(model=law, t_end=t_end, show_progress=False,
                           teeth_penalty_factor=teeth_factor)
    raw = protrusion_model_dict(setup, s)
    raw.pop("contact", None)
    if contact:  # the lips pair of the bundled file's (commented) [[contact]] entry
        raw["contact"] = [dict(LIPS, factor=factor if factor is not None else LIPS["factor"])]
    raw["output"]["xdmf_every"] = 0
    model = model_from_dict(raw, bundled_model_path(f"badin_face_{law}"))
    state = {"teeth": 0.0, "steps": 0, "newton": 0, "meter": None, "cuts": 0}

    def on_step(sim, rec) -> None:
        pr = sim.problem
        state["teeth"] = max(state["teeth"], pr.support_penetration(0))
        state["steps"] += 1
        state["newton"] += rec.iterations
        state["cuts"] += rec.cuts

    t0 = time.perf_counter()
    res = run_model(model, out, progress=False, on_step=on_step, overwrite=True)
    wall = time.perf_counter() - t0
    pr = res.simulation.problem
    if contact:
        lips = pr.contact_results()["lips"]
    else:
        lips = _lips_meter(pr).results()["lips"]
        lips["force_N"] = 0.0  # nothing acts: the meter's would-be force is not a force
    fm = res.simulation.fe_mesh
    up = pr.displacement_at(fm.node_sets["upper_lip_point"])[0]
    lo = pr.displacement_at(fm.node_sets["lower_lip_point"])[0]
    return {"law": law, "lip_contact": contact, "t_end": t_end, "status": res.status,
            "time_reached": res.time, "steps": state["steps"], "newton": state["newton"],
            "cuts": state["cuts"], "wall_s": wall,
            "wall_per_step_s": wall / max(state["steps"], 1),
            "lips_max_penetration_mm": lips["max_penetration_m"] * 1e3,
            "lips_force_N": lips["force_N"], "lips_active_points": lips["active_points"],
            "lips_tangent_entries_dropped": lips.get("tangent_entries_dropped", 0),
            "lips_penalty_Pa_per_m": lips["penalty_Pa_per_m"], "lips_h_mm": lips["h_m"] * 1e3,
            "teeth_max_penetration_mm": state["teeth"] * 1e3,
            "upper_lip_ux_mm": float(up[0]) * 1e3, "lower_lip_ux_mm": float(lo[0]) * 1e3}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", nargs="?", default=str(ROOT.parent / "shared/data/badin-face"))
    p.add_argument("--laws", default="dfm")
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--factor", type=float, default=None,
                   help="lip contact penalty factor (default: the model file's)")
    p.add_argument("--teeth-factor", type=float, default=None,
                   help="teeth support penalty factor (default: the model file's)")
    p.add_argument("--cases", default="off,on")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    setup = badin_setup(a.data)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        run_case(setup, "dfm", True, 0.01, a.factor, Path(tmp) / "warm")  # compile the forms
        for law in a.laws.split(","):
            for case in a.cases.split(","):
                r = run_case(setup, law, case == "on", a.t_end, a.factor,
                             Path(tmp) / f"{law}_{case}", a.teeth_factor)
                r["teeth_factor"] = a.teeth_factor
                print(json.dumps(r), flush=True)
                rows.append(r)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
