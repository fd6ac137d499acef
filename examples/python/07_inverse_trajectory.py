"""A command trajectory from wanted junction positions over time, for both muscle laws: the
quasi-static inverse at each time (the DFM pair's Feldman r with c held; the Hill pair's
agonist activation with the antagonist's held), then a dynamic run of the pair (backward
Euler, 10 ms steps, tissue density 1040 kg/m^3) driven by the command ramps. Writes
OUT/{dfm,hill}/trajectory.png (target, quasi-static and dynamic achieved over time, and the
commands), trajectory.csv, trajectory_dynamic.csv and trajectory.json.

The DFM pair's reflex stiffness (~250 N/m) follows the ramps within a micrometre; the Hill
pair, with no reflex, is held only by f_L's slope and the tissue (~10 N/m for these
activations) against f_V's damping (~15 N s/m at a = 0.2, from Thelen's slope at v = 0), a
time constant of the order of a second: its dynamic run lags far behind the quasi-static
commands.

    .venv/bin/python examples/python/07_inverse_trajectory.py [OUT]
"""

import sys
from pathlib import Path

import numpy as np

from lambdamuscle.inverse.trajectory import run_trajectory
from lambdamuscle.modelfile import load_model
from lambdamuscle.modelfile.inverse_spec import ControlSpec, parse_inverse

EXAMPLES = Path(__file__).parents[1]
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/inverse_trajectory")
DYNAMIC = ['analysis.type="dynamic"', "analysis.t_end=0.5", "analysis.dt=0.01",
           'analysis.scheme="backward-euler"', "analysis.density=1040.0",
           'analysis.initial_acceleration="zero"']
TIMES = np.linspace(0.0, 0.5, 11)


def wanted_position(peak: float) -> list[float]:
    """0 -> peak over 0.2 s, held to 0.3 s, back to peak / 3 at 0.4 s, held (m)."""
    return list(np.interp(TIMES, [0.0, 0.2, 0.3, 0.4, 0.5],
                          [0.0, peak, peak, peak / 3, peak / 3]))


for law, file, control, peak in (("dfm", "inverse_antagonist.toml", ControlSpec("r"), 1.2e-3),
                                 ("hill", "inverse_antagonist_hill.toml",
                                  ControlSpec("agonist", 0.0, 1.0), -2.0e-3)):
    static = load_model(EXAMPLES / file)
    dynamic = load_model(EXAMPLES / file, DYNAMIC)
    spec = parse_inverse({"targets": {"junction.x": 0.0}})
    spec.controls = [control]
    res = run_trajectory(static, dynamic, spec, TIMES, {"junction.x": wanted_position(peak)},
                         OUT / law, title=f"{law.upper()} pair: junction position")
    err = np.max(np.abs(np.array(res["static"]["junction.x"])
                        - np.array(res["wanted"]["junction.x"])))
    dyn_t = np.array(res["dynamic"]["time"])
    dyn_x = np.array(res["dynamic"]["values"]["junction.x"])
    lag = np.max(np.abs(dyn_x - np.interp(dyn_t, TIMES, res["wanted"]["junction.x"])))
    print(f"{law}: quasi-static inverse within {err:.2e} m of the targets at all "
          f"{len(TIMES)} times; dynamic run within {lag * 1e3:.3f} mm of the target ramps; "
          f"{OUT / law / 'trajectory.png'}")
    assert all(res["reached"]) and res["dynamic"]["finished"]
