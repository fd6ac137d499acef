"""Parameter sweeps: a grid of model runs (``--grid KEY=V1,V2,...``) on Dask distributed,
one folder per run and one table ``sweep.csv`` (:mod:`.grid`, :mod:`.task`, :mod:`.engine`).

    axes = parse_grid(["muscles[0].parameters.c=100,112", "analysis.dt=0.1,0.05"])
    result = run_sweep("examples/antagonist.toml", axes, "out/sweep", workers=2)
"""

from lambdamuscle.sweep.engine import SweepResult, SweepTable, run_sweep
from lambdamuscle.sweep.grid import GridAxis, SweepError, SweepPoint, expand_grid, parse_grid
from lambdamuscle.sweep.task import completed_row, run_point

__all__ = ["GridAxis", "SweepError", "SweepPoint", "SweepResult", "SweepTable",
           "completed_row", "expand_grid", "parse_grid", "run_point", "run_sweep"]
