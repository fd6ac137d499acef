"""XDMF time series (HDF5 heavy data) for ParaView, written step by step."""

from __future__ import annotations

from pathlib import Path

from lambdamuscle._dolfinx import dolfinx
from lambdamuscle.io.fields import FieldSampler


class XdmfSeries:
    """Displacement and cell fields of a problem at each written time."""

    def __init__(self, problem, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.sampler = FieldSampler(problem)
        comm = problem.mesh.comm
        self.file = dolfinx.io.XDMFFile(comm, str(self.path), "w")
        self.file.write_mesh(problem.mesh)

    def write(self, t: float) -> None:
        self.sampler.update()
        for f in self.sampler.functions():
            self.file.write_function(f, t)

    def close(self) -> None:
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
