"""``lambdamuscle sweep``: exit codes, the one-line errors and the table it leaves."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from lambdamuscle.cli.main import main

REPO = Path(__file__).resolve().parents[2]
MODEL = str(REPO / "examples" / "antagonist.toml")
TINY = ["--set", "mesh.parameters.nx=4", "--set", "analysis.t_end=0.1",
        "--set", "analysis.dt_min=0.1"]


def test_sweep_runs_and_reports_failures(tmp_path, capsys):
    rc = main(["sweep", MODEL, "--grid", "analysis.newton.max_iterations=20,1", *TINY,
               "--workers", "2", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 3
    assert "2 run(s): 1 ok, 1 failed" in err and "run-0001_max_iterations=1" in err
    df = pd.read_csv(tmp_path / "sweep.csv")
    assert list(df["status"]) == ["ok", "failed"]


def test_bad_grid_and_options_are_one_line_errors(tmp_path, capsys):
    assert main(["sweep", MODEL, "--grid", "analysis.dt=0.1,,0.2", "--out",
                 str(tmp_path)]) == 1
    assert "analysis.dt: value 2 of 3 is empty" in capsys.readouterr().err
    assert main(["sweep", MODEL, "--out", str(tmp_path)]) == 1
    assert "give at least one --grid" in capsys.readouterr().err
    assert main(["sweep", MODEL, "--grid", "analysis.dt=0.1", "--set", "analysis.dt=-1",
                 "--out", str(tmp_path)]) == 1
    assert "analysis.dt" in capsys.readouterr().err
    assert main(["sweep", MODEL, "--grid", "analysis.dt=0.1", "--workers", "2",
                 "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path)]) == 1
    assert "give one of them" in capsys.readouterr().err
    assert not (tmp_path / "sweep.csv").exists()
