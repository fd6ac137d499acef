"""Compile options of the generated C kernels (FFCx forms and expressions).

DOLFINx compiles kernels with ``-O2 -g0``. The kernels of the muscle laws are long
straight-line floating-point code (the Blemker Jacobian: ~22 500 statements per quadrature
point), and they run faster with the CPU's vector instructions and floating-point
reassociation. The default here, ``"native"``, adds

    -march=native -fno-math-errno -fno-trapping-math -fassociative-math -fno-signed-zeros
    -freciprocal-math

but not ``-ffinite-math-only`` (part of ``-ffast-math``): NaN and inf keep their meaning, so an
inverted element (ln J of J <= 0) still gives a NaN residual that Newton's line search sees,
and max(NaN, 0) is not folded to 0. Results change only by round-off (timings:
benchmarks/README.md, "Measured in docstrings before").

``-march=native`` code only runs on CPUs with the same instruction set extensions, and the
form cache (``~/.cache/fenics``) may be shared between machines (a cluster's home folder). The
flags therefore carry a ``-D`` define naming a hash of this CPU's model and flags: FFCx keys
its cache on the compile arguments, so each CPU type gets its own compiled modules.

``LAMBDAMUSCLE_JIT`` selects: ``native`` (default), ``portable`` (DOLFINx's ``-O2 -g0``), or
an explicit list of compiler arguments (``LAMBDAMUSCLE_JIT="-O3 -march=haswell"``).
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shlex

PORTABLE = ("-O2", "-g0")
NATIVE = PORTABLE + ("-march=native", "-fno-math-errno", "-fno-trapping-math",
                     "-fassociative-math", "-fno-signed-zeros", "-freciprocal-math")
ENV = "LAMBDAMUSCLE_JIT"


def _cpu_signature() -> str:
    """A short hash of this CPU's model name and feature flags."""
    text = platform.machine() + platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            keep = [ln for ln in f if ln.startswith(("model name", "flags", "Features",
                                                     "CPU part", "CPU implementer"))]
        text += "".join(sorted(set(keep)))
    except OSError:
        pass
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def compile_args(setting: str | None = None) -> list[str]:
    """The C compiler arguments for ``setting`` (default: the ``LAMBDAMUSCLE_JIT`` variable,
    else ``native``)."""
    setting = os.environ.get(ENV, "native") if setting is None else setting
    return list(_compile_args(setting.strip()))


@functools.cache
def _compile_args(setting: str) -> tuple[str, ...]:
    if setting == "portable":
        return PORTABLE
    if setting == "native":
        return NATIVE + (f"-DLAMBDAMUSCLE_CPU_{_cpu_signature()}",)
    args = shlex.split(setting)
    if not args or not all(a.startswith("-") for a in args):
        raise ValueError(f"{ENV} = {setting!r}: allowed 'native', 'portable' or a list of "
                         "compiler arguments, each starting with '-'")
    if any("-march=native" in a or "-mcpu=native" in a for a in args):
        args.append(f"-DLAMBDAMUSCLE_CPU_{_cpu_signature()}")
    return tuple(args)


def jit_options() -> dict:
    """``jit_options`` for ``dolfinx.fem.form`` and ``dolfinx.fem.Expression``."""
    return {"cffi_extra_compile_args": compile_args()}


def compile_form(form, **kwargs):
    """``dolfinx.fem.form`` with this package's compile options."""
    from lambdamuscle._dolfinx import dolfinx

    return dolfinx.fem.form(form, jit_options=jit_options(), **kwargs)


def compile_expression(expr, points, **kwargs):
    """``dolfinx.fem.Expression`` with this package's compile options."""
    from lambdamuscle._dolfinx import dolfinx

    return dolfinx.fem.Expression(expr, points, jit_options=jit_options(), **kwargs)
