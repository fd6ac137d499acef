"""Helpers of the model-file tests: a small valid model, edits of it, and running
``lambdamuscle run`` through its own parser (run_cmd.main) with the stderr captured."""

from __future__ import annotations

from pathlib import Path

from lambdamuscle.cli import run_cmd

BASE = """\
title = "base"

[mesh]
generator = "box"
parameters = { lx = 0.004, ly = 0.001, lz = 0.001, nx = 4, ny = 1, nz = 1 }

[mesh.cell_sets]
left_half = { where = "x < 0.002" }
right_half = { all = true, exclude = ["left_half"] }

[mesh.node_sets]
wall = { where = "x < 1e-9" }
tip = { where = "x > 0.004 - 1e-9" }

[[materials]]
cell_set = "left_half"
law = "neo-hookean"
parameters = { mu = 1000.0, kappa = 1.0e6 }

[[materials]]
cell_set = "right_half"
law = "neo-hookean"
parameters = { mu = 1000.0, kappa = 1.0e6 }

[[muscles]]
name = "m"
cell_set = "right_half"
law = "dfm"
parameters = { sigma_max = 1.0e4, k = 3.0, delay = 0.01 }
command = [[0.0, 1.0], [1.0, 0.95]]
fibres = { constant = [1.0, 0.0, 0.0] }

[[boundary]]
type = "fixed"
node_set = "wall"

[analysis]
type = "dynamic"
t_end = 0.02
dt = 0.005

[output]
xdmf_every = 0

[[output.probes]]
name = "tip"
type = "displacement"
node_set = "tip"
"""


def edit(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, f"{old!r} not in the base model"
    return text.replace(old, new, count)


class Runner:
    def __init__(self, tmp_path: Path, capsys):
        self.tmp = tmp_path
        self.capsys = capsys

    def write(self, text: str, name: str = "model.toml") -> Path:
        p = self.tmp / name
        p.write_text(text)
        return p

    def run(self, *argv) -> tuple[int, str, str]:
        rc = run_cmd.main([str(a) for a in argv])
        cap = self.capsys.readouterr()
        return rc, cap.out, cap.err

    def fails(self, text: str, *fragments: str, argv=("--check",), name="model.toml") -> str:
        """Exit 1 with exactly one stderr line, no traceback, holding every fragment."""
        p = self.write(text, name)
        rc, _, err = self.run(p, *argv)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        errors = [ln for ln in lines if ": error: " in ln]
        assert rc == 1, err
        assert "Traceback" not in err, err
        assert len(errors) == 1 and len([ln for ln in lines if "warning" not in ln]) == 1, err
        line = errors[0]
        assert line.startswith("lambdamuscle run: error: "), line
        assert str(p) in line, line
        for f in fragments:
            assert f in line, f"{f!r} not in {line!r}"
        return line
