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

/* The material tangent C[3a+J][3b+L] = sum_k a_k d2x_k/dF_aJ dF_bL
   + sum_kl b_kl (dx_k/dF_aJ)(dx_l/dF_bL) of the invariants x = (I1, K2, I4, I5, J) from
   v = (F (9), a0 (3), a (5), b (25)) (fem.variations.tangent_ingredients), with f = F a0,
   g = C a0, B = F F^T:
     dI1 = 2 F           d2I1 = 2 d_ab d_JL
     dK2 = 4 F C         d2K2 = 4 (d_JL B_ab + F_aL F_bJ + d_ab C_JL)
     dI4 = 2 f (x) a0    d2I4 = 2 d_ab a0_J a0_L
     dI5 = 2 (f (x) g + F g (x) a0)
                         d2I5 = 2 (d_JL f_a f_b + f_a F_bJ a0_L + F_aL a0_J f_b
                                   + a0_J a0_L B_ab + d_ab (g_J a0_L + g_L a0_J))
     dJ = cof F          d2J = e_abc e_JLM F_cM */
static void lm_material_tangent(const double* v, double* C)
{
  const double* F = v;
  const double* a0 = v + 9;
  const double* ak = v + 12;
  const double* bkl = v + 17;
  double Cm[9], B[9], f[3], g[3], Fg[3], G[45], H[45];
  for (int r = 0; r < 3; ++r)
    for (int s = 0; s < 3; ++s)
    {
      Cm[3 * r + s] = F[r] * F[s] + F[3 + r] * F[3 + s] + F[6 + r] * F[6 + s];
      B[3 * r + s] = F[3 * r] * F[3 * s] + F[3 * r + 1] * F[3 * s + 1]
                     + F[3 * r + 2] * F[3 * s + 2];
    }
  for (int r = 0; r < 3; ++r)
  {
    f[r] = F[3 * r] * a0[0] + F[3 * r + 1] * a0[1] + F[3 * r + 2] * a0[2];
    g[r] = Cm[3 * r] * a0[0] + Cm[3 * r + 1] * a0[1] + Cm[3 * r + 2] * a0[2];
  }
  for (int r = 0; r < 3; ++r)
    Fg[r] = F[3 * r] * g[0] + F[3 * r + 1] * g[1] + F[3 * r + 2] * g[2];
  for (int a = 0; a < 3; ++a)
    for (int J = 0; J < 3; ++J)
    {
      const int aJ = 3 * a + J;
      const int a1 = (a + 1) % 3, a2 = (a + 2) % 3, J1 = (J + 1) % 3, J2 = (J + 2) % 3;
      G[aJ] = 2.0 * F[aJ];
      G[9 + aJ] = 4.0 * (F[3 * a] * Cm[J] + F[3 * a + 1] * Cm[3 + J] + F[3 * a + 2] * Cm[6 + J]);
      G[18 + aJ] = 2.0 * f[a] * a0[J];
      G[27 + aJ] = 2.0 * (f[a] * g[J] + Fg[a] * a0[J]);
      G[36 + aJ] = F[3 * a1 + J1] * F[3 * a2 + J2] - F[3 * a1 + J2] * F[3 * a2 + J1];
    }
  /* H_k = sum_l b_kl G_l, then C = sum_k G_k (x) H_k */
  for (int k = 0; k < 5; ++k)
    for (int e = 0; e < 9; ++e)
      H[9 * k + e] = bkl[5 * k] * G[e] + bkl[5 * k + 1] * G[9 + e] + bkl[5 * k + 2] * G[18 + e]
                     + bkl[5 * k + 3] * G[27 + e] + bkl[5 * k + 4] * G[36 + e];
  for (int e = 0; e < 9; ++e)
    for (int h = 0; h < 9; ++h)
      C[9 * e + h] = G[e] * H[h] + G[9 + e] * H[9 + h] + G[18 + e] * H[18 + h]
                     + G[27 + e] * H[27 + h] + G[36 + e] * H[36 + h];
  /* the a_k d2x_k terms, grouped: d_JL X_ab + d_ab Y_JL + U_aL F_bJ + F_aL V_Jb
     + Z_JL B_ab, and the d2J entries */
  const double c0 = 2.0 * ak[0], c1 = 4.0 * ak[1], c2 = 2.0 * ak[2], c3 = 2.0 * ak[3];
  double X[9], Y[9], U[9], V[9], Z[9];
  for (int r = 0; r < 3; ++r)
    for (int s = 0; s < 3; ++s)
    {
      X[3 * r + s] = (r == s ? c0 : 0.0) + c1 * B[3 * r + s] + c3 * f[r] * f[s];
      Y[3 * r + s] = c1 * Cm[3 * r + s] + c2 * a0[r] * a0[s]
                     + c3 * (g[r] * a0[s] + g[s] * a0[r]);
      U[3 * r + s] = c1 * F[3 * r + s] + c3 * f[r] * a0[s];  /* U_aL */
      V[3 * r + s] = c3 * a0[r] * f[s];                      /* V_Jb */
      Z[3 * r + s] = c3 * a0[r] * a0[s];                     /* Z_JL */
    }
  for (int a = 0; a < 3; ++a)
    for (int J = 0; J < 3; ++J)
    {
      double* row = C + 9 * (3 * a + J);
      for (int b = 0; b < 3; ++b)
      {
        const double bab = B[3 * a + b];
        const double fbj = F[3 * b + J], vjb = V[3 * J + b];
        for (int L = 0; L < 3; ++L)
          row[3 * b + L] += U[3 * a + L] * fbj + F[3 * a + L] * vjb + Z[3 * J + L] * bab;
        row[3 * b + J] += X[3 * a + b];
      }
      for (int L = 0; L < 3; ++L)
        row[3 * a + L] += Y[3 * J + L];
    }
  const double j4 = ak[4];
  for (int a = 0; a < 3; ++a)
  {
    const int b = (a + 1) % 3, c = (a + 2) % 3; /* (a, b, c) cyclic */
    for (int J = 0; J < 3; ++J)
    {
      const int L = (J + 1) % 3, M = (J + 2) % 3;
      /* e_abc e_JLM F_cM for the four sign combinations of (a, b) and (J, L) */
      const double h = j4 * F[3 * c + M];
      C[9 * (3 * a + J) + 3 * b + L] += h;
      C[9 * (3 * b + J) + 3 * a + L] -= h;
      C[9 * (3 * a + L) + 3 * b + J] -= h;
      C[9 * (3 * b + L) + 3 * a + J] += h;
    }
  }
}

