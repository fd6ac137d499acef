"""What a run reports when a step cannot be solved even at dt_min: where and when it failed,
the Newton residuals, the cells with the worst Jacobian at the failed iterate (original mesh
cell indices and ids, their material and min det F) and what to try."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from lambdamuscle._dolfinx import MPI, basix
from lambdamuscle.fem.jit import compile_expression
from lambdamuscle.io.atomic import atomic_write_text

__all__ = ["WorstCells", "failure_report", "write_failure"]


class WorstCells:
    """min det F over each cell's quadrature points, for the current iterate (collective)."""

    def __init__(self, sim, count: int = 5):
        pr = sim.problem
        self.sim = sim
        self.count = count
        pts, _ = basix.make_quadrature(pr.mesh.basix_cell(), pr.quadrature_degree)
        self._expr = compile_expression(pr.kinematics().J, pts)
        n_owned = pr.mesh.topology.index_map(3).size_local
        self._cells = np.arange(n_owned, dtype=np.int32)
        region = np.full(pr.fm.num_local_cells, -1)
        for tag, cells in enumerate(pr.region_cells):
            region[cells] = tag
        self._region = region[:n_owned]
        self.last: list[dict] = []
        #: (min, max) of det F over every quadrature point at the failed iterate; None where
        #: a value is NaN
        self.j_range: tuple[float | None, float | None] = (None, None)

    def __call__(self) -> str:
        pr = self.sim.problem
        with np.errstate(all="ignore"):
            J = np.asarray(self._expr.eval(pr.mesh, self._cells)).reshape(len(self._cells), -1)
            jmin = np.where(np.isnan(J).any(axis=1), -np.inf, J.min(axis=1))
        finite = J[np.isfinite(J)]
        lo = float(finite.min()) if finite.size else math.inf
        hi = float(finite.max()) if finite.size else -math.inf
        nan_cells = int(np.isnan(J).any(axis=1).sum())
        comm = pr.mesh.comm
        lo, hi = comm.allreduce(lo, op=MPI.MIN), comm.allreduce(hi, op=MPI.MAX)
        nan_cells = comm.allreduce(nan_cells, op=MPI.SUM)
        self.j_range = (lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None)
        self.nan_cells = nan_cells
        order = np.argsort(jmin, kind="stable")[: self.count]
        orig = self.sim.fe_mesh.original_cell_index
        ids = self.sim.mesh.original_cell_ids
        names = [r.cell_set for r in pr.regions]
        local = [{"cell_index": int(orig[c]), "cell_id": int(ids[orig[c]]),
                  "cell_set": names[self._region[c]] if self._region[c] >= 0 else None,
                  "min_J": float(jmin[c]) if math.isfinite(jmin[c]) else None}
                 for c in order]
        every = pr.mesh.comm.allgather(local)
        rows = sorted((r for part in every for r in part),
                      key=lambda r: (-math.inf if r["min_J"] is None else r["min_J"],
                                     r["cell_index"]))[: self.count]
        self.last = rows
        span = f"det F over all cells in [{_num(self.j_range[0])}, {_num(self.j_range[1])}]"
        if nan_cells:
            span += f", NaN in {nan_cells} cell(s)"
        return span + "; worst cells: " + "; ".join(_cell_text(r) for r in rows)


def _num(v) -> str:
    return "NaN" if v is None else f"{v:.4g}"


def _cell_text(r: dict) -> str:
    j = "NaN (inverted)" if r["min_J"] is None else f"{r['min_J']:.4g}"
    return f"cell index {r['cell_index']} (id {r['cell_id']}, {r['cell_set']}): min J = {j}"


