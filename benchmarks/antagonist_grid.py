"""How far the passive tissue's effect cancels in the agonist-antagonist pair, and how far the
3D pair follows its 1D twin.

Run: .venv/bin/python benchmarks/antagonist_grid.py
Prints, over a grid of (r, c), the junction displacement x of the 3D pair with and without the
passive tissue, their relative difference, and the 1D twin's x; then the 3D-1D gap for three
slendernesses (width / L0) without passive tissue.
"""

from __future__ import annotations

import itertools

from lambdamuscle.experiments.antagonist import (
    AntagonistSettings,
    run_antagonist_1d,
    run_antagonist_3d,
)


def main() -> None:
    print("r      c     x3d(passive)  x3d(none)   rel.diff   x1d(passive)  x1d(none)")
    for r, c in itertools.product([-0.1, 0.05, 0.1], [0.05, 0.1, 0.2]):
        on = run_antagonist_3d(AntagonistSettings(r=r, c=c, passive=True))["x_3d"]
        off = run_antagonist_3d(AntagonistSettings(r=r, c=c, passive=False))["x_3d"]
        one = run_antagonist_1d(AntagonistSettings(r=r, c=c, passive=True))["x_1d"]
        one_off = run_antagonist_1d(AntagonistSettings(r=r, c=c, passive=False))["x_1d"]
        print(f"{r:+.2f} {c:.2f}  {on:+.5f}      {off:+.5f}    {(on - off) / off:+.3f}"
              f"     {one:+.5f}      {one_off:+.5f}", flush=True)
    print("\nslenderness (no passive tissue, r = c = 0.05): width/L0, cells, x3d, x1d, gap")
    for width, n in [(0.005, 4), (0.005, 12), (0.003, 8), (0.0015, 12)]:
        s = AntagonistSettings(r=0.05, c=0.05, passive=False, width=width, cells_per_muscle=n)
        x3, x1 = run_antagonist_3d(s)["x_3d"], run_antagonist_1d(s)["x_1d"]
        print(f"{width / s.L0:.3f}  {n:3d}  {x3:+.5f}  {x1:+.5f}  {(x3 - x1) / x1:+.4f}",
              flush=True)


if __name__ == "__main__":
    main()
