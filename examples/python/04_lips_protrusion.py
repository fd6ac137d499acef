"""The lips demo from Python: the built-in lips model (no data files needed), its orbicularis
oris ring driven by the DFM and by the Hill-type muscle, each from its model file. A model
file is the same objects in TOML: ``lm.load_model`` checks it and builds them, with
overrides in the command line's ``--set`` syntax.
"""
import csv
import sys
import tempfile
from pathlib import Path

import lambdamuscle as lm

t_end = float(sys.argv[1]) if len(sys.argv) > 1 else 0.3   # s of simulated time
here = Path(__file__).resolve().parents[1]
with tempfile.TemporaryDirectory() as tmp:
    for law in ("dfm", "hill"):
        model = lm.load_model(here / f"lips_protrusion_{law}.toml",  # the bundled files
                              overrides=[f"analysis.t_end={t_end}", "output.xdmf_every=0"])
        result = lm.run_model(model, out=Path(tmp) / law, progress=False)
        with open(result.out / "results.csv") as f:
            last = list(csv.DictReader(f))[-1]
        print(f"{law}: {result.status} at t = {float(last['time_s']):.3f} s, upper lip "
              f"protrudes {-1e3 * float(last['upper_lip_ux_m']):.3f} mm (forward, -x)")