def _advice(cells: list[dict], reason: str, model, j_range=(None, None)) -> list[str]:
    a = model.spec.analysis
    tips = []
    inverted = [c for c in cells if c["min_J"] is None or c["min_J"] <= 0.0]
    if inverted:
        tips.append(f"cells invert near cell index {inverted[0]['cell_index']}: apply loads, "
                    "prescribed motions or muscle commands more slowly (longer ramps), refine or "
                    "improve the mesh there, or check the boundary conditions near those cells")
    elif cells and cells[0]["min_J"] is not None and cells[0]["min_J"] < 0.2:
        tips.append("some cells are strongly compressed (min J < 0.2): refine the mesh there or "
                    "slow the loading")
    if "not finite" in reason and not inverted:
        tips.append(f"the residual is not finite although no cell inverts (det F in "
                    f"[{_num(j_range[0])}, {_num(j_range[1])}]): a parameter too large for "
                    "floating point (check the material and muscle parameters) gives inf")
    if "rank deficiency" in reason or "singular" in reason:
        tips.append("the tangent is singular: a part of the mesh may be free to move rigidly "
                    "(check the boundary conditions), or a material parameter is zero")
    if "MUMPS" in reason and "icntl_14" in reason:
        tips.append("give MUMPS more work space: analysis.newton.petsc_options."
                    "mat_mumps_icntl_14 = 100")
    if "maximum" in reason or "iterations" in reason:
        tips.append(f"raise analysis.newton.max_iterations (now {a.newton.max_iterations}) or "
                    f"loosen analysis.newton.rtol (now {a.newton.rtol:g})")
    tips.append(f"lower analysis.dt_min (now {a.dt_min_value:g} s) or analysis.dt "
                f"(now {a.dt:g} s)")
    if a.type == "dynamic":
        tips.append(_dynamic_advice(a))
    if model.spec.analysis.type == "quasi-static" and model.muscles:
        tips.append("with strong muscles a dynamic analysis (analysis.type = \"dynamic\") "
                    "often converges where a quasi-static one does not")
    return tips


def _dynamic_advice(a) -> str:
    """The time scheme and the damping, with what to change (benchmarks/time_schemes.py)."""
    damped = a.rayleigh_alpha > 0 or a.rayleigh_beta > 0
    now = (f"analysis.scheme = \"{a.scheme}\""
           + (f" (rho_inf = {a.rho_inf:g})" if a.scheme == "generalized-alpha" else "")
           + f", rayleigh_alpha = {a.rayleigh_alpha:g} 1/s, rayleigh_beta = "
             f"{a.rayleigh_beta:g} s")
    if a.scheme == "backward-euler":
        change = "the scheme already damps every high-frequency mode"
    else:
        change = ("analysis.scheme = \"backward-euler\" damps the high-frequency modes a "
                  "sudden command or load excites (\"newmark\" keeps them undamped"
                  + (", generalized-alpha damps them less the closer rho_inf is to 1"
                     if a.scheme == "generalized-alpha" else "") + ")")
    damping = "" if damped else "; or add Rayleigh damping (e.g. analysis.rayleigh_beta, s)"
    return f"time integration: {now}: {change}{damping}"


def failure_report(exc, step: int, last_step: int, last_time: float, cells: list[dict],
                   model, out: Path, j_range=(None, None)) -> dict:
    result = exc.result
    return {
        "status": "failed",
        "time": exc.time, "failed_step": step, "dt": exc.dt,
        "reason": result.reason, "residual_history": list(result.residual_norms),
        "worst_cells": cells,
        "det_F_range": list(j_range),
        "last_converged": {"step": last_step, "time": last_time},
        "outputs": str(out),
        "what_to_try": _advice(cells, result.reason, model, j_range),
    }


def report_text(rep: dict) -> str:
    hist = ", ".join(f"{r:.3e}" for r in rep["residual_history"])
    lines = [
        f"the step from t = {rep['time']:.6g} s (step {rep['failed_step']}) failed at the "
        f"minimum step size dt = {rep['dt']:.3g} s: {rep['reason']}",
        f"  residual history of the last attempt: [{hist}]",
        "  cells with the worst Jacobian (original mesh cell index, id, cell set: min det F "
        "at the quadrature points):",
        *[f"    {_cell_text(c)}" for c in rep["worst_cells"]],
        *([f"  det F over all cells at the failed iterate: [{_num(rep['det_F_range'][0])}, "
           f"{_num(rep['det_F_range'][1])}]"] if "det_F_range" in rep else []),
        f"  results up to the last converged step (step {rep['last_converged']['step']}, "
        f"t = {rep['last_converged']['time']:.6g} s) are in {rep['outputs']}",
        "  what to try:",
        *[f"    - {t}" for t in rep["what_to_try"]],
    ]
    return "\n".join(lines)


def write_failure(out: Path, rep: dict) -> str:
    text = report_text(rep)
    atomic_write_text(out / "failure.json", json.dumps(rep, indent=2))
    atomic_write_text(out / "failure.txt", text + "\n")
    return text
