"""The quasi-static Badin face at full activation (examples/face_quasistatic.toml, issue 19).

Without continuation the load-controlled path stops at a = 0.3551, where the smallest
eigenvalue of the condensed tangent falls to zero with its mode at a mouth corner (a limit
point, benchmarks/face_quasistatic_study.py); with ``analysis.newton.continuation =
"pseudo-transient"`` the step over the fold is solved and the run goes on. Every reported a
is a converged equilibrium: results.csv holds the last iteration's
residual, displacement-update and energy norms of each step (read back with the csv module)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from lambdamuscle.modelfile import load_model, prepare, run_model
from lambdamuscle.solvers.continuation import ContinuedProblem
from lambdamuscle.solvers.stability import smallest_eigenpairs
from lambdamuscle.solvers.stepping import StepControl, run_steps
from shared_data import require_badin

MODEL = Path(__file__).resolve().parents[2] / "examples" / "face_quasistatic.toml"


def _model(*overrides):
    return load_model(MODEL, [f'data_folder="{require_badin()}"', *overrides])


def _table(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _check_rows(df: dict[str, np.ndarray]) -> None:
    steps = df["step"] > 0
    assert np.all(df["residual_N"][steps] < 1e-9), df["residual_N"].max()   # N
    # the last update (the correction before the final residual): 1e-4 of the lips' ~1.5 mm
    assert np.all(df["update_m"][steps] < 1e-7), df["update_m"].max()       # m
    assert np.all(df["energy_J"][steps] < 1e-12), df["energy_J"].max()      # J
    assert np.all(np.diff(df["time_s"]) > 0)


@pytest.mark.slow
def test_past_the_fold(tmp_path):
    res = run_model(_model("analysis.t_end=0.37"), out=tmp_path, progress=False)
    assert res.status == "finished", res.report_text
    df = _table(tmp_path / "results.csv")
    assert df["time_s"][-1] == pytest.approx(0.37)
    _check_rows(df)
    # the step over the fold took Newton's 20 iterations and then the continuation's
    assert np.sum(df["iterations"] > 20) >= 1
    # the upper lip point moves back (+x), the lower one forward (-x), as up to a = 0.355
    assert df["upper_lip_ux_m"][-1] > 1e-3 and df["lower_lip_ux_m"][-1] < -1e-3


@pytest.mark.slow
def test_to_full_activation_stable_at_every_reported_a():
    model = _model()
    sim = prepare(model)
    pr = sim.problem
    wrapped = ContinuedProblem(pr, model.spec.analysis.dt)
    a = model.spec.analysis
    lam_min = {}

    def on_step(rec):
        lam_min[rec.time] = smallest_eigenpairs(pr.solver, k=1).eigenvalues[0]

    summary = run_steps(wrapped, StepControl(t_end=1.0, dt=a.dt, dt_min=a.dt_min_value),
                        on_step=on_step)
    assert summary.steps[-1].time == pytest.approx(1.0)
    assert wrapped.fallbacks, "the fold near a = 0.355 needs the continuation"
    # every reported a: an equilibrium (the unshifted residual at its tolerance) and stable
    for rec in summary.steps:
        assert rec.newton.converged and rec.newton.residual_norms[-1] < 1e-9
    assert min(lam_min.values()) > 0.0, lam_min
