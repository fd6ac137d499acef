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


#: the C loop over cells of :mod:`lambdamuscle.fem.matrix_assembly` (see there): each cell's
#: element matrix from the form's generated kernel, added into the CSR value array at
#: ``indptr[row] + offset`` (offsets kept per cell as bytes, 255: not added)
CELL_LOOP_SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>
typedef void (*lm_kernel_t)(double*, const double*, const double*, const double*,
                            const int*, const uint8_t*, void*);

/* Cell i (mesh cell c): its element matrix Ae (nd x nd, nd = nnodes bs) from the kernel,
   added into the CSR values at indptr[row] + offsets[i][a][b] (255: not added). */
static void lm_cell(lm_kernel_t k, int32_t i, int64_t c, const double* coeffs,
                    int32_t cstride, const double* consts, const double* x,
                    const int32_t* xdofs, int32_t nx, const int32_t* dofmap, int32_t nnodes,
                    int32_t bs, const int64_t* indptr, const uint8_t* offsets, double* data,
                    double* Ae, double* cd)
{
  const int32_t nd = nnodes * bs;
  const int32_t nn = nd * nd;
  for (int32_t a = 0; a < nx; ++a)
  {
    const double* xa = x + 3 * (int64_t)xdofs[c * nx + a];
    cd[3 * a] = xa[0];
    cd[3 * a + 1] = xa[1];
    cd[3 * a + 2] = xa[2];
  }
  memset(Ae, 0, sizeof(double) * nn);
  k(Ae, coeffs + (int64_t)i * cstride, consts, cd, NULL, NULL, NULL);
  const uint8_t* off = offsets + (int64_t)i * nn;
  const int32_t* cdofs = dofmap + c * nnodes;
  for (int32_t a = 0; a < nd; ++a)
  {
    const int64_t row = (int64_t)bs * cdofs[a / bs] + a % bs;
    double* rdata = data + indptr[row];
    const uint8_t* roff = off + (int64_t)a * nd;
    const double* ra = Ae + (int64_t)a * nd;
    for (int32_t b = 0; b < nd; ++b)
      if (roff[b] != 255)
        rdata[roff[b]] += ra[b];
  }
}

int lm_add_cells(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data)
{
  lm_kernel_t k = (lm_kernel_t)kernel;
  const int32_t nd = nnodes * bs;
  double Ae[4096];
  double cd[3 * 64];
  if (nd > 64 || nx > 64)
    return -1;
  for (int32_t i = 0; i < ncells; ++i)
  {
    lm_cell(k, i, cells[i], coeffs, cstride, consts, x, xdofs, nx, dofmap, nnodes, bs,
            indptr, offsets, data, Ae, cd);
  }
  return 0;
}

/* Byte offsets of each cell's (row, column) pairs in a CSR's rows: row = rowmap[dof_a]
   (-1: SKIP for the whole row), SKIP where colskip[dof_b]; else the position of dof_b in
   the row's sorted column indices, found by bisection. Returns -2 when a pair is not in
   the pattern, -3 when an offset would not fit a byte. */
int lm_offsets(int32_t ncells, const int32_t* cells, const int32_t* dofmap, int32_t nnodes,
               int32_t bs, const int32_t* rowmap, const uint8_t* colskip,
               const int64_t* indptr, const int32_t* indices, uint8_t* out)
{
  const int32_t nd = nnodes * bs;
  int32_t d[64];
  if (nd > 64)
    return -1;
  for (int32_t i = 0; i < ncells; ++i)
  {
    const int32_t* cdofs = dofmap + (int64_t)cells[i] * nnodes;
    for (int32_t a = 0; a < nd; ++a)
      d[a] = bs * cdofs[a / bs] + a % bs;
    uint8_t* o = out + (int64_t)i * nd * nd;
    for (int32_t a = 0; a < nd; ++a)
    {
      const int32_t row = rowmap[d[a]];
      if (row < 0)
      {
        memset(o + (int64_t)a * nd, 255, nd);
        continue;
      }
      const int32_t* c0 = indices + indptr[row];
      const int64_t len = indptr[row + 1] - indptr[row];
      for (int32_t b = 0; b < nd; ++b)
      {
        if (colskip[d[b]])
        {
          o[a * nd + b] = 255;
          continue;
        }
        int64_t lo = 0, hi = len;
        while (lo < hi)
        {
          const int64_t mid = (lo + hi) / 2;
          if (c0[mid] < d[b])
            lo = mid + 1;
          else
            hi = mid;
        }
        if (lo >= len || c0[lo] != d[b])
          return -2;
        if (lo >= 255)
          return -3;
        o[a * nd + b] = (uint8_t)lo;
      }
    }
  }
  return 0;
}