/* The split tangent's part (fem.matrix_assembly.SplitKernels): the expression kernel gives
   at each of the nq points 52 values: tangent_ingredients (42), K = J^-1 (9, K[M][J]),
   |det J|. With the physical gradients P_iJ = sum_M D_iM K_MJ of the displacement basis,
   added into the element matrix's displacement block (rows and columns 3 i + a, i < nu):
   sum_q w_q |det J| P_iJ C_aJbL P_jL, the sum over L first (T_aJ,jb), then each row
   3 i + a gets sum_J P_iJ T_aJ,. */
#define LM_NV 52
typedef struct
{
  uintptr_t kernel;
  const double* coeffs;
  int32_t cstride;
  const double* consts;
  int32_t nq;
  int32_t nu;
  const double* tab;      /* tab[(q nu + i) 3 + M]: reference derivative M of basis i */
  const double* weights;  /* the quadrature weights */
  double* work;           /* LM_NV nq + 81 + 3 nu + 27 nu doubles */
} lm_split_t;

static void lm_split_add(const lm_split_t* sp, int32_t i, const double* cd, int32_t nd,
                         double* Ae)
{
  const int32_t nq = sp->nq, nu = sp->nu, n3 = 3 * nu;
  double* E = sp->work;
  double* C = E + LM_NV * nq;
  double* P = C + 81;
  double* T = P + n3;
  memset(E, 0, sizeof(double) * LM_NV * nq);
  ((lm_kernel_t)sp->kernel)(E, sp->coeffs + (int64_t)i * sp->cstride, sp->consts, cd, NULL,
                            NULL, NULL);
  for (int32_t q = 0; q < nq; ++q)
  {
    const double* v = E + LM_NV * q;
    const double* K = v + 42;
    const double s = sp->weights[q] * v[51];
    lm_material_tangent(v, C);
    const double* D = sp->tab + (int64_t)q * n3;
    for (int32_t j = 0; j < nu; ++j)
      for (int32_t J = 0; J < 3; ++J)
        P[3 * j + J] = D[3 * j] * K[J] + D[3 * j + 1] * K[3 + J] + D[3 * j + 2] * K[6 + J];
    for (int32_t aJ = 0; aJ < 9; ++aJ)
    {
      double* t = T + aJ * n3;
      for (int32_t b = 0; b < 3; ++b)
      {
        const double c0 = s * C[9 * aJ + 3 * b], c1 = s * C[9 * aJ + 3 * b + 1],
                     c2 = s * C[9 * aJ + 3 * b + 2];
        for (int32_t j = 0; j < nu; ++j)
          t[3 * j + b] = c0 * P[3 * j] + c1 * P[3 * j + 1] + c2 * P[3 * j + 2];
      }
    }
    for (int32_t r = 0; r < nu; ++r)
      for (int32_t a = 0; a < 3; ++a)
      {
        double* row = Ae + (int64_t)(3 * r + a) * nd;
        const double p0 = P[3 * r], p1 = P[3 * r + 1], p2 = P[3 * r + 2];
        const double* t0 = T + (3 * a) * n3;
        const double* t1 = t0 + n3;
        const double* t2 = t1 + n3;
        for (int32_t c = 0; c < n3; ++c)
          row[c] += p0 * t0[c] + p1 * t1[c] + p2 * t2[c];
      }
  }
}

