"""Cost of one field-output step on the Badin face: the package's XDMF series
(lambdamuscle.io.xdmf.XdmfSeries: sampling, gathering to the input order, HDF5 and XML)
against DOLFINx's own XDMFFile writing the same sampled functions (the previous writer).

Per writer: the first write (with the mesh) and the best of REPEATS further writes (the
fields of one step), and the size of the files after them.

Run: .venv/bin/python benchmarks/field_output.py   (needs ../shared/data/badin-face)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from lambdamuscle._dolfinx import dolfinx
from lambdamuscle.experiments.protrusion import ProtrusionSettings, build_problem
from lambdamuscle.io.fields import FieldSampler
from lambdamuscle.io.xdmf import XdmfSeries
from lambdamuscle.models.face_setup import badin_setup

REPEATS = 5


def _size(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.iterdir()) / 1e6


def main(data: str) -> None:
    setup = badin_setup(data)
    pr, _, _ = build_problem(setup, ProtrusionSettings(model="hill"))
    with tempfile.TemporaryDirectory() as tmp:
        a, b = Path(tmp) / "series", Path(tmp) / "dolfinx"
        a.mkdir()
        b.mkdir()
        t0 = time.perf_counter()
        xs = XdmfSeries(pr, a / "f.xdmf")
        xs.write(0.0)
        first = time.perf_counter() - t0
        best = min(_timed(lambda k: xs.write(float(k))) for _ in range(REPEATS))
        print(f"XdmfSeries: first write (sampler, layout, mesh) {first:.3f} s, a step "
              f"{best:.3f} s, files {_size(a):.1f} MB after {REPEATS + 1} steps")
        t0 = time.perf_counter()
        sampler = FieldSampler(pr)
        f = dolfinx.io.XDMFFile(pr.mesh.comm, str(b / "f.xdmf"), "w")
        f.write_mesh(pr.mesh)
        sampler.update()
        for fn in sampler.functions():
            f.write_function(fn, 0.0)
        first = time.perf_counter() - t0

        def step(k):
            sampler.update()
            for fn in sampler.functions():
                f.write_function(fn, float(k))

        best = min(_timed(step) for _ in range(REPEATS))
        f.close()
        print(f"DOLFINx XDMFFile: first write (sampler, mesh) {first:.3f} s, "
              f"a step {best:.3f} s, files "
              f"{_size(b):.1f} MB after {REPEATS + 1} steps")


_count = [0]


def _timed(fn) -> float:
    _count[0] += 1
    t0 = time.perf_counter()
    fn(_count[0])
    return time.perf_counter() - t0


if __name__ == "__main__":
    here = Path(__file__).resolve().parents[1]
    main(sys.argv[1] if len(sys.argv) > 1 else str(here.parent / "shared/data/badin-face"))
