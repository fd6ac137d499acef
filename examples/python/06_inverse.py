"""Inverse commands from Python: Feldman's r and c that put the agonist-antagonist pair's
junction 1.2 mm towards +x with a joint stiffness of 300 N/m (the pair of
examples/inverse_antagonist.toml), then the same pair asked for a position out of reach
within tight bounds on r.

    .venv/bin/python examples/python/06_inverse.py
"""

from pathlib import Path

import lambdamuscle as lm  # noqa: F401  (the package)
from lambdamuscle.inverse.modelrun import run_inverse
from lambdamuscle.modelfile import load_model
from lambdamuscle.modelfile.inverse_spec import ControlSpec, parse_inverse, parse_target

MODEL = Path(__file__).parents[1] / "inverse_antagonist.toml"

model = load_model(MODEL)
spec = parse_inverse(model.raw["inverse"])          # junction.x = 1.2 mm, junction.kx = 300
out = run_inverse(model, spec)
print(f"r = {out['controls']['r']:.6f}, c = {out['controls']['c']:.6f}: "
      f"lambda* agonist {out['commands']['agonist']:.6f}, "
      f"antagonist {out['commands']['antagonist']:.6f}")
for name, t in out["targets"].items():
    check = out["forward_check"]["targets"][name]["achieved"]
    print(f"  {name}: wanted {t['wanted']:.6g}, achieved {t['achieved']:.6g}, "
          f"forward check {check:.6g}")
print(f"  {out['iterations']} evaluations, {out['cost']['forward_solves']} forward solves, "
      f"{out['cost']['factorisations']} factorisations, {out['cost']['wall_s']:.2f} s")
assert out["reached"]

# out of reach: 6 mm needs r ~ 0.2; with r in [-0.05, 0.05] the answer is the closest
spec.targets = [parse_target("junction.x", "6 mm")]
spec.controls = [ControlSpec("r", -0.05, 0.05)]
far = run_inverse(model, spec, check=False)
print(f"6 mm: reached {far['reached']}, r = {far['controls']['r']:.4f}, "
      f"active bounds {far['active_bounds']}, x = {far['targets']['junction.x']['achieved']:.4g} m")
assert not far["reached"] and "r" in far["active_bounds"]
