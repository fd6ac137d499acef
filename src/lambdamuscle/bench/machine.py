"""A description of the machine a benchmark ran on (no DOLFINx import: the parent process of
the benchmark stays light; the workers add the PETSc and MPI library versions)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib import metadata

PACKAGES = ("lambdamuscle", "dolfinx-solver-real", "fenics-dolfinx", "fenics-basix",
            "fenics-ffcx", "fenics-ufl", "petsc4py", "mpi4py", "numpy", "scipy", "cffi")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _cpuinfo() -> dict:
    model, physical = None, set()
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
    except OSError:
        return {"model": platform.processor() or None}
    for block in text.split("\n\n"):
        fields = {}
        for line in block.splitlines():
            if ":" in line:
                k, v = line.split(":", 1)
                fields[k.strip()] = v.strip()
        if not fields:
            continue
        model = model or fields.get("model name")
        if "physical id" in fields and "core id" in fields:
            physical.add((fields["physical id"], fields["core id"]))
    return {"model": model, "physical_cores": len(physical) or None,
            "flags_avx2": " avx2 " in f" {text} ", "flags_avx512f": " avx512f " in f" {text} "}


def _memory_gib() -> float | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 2**20, 2)
    except OSError:
        pass
    return None


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def busy_processes(limit: int = 5, min_cpu: float = 5.0) -> list[dict]:
    """The processes using most CPU (ps's lifetime average %CPU), ours included."""
    try:
        out = subprocess.run(["ps", "-eo", "pid,pcpu,etime,comm", "--sort=-pcpu"],
                             capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    rows = []
    for line in out.splitlines()[1:]:
        parts = line.split(None, 3)
        if len(parts) < 4:
            continue
        try:
            cpu = float(parts[1])
        except ValueError:
            continue
        if cpu < min_cpu:
            break
        rows.append({"pid": int(parts[0]), "cpu_percent": cpu, "elapsed": parts[2],
                     "command": parts[3][:40], "ours": int(parts[0]) == os.getpid()})
        if len(rows) >= limit:
            break
    return rows


def versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def describe() -> dict:
    cpu = _cpuinfo()
    return {
        "cpu_model": cpu.get("model"),
        "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "physical_cores": cpu.get("physical_cores"),
        "avx2": cpu.get("flags_avx2"), "avx512f": cpu.get("flags_avx512f"),
        "memory_gib": _memory_gib(),
        "platform": platform.platform(),
        "versions": versions(),
        "thread_environment": {k: os.environ.get(k) for k in THREAD_VARIABLES},
    }