/* The same, and each cell's condensed element matrix A_uu - A_uc D^-1 A_cu (c: the two
   cell-wise dofs at element positions ep, eq; D = A_cc) added into S's CSR values at
   sindptr[srows[a]] + soffsets[a][b] (srows -1 / offset 255: not in S). *status = 1 when a
   cell's D is singular (then S is not usable; K is still complete). */
int lm_add_cells_condensed(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data,
                 int32_t ep, int32_t eq, const int32_t* srows, const int64_t* sindptr,
                 const uint8_t* soffsets, double* sdata, int32_t* status)
{
  lm_kernel_t k = (lm_kernel_t)kernel;
  const int32_t nd = nnodes * bs;
  const int32_t nn = nd * nd;
  double Ae[4096];
  double cd[3 * 64];
  double y0[64], y1[64];
  if (nd > 64 || nx > 64)
    return -1;
  for (int32_t i = 0; i < ncells; ++i)
  {
    lm_cell(k, i, cells[i], coeffs, cstride, consts, x, xdofs, nx, dofmap, nnodes, bs,
            indptr, offsets, data, Ae, cd);
    /* D^-1 of the cell's 2 x 2 block, tested as ReducedSolve tests it */
    const double d00 = Ae[ep * nd + ep], d01 = Ae[ep * nd + eq];
    const double d10 = Ae[eq * nd + ep], d11 = Ae[eq * nd + eq];
    const double dg = d00 * d11, od = d01 * d10, det = dg - od;
    if (!(fabs(det) > 1e-13 * (fabs(dg) + fabs(od))))
    {
      *status = 1;
      continue;
    }
    const double i00 = d11 / det, i11 = d00 / det, i01 = -d01 / det, i10 = -d10 / det;
    for (int32_t b = 0; b < nd; ++b)
    {
      const double ab = Ae[ep * nd + b], qb = Ae[eq * nd + b];
      y0[b] = i00 * ab + i01 * qb;
      y1[b] = i10 * ab + i11 * qb;
    }
    const int32_t* sr = srows + (int64_t)i * nd;
    const uint8_t* soff = soffsets + (int64_t)i * nn;
    for (int32_t a = 0; a < nd; ++a)
    {
      if (sr[a] < 0)
        continue;
      double* rdata = sdata + sindptr[sr[a]];
      const uint8_t* roff = soff + (int64_t)a * nd;
      const double* ra = Ae + (int64_t)a * nd;
      const double ap = ra[ep], aq = ra[eq];
      for (int32_t b = 0; b < nd; ++b)
        if (roff[b] != 255)
          rdata[roff[b]] += ra[b] - ap * y0[b] - aq * y1[b];
    }
  }
  return 0;
}
"""

CELL_LOOP_CDEF = """
int lm_add_cells(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data);
int lm_add_cells_condensed(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data,
                 int32_t ep, int32_t eq, const int32_t* srows, const int64_t* sindptr,
                 const uint8_t* soffsets, double* sdata, int32_t* status);
int lm_offsets(int32_t ncells, const int32_t* cells, const int32_t* dofmap, int32_t nnodes,
               int32_t bs, const int32_t* rowmap, const uint8_t* colskip,
               const int64_t* indptr, const int32_t* indices, uint8_t* out);
"""


def cache_dir():
    """Where this package's compiled helpers go (``$XDG_CACHE_HOME/lambdamuscle`` or
    ``~/.cache/lambdamuscle``)."""
    from pathlib import Path

    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lambdamuscle"


@functools.cache
def cell_loop():
    """The compiled cell loop (a cffi module: ``.lib.lm_add_cells``, ``.ffi``), built once
    per source and compiler arguments into :func:`cache_dir` and loaded from there. Several
    processes may build it at once: each builds in a folder of its own and moves the shared
    library into place (an atomic rename)."""
    import importlib.util
    import sys
    import tempfile
    from pathlib import Path

    import cffi

    args = [a for a in compile_args() if not a.startswith("-g")]
    key = hashlib.sha1((CELL_LOOP_SOURCE + CELL_LOOP_CDEF + " ".join(args)).encode()
                       ).hexdigest()[:16]
    name = f"_lm_cell_loop_{key}"
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.so"
    if not target.exists():
        ffi = cffi.FFI()
        ffi.cdef(CELL_LOOP_CDEF)
        ffi.set_source(name, CELL_LOOP_SOURCE, extra_compile_args=args)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            built = Path(ffi.compile(tmpdir=tmp))
            os.replace(built, target)
    spec = importlib.util.spec_from_file_location(name, target)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