/* Cell i (mesh cell c): its element matrix Ae (nd x nd, nd = nnodes bs) from the kernel
   (kernel 0: none) and the split part (sp NULL: none), added into the CSR values at
   indptr[row] + offsets[i][a][b] (255: not added). */
static void lm_cell(lm_kernel_t k, int32_t i, int64_t c, const double* coeffs,
                    int32_t cstride, const double* consts, const double* x,
                    const int32_t* xdofs, int32_t nx, const int32_t* dofmap, int32_t nnodes,
                    int32_t bs, const int64_t* indptr, const uint8_t* offsets, double* data,
                    double* Ae, double* cd, const lm_split_t* sp)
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
  if (k)
    k(Ae, coeffs + (int64_t)i * cstride, consts, cd, NULL, NULL, NULL);
  if (sp)
    lm_split_add(sp, i, cd, nd, Ae);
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
                 const int64_t* indptr, const uint8_t* offsets, double* data,
                 const lm_split_t* sp)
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
            indptr, offsets, data, Ae, cd, sp);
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
                 const uint8_t* soffsets, double* sdata, int32_t* status,
                 const lm_split_t* sp)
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
            indptr, offsets, data, Ae, cd, sp);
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
typedef struct
{
  uintptr_t kernel;
  const double* coeffs;
  int32_t cstride;
  const double* consts;
  int32_t nq;
  int32_t nu;
  const double* tab;
  const double* weights;
  double* work;
} lm_split_t;
int lm_add_cells(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data,
                 const lm_split_t* sp);
int lm_add_cells_condensed(uintptr_t kernel, int32_t ncells, const int32_t* cells,
                 const double* coeffs, int32_t cstride, const double* consts,
                 const double* x, const int32_t* xdofs, int32_t nx,
                 const int32_t* dofmap, int32_t nnodes, int32_t bs,
                 const int64_t* indptr, const uint8_t* offsets, double* data,
                 int32_t ep, int32_t eq, const int32_t* srows, const int64_t* sindptr,
                 const uint8_t* soffsets, double* sdata, int32_t* status,
                 const lm_split_t* sp);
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
    per source and compiler arguments into :func:`cache_dir` and loaded from there
    (:func:`compiled_module`)."""
    # -O3: the loops of lm_split_add vectorised (DOLFINx's kernels keep their own flags)
    args = [a for a in compile_args() if not a.startswith("-g")] + ["-O3"]
    return compiled_module("_lm_cell_loop", CELL_LOOP_SOURCE, CELL_LOOP_CDEF, args)


def compiled_module(prefix: str, source: str, cdef: str, args: list[str]):
    """The cffi module of C ``source`` with declarations ``cdef``, compiled with ``args``
    into :func:`cache_dir` as ``{prefix}_{hash of source, cdef and args}.so`` unless there,
    and loaded. Several processes may build it at once: each builds in a folder of its own
    and moves the shared library into place (an atomic rename)."""
    import importlib.util
    import sys
    import tempfile
    from pathlib import Path

    import cffi

    key = hashlib.sha1((source + cdef + " ".join(args)).encode()).hexdigest()[:16]
    name = f"{prefix}_{key}"
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.so"
    if not target.exists():
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(name, source, extra_compile_args=args)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            built = Path(ffi.compile(tmpdir=tmp))
            os.replace(built, target)
    spec = importlib.util.spec_from_file_location(name, target)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
