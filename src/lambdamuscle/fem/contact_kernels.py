"""Compiled per-point work of node-to-surface contact (:mod:`.contact`): one pass's closest
points, gaps, shares and pressures, its residual entries and its tangent entries, in C
built once through cffi (as the cell loop of :mod:`.jit`).

The C code does what the NumPy reference of :mod:`.contact` / :mod:`.contact_search` does,
point by point, in the same order of operations:

- the k nearest kept facet centres of each slave point (:class:`~.contact_search.FacetSearch`
  keeps K candidates; the k of smallest current distance, ties by the kept order);
- the closest point on each of those facets (:func:`~.contact_search.project`: the better
  of the clamped Newton step and the exact sweep along xi then eta, from the last
  projection on the same facet or the centre), the closest facet
  (:func:`~.contact_search.nearest_of`), the unit normal n, d = x_s - S and g_N = d . n;
- the slave's nodal normals, its share s (tangential offset and facing ramps), the raw
  pressure p = <lambda_N - eps g_N>, the pressure s p and the nodal force w A_s s p;
- the residual R_s += -f n, R_i += N_i f n (owned rows) and the tangent entries
  eps w A_s s B B^T, B = [n, -N_1 n, .., -N_4 n] with Dirichlet dofs zeroed, each found in
  the sorted extra pattern by bisection (entries outside it are counted, not added).

It is compiled with this package's compiler arguments (:func:`.jit.compile_args`) less the
floating-point reassociation (``-fassociative-math``, ``-freciprocal-math``,
``-fno-signed-zeros``) and with ``-ffp-contract=off`` (no fused multiply-add): each operation
is then rounded as NumPy rounds it, so the two paths agree to the last bit or nearly
(tests/fem/test_contact_kernels.py). ``LAMBDAMUSCLE_CONTACT_KERNELS=0`` selects the NumPy
reference instead.
"""

from __future__ import annotations

import functools
import os

import numpy as np

ENV = "LAMBDAMUSCLE_CONTACT_KERNELS"

SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>

static inline double lm_clip(double v)
{
  return v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v);
}

static inline double lm_clip01(double v)
{
  return v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v);
}

static inline double lm_dot(const double* u, const double* v)
{
  return u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
}

/* Closest point of x on the bilinear facet X (4 x 3, cyclic) from (xi, eta): as
   contact_search.project (30 iterations at most, xtol 1e-13). Writes xi, eta, N (4),
   n (3), d (3); returns g = d . n. */
static double lm_project(const double* x, const double* X, double* pxi, double* peta,
                         double* N, double* n, double* d)
{
  double a[3], b[3], c[3], dd[3];
  for (int j = 0; j < 3; ++j)
  {
    const double X0 = X[j], X1 = X[3 + j], X2 = X[6 + j], X3 = X[9 + j];
    a[j] = 0.25 * (((X0 + X1) + X2) + X3);
    b[j] = 0.25 * (((-X0 + X1) + X2) - X3);
    c[j] = 0.25 * (((-X0 - X1) + X2) + X3);
    dd[j] = 0.25 * (((X0 - X1) + X2) - X3);
  }
  double xi = lm_clip(*pxi), eta = lm_clip(*peta);
  for (int it = 0; it < 30; ++it)
  {
    double Sx[3], Se[3], r[3], rn[3], rc[3], Sec[3];
    for (int j = 0; j < 3; ++j)
    {
      Sx[j] = b[j] + dd[j] * eta;
      Se[j] = c[j] + dd[j] * xi;
      r[j] = (((a[j] + b[j] * xi) + c[j] * eta) + dd[j] * (xi * eta)) - x[j];
    }
    const double g1 = lm_dot(r, Sx), g2 = lm_dot(r, Se);
    const double h11 = lm_dot(Sx, Sx), h22 = lm_dot(Se, Se);
    const double h12 = lm_dot(Sx, Se) + lm_dot(r, dd);
    double det = h11 * h22 - h12 * h12;
    const double tiny = 1e-14 * (h11 * h22 + 1e-300);
    det = fabs(det) > tiny ? det : tiny;
    double nxi = lm_clip(xi - (h22 * g1 - h12 * g2) / det);
    double neta = lm_clip(eta - (h11 * g2 - h12 * g1) / det);
    for (int j = 0; j < 3; ++j)
      rn[j] = (((a[j] + b[j] * nxi) + c[j] * neta) + dd[j] * (nxi * neta)) - x[j];
    const double cxi = lm_clip(xi - g1 / (h11 > 1e-300 ? h11 : 1e-300));
    for (int j = 0; j < 3; ++j)
    {
      rc[j] = r[j] + Sx[j] * (cxi - xi);
      Sec[j] = c[j] + dd[j] * cxi;
    }
    const double see = lm_dot(Sec, Sec);
    const double ceta = lm_clip(eta - lm_dot(rc, Sec) / (see > 1e-300 ? see : 1e-300));
    for (int j = 0; j < 3; ++j)
      rc[j] = rc[j] + Sec[j] * (ceta - eta);
    if (!(lm_dot(rn, rn) <= lm_dot(rc, rc)))
    {
      nxi = cxi;
      neta = ceta;
    }
    const double m1 = fabs(nxi - xi), m2 = fabs(neta - eta);
    const double moved = (m1 > m2 || m1 != m1) ? m1 : m2;
    xi = nxi;
    eta = neta;
    if (!(moved > 1e-13))
      break;
  }
  {
    const double ax[4] = {-1.0, 1.0, 1.0, -1.0}, ae[4] = {-1.0, -1.0, 1.0, 1.0};
    for (int i = 0; i < 4; ++i)
      N[i] = 0.25 * (1.0 + xi * ax[i]) * (1.0 + eta * ae[i]);
  }
  double S[3], u[3], v[3];
  for (int j = 0; j < 3; ++j)
  {
    S[j] = ((a[j] + b[j] * xi) + c[j] * eta) + dd[j] * (xi * eta);
    u[j] = b[j] + dd[j] * eta;
    v[j] = c[j] + dd[j] * xi;
  }
  n[0] = u[1] * v[2] - u[2] * v[1];
  n[1] = u[2] * v[0] - u[0] * v[2];
  n[2] = u[0] * v[1] - u[1] * v[0];
  double ln = sqrt((n[0] * n[0] + n[1] * n[1]) + n[2] * n[2]);
  if (ln < 1e-300)
  {
    /* a collapsed corner (triangle apex): the normal of the whole facet */
    double p[3], q[3], s[3], t[3];
    for (int j = 0; j < 3; ++j)
    {
      p[j] = X[6 + j] - X[j];
      q[j] = X[9 + j] - X[3 + j];
      s[j] = X[3 + j] - X[j];
      t[j] = X[6 + j] - X[j];
    }
    n[0] = (p[1] * q[2] - p[2] * q[1]) + (s[1] * t[2] - s[2] * t[1]);
    n[1] = (p[2] * q[0] - p[0] * q[2]) + (s[2] * t[0] - s[0] * t[2]);
    n[2] = (p[0] * q[1] - p[1] * q[0]) + (s[0] * t[1] - s[1] * t[0]);
    ln = sqrt((n[0] * n[0] + n[1] * n[1]) + n[2] * n[2]);
  }
  const double div = ln > 0.0 ? ln : 1.0;
  for (int j = 0; j < 3; ++j)
  {
    n[j] = n[j] / div;
    d[j] = x[j] - S[j];
  }
  *pxi = xi;
  *peta = eta;
  return lm_dot(d, n);
}

/* Unit area-weighted nodal normals (nn x 3) of facets (F x 4) over x, as
   contact_search.nodal_normals. */
void lm_nodal_normals(int64_t nf, const int64_t* facets, const double* x, int64_t nn,
                      double* out)
{
  memset(out, 0, sizeof(double) * 3 * nn);
  /* corner by corner over all facets, as the NumPy reference adds them */
  for (int k = 0; k < 4; ++k)
    for (int64_t f = 0; f < nf; ++f)
    {
      const int64_t* v = facets + 4 * f;
      int first = 1;
      for (int i = 0; i < k; ++i)
        if (v[i] == v[k])
          first = 0;
      if (!first)
        continue;
      const double* x0 = x + 3 * v[0];
      const double* x1 = x + 3 * v[1];
      const double* x2 = x + 3 * v[2];
      const double* x3 = x + 3 * v[3];
      double p[3], q[3];
      for (int j = 0; j < 3; ++j)
      {
        p[j] = x2[j] - x0[j];
        q[j] = x3[j] - x1[j];
      }
      double* o = out + 3 * v[k];
      o[0] += p[1] * q[2] - p[2] * q[1];
      o[1] += p[2] * q[0] - p[0] * q[2];
      o[2] += p[0] * q[1] - p[1] * q[0];
    }
  for (int64_t i = 0; i < nn; ++i)
  {
    double* o = out + 3 * i;
    const double ln = sqrt((o[0] * o[0] + o[1] * o[1]) + o[2] * o[2]);
    const double div = ln > 0.0 ? ln : 1.0;
    o[0] = o[0] / div;
    o[1] = o[1] / div;
    o[2] = o[2] / div;
  }
}

/* One pass of a contact pair (module docstring of contact_kernels.py). Per slave point p:
   f[p] (-1: projects onto nothing), N (4), n (3), g (inf where f = -1), share, raw
   pressure, pressure, force, flags (bit 0 near, bit 1 valid, bit 2 active). lastc, lastxi,
   lasteta (P x k): the warm-start record, read when warm (1) and rewritten. Returns 0, or
   -1 when k > 64. */
int lm_contact_pass(int64_t P, const double* xs, const double* ns, const double* xm,
                    const int64_t* mfacets, const double* centres, double reach,
                    int64_t K, const int64_t* kept, int64_t k, int32_t warm,
                    int64_t* lastc, double* lastxi, double* lasteta,
                    const uint8_t* shared, const double* lam, const double* area,
                    double eps, double weight, double tol, double radius, double ramp,
                    int64_t* f, double* N, double* n, double* g, double* share,
                    double* raw, double* pressure, double* force, uint8_t* flags)
{
  if (k > 64 || K > 256)
    return -1;
  double cd[256];
  int64_t order[256];
  double X[12];
  double cxi[64], ceta[64], cN[64 * 4], cn[64 * 3], cdd[64 * 3], cg[64], dist[64];
  for (int64_t p = 0; p < P; ++p)
  {
    const double* x = xs + 3 * p;
    const int64_t* kp = kept + K * p;
    /* the k nearest kept centres, ties by the kept order (a stable insertion sort) */
    for (int64_t j = 0; j < K; ++j)
    {
      const double* cc = centres + 3 * kp[j];
      const double e0 = cc[0] - x[0], e1 = cc[1] - x[1], e2 = cc[2] - x[2];
      const double dj = sqrt((e0 * e0 + e1 * e1) + e2 * e2);
      int64_t i = j;
      while (i > 0 && cd[i - 1] > dj)
      {
        cd[i] = cd[i - 1];
        order[i] = order[i - 1];
        --i;
      }
      cd[i] = dj;
      order[i] = j;
    }
    f[p] = -1;
    memset(N + 4 * p, 0, 4 * sizeof(double));
    memset(n + 3 * p, 0, 3 * sizeof(double));
    g[p] = INFINITY;
    share[p] = 0.0;
    raw[p] = 0.0;
    pressure[p] = 0.0;
    force[p] = 0.0;
    flags[p] = 0;
    int64_t* lc = lastc + k * p;
    double* lx = lastxi + k * p;
    double* le = lasteta + k * p;
    if (!(cd[0] <= reach))
    {
      if (warm)
        for (int64_t j = 0; j < k; ++j)
        {
          lc[j] = -1;
          lx[j] = 0.0;
          le[j] = 0.0;
        }
      continue;
    }
    double dmin = INFINITY;
    int nan = 0;
    for (int64_t j = 0; j < k; ++j)
    {
      const int64_t fac = kp[order[j]];
      const int64_t* v = mfacets + 4 * fac;
      for (int i = 0; i < 4; ++i)
        for (int c = 0; c < 3; ++c)
          X[3 * i + c] = xm[3 * v[i] + c];
      cxi[j] = 0.0;
      ceta[j] = 0.0;
      if (warm && lc[j] == fac)
      {
        cxi[j] = lx[j];
        ceta[j] = le[j];
      }
      cg[j] = lm_project(x, X, cxi + j, ceta + j, cN + 4 * j, cn + 3 * j, cdd + 3 * j);
      const double* dj = cdd + 3 * j;
      dist[j] = sqrt((dj[0] * dj[0] + dj[1] * dj[1]) + dj[2] * dj[2]);
      if (dist[j] != dist[j])
        nan = 1;
      else if (dist[j] < dmin)
        dmin = dist[j];
    }
    int64_t best = 0;
    if (!nan)
    {
      const double lim = dmin * (1.0 + 1e-10);
      for (int64_t j = 0; j < k; ++j)
        if (dist[j] <= lim)
        {
          best = j;
          break;
        }
    }
    if (warm)
      for (int64_t j = 0; j < k; ++j)
      {
        lc[j] = kp[order[j]];
        lx[j] = cxi[j];
        le[j] = ceta[j];
      }
    f[p] = kp[order[best]];
    double* Np = N + 4 * p;
    double* np_ = n + 3 * p;
    for (int i = 0; i < 4; ++i)
      Np[i] = cN[4 * best + i];
    for (int c = 0; c < 3; ++c)
      np_[c] = cn[3 * best + c];
    const double* dp = cdd + 3 * best;
    const double gp = cg[best];
    g[p] = gp;
    /* the share: on the master surface (tangential offset tol .. 2 tol) and facing it */
    double t[3];
    for (int c = 0; c < 3; ++c)
      t[c] = dp[c] - gp * np_[c];
    const double tang = sqrt((t[0] * t[0] + t[1] * t[1]) + t[2] * t[2]);
    const double cs = lm_dot(ns + 3 * p, np_);
    double s = lm_clip01(2.0 - tang / (tol > 1e-300 ? tol : 1e-300)) *
               lm_clip01(-cs / ramp) * (fabs(gp) <= radius ? 1.0 : 0.0);
    if (shared[p])
      s = 0.0;
    uint8_t fl = 1;
    share[p] = s;
    if (s > 0.0)
    {
      fl |= 2;
      const double q = lam[p] - eps * gp;
      const double rp = q > 0.0 ? q : (q == q ? 0.0 : q);
      raw[p] = rp;
      if (rp > 0.0)
        fl |= 4;
      pressure[p] = rp * s;
      force[p] = (pressure[p] * weight) * area[p];
    }
    flags[p] = fl;
  }
  return 0;
}

/* The residual of a pass: R_s += -f n, R_i += N_i f n over the active points (flags bit
   2), rows [r0, r1) of b (local index row - r0). */
void lm_contact_residual(int64_t P, const uint8_t* flags, const double* force,
                         const double* n, const double* N, const int64_t* f,
                         const int64_t* sdofs, const int64_t* mdofs, const int64_t* mfacets,
                         int64_t r0, int64_t r1, double* b)
{
  for (int64_t p = 0; p < P; ++p)
  {
    if (!(flags[p] & 4))
      continue;
    double fn[3];
    for (int c = 0; c < 3; ++c)
      fn[c] = force[p] * n[3 * p + c];
    for (int c = 0; c < 3; ++c)
    {
      const int64_t row = sdofs[3 * p + c];
      if (row >= r0 && row < r1)
        b[row - r0] += -fn[c];
    }
    const int64_t* v = mfacets + 4 * f[p];
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 3; ++c)
      {
        const int64_t row = mdofs[3 * v[i] + c];
        if (row >= r0 && row < r1)
          b[row - r0] += N[4 * p + i] * fn[c];
      }
  }
}

/* The tangent entries of a pass: eps w A_s s B B^T over the active points, B = [n,
   -N_1 n, .., -N_4 n] zero at Dirichlet dofs (sbc, mbc), rows in [r0, r1), nonzero
   entries only, each added at its place in the extra pattern: the entries of owned row r
   are cols[rowptr[r - r0] .. rowptr[r - r0 + 1]), sorted (bisection); returns the entries
   not found. */
int64_t lm_contact_tangent(int64_t P, const uint8_t* flags, const double* share,
                           const double* area, double eps, double weight, const double* n,
                           const double* N, const int64_t* f, const int64_t* sdofs,
                           const int64_t* mdofs, const int64_t* mfacets, const uint8_t* sbc,
                           const uint8_t* mbc, int64_t r0, int64_t r1, const int64_t* rowptr,
                           const int64_t* cols, double* out)
{
  int64_t dropped = 0;
  for (int64_t p = 0; p < P; ++p)
  {
    if (!(flags[p] & 4))
      continue;
    double B[15];
    int64_t dofs[15];
    const double* np_ = n + 3 * p;
    const int64_t* v = mfacets + 4 * f[p];
    for (int c = 0; c < 3; ++c)
    {
      B[c] = np_[c];
      dofs[c] = sdofs[3 * p + c];
      if (sbc[3 * p + c])
        B[c] = 0.0;
    }
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 3; ++c)
      {
        const int e = 3 + 3 * i + c;
        B[e] = -N[4 * p + i] * np_[c];
        dofs[e] = mdofs[3 * v[i] + c];
        if (mbc[3 * v[i] + c])
          B[e] = 0.0;
      }
    const double coef = ((eps * weight) * area[p]) * share[p];
    for (int r = 0; r < 15; ++r)
    {
      const int64_t row = dofs[r];
      if (row < r0 || row >= r1)
        continue;
      const double cr = coef * B[r];
      const int64_t first = rowptr[row - r0], last = rowptr[row - r0 + 1];
      for (int c = 0; c < 15; ++c)
      {
        const double val = cr * B[c];
        if (val == 0.0)
          continue;
        const int64_t col = dofs[c];
        int64_t lo = first, hi = last;
        while (lo < hi)
        {
          const int64_t mid = lo + (hi - lo) / 2;
          if (cols[mid] < col)
            lo = mid + 1;
          else
            hi = mid;
        }
        if (lo < last && cols[lo] == col)
          out[lo] += val;
        else
          ++dropped;
      }
    }
  }
  return dropped;
}

/* Facet centres (F x 3: the mean of the four nodes, summed in order) over x; returns the
   largest centre-node distance (contact_search.facet_reach). */
double lm_facet_centres(int64_t nf, const int64_t* facets, const double* x, double* centres)
{
  double reach = 0.0;
  int nan = 0;
  for (int64_t f = 0; f < nf; ++f)
  {
    const int64_t* v = facets + 4 * f;
    double* c = centres + 3 * f;
    for (int j = 0; j < 3; ++j)
      c[j] = (((x[3 * v[0] + j] + x[3 * v[1] + j]) + x[3 * v[2] + j]) + x[3 * v[3] + j]) / 4.0;
    for (int i = 0; i < 4; ++i)
    {
      const double e0 = x[3 * v[i]] - c[0], e1 = x[3 * v[i] + 1] - c[1];
      const double e2 = x[3 * v[i] + 2] - c[2];
      const double r = sqrt((e0 * e0 + e1 * e1) + e2 * e2);
      if (r != r)
        nan = 1;
      else if (r > reach)
        reach = r;
    }
  }
  return nan ? NAN : reach;
}
"""

CDEF = """
void lm_nodal_normals(int64_t nf, const int64_t* facets, const double* x, int64_t nn,
                      double* out);
int lm_contact_pass(int64_t P, const double* xs, const double* ns, const double* xm,
                    const int64_t* mfacets, const double* centres, double reach,
                    int64_t K, const int64_t* kept, int64_t k, int32_t warm,
                    int64_t* lastc, double* lastxi, double* lasteta,
                    const uint8_t* shared, const double* lam, const double* area,
                    double eps, double weight, double tol, double radius, double ramp,
                    int64_t* f, double* N, double* n, double* g, double* share,
                    double* raw, double* pressure, double* force, uint8_t* flags);
void lm_contact_residual(int64_t P, const uint8_t* flags, const double* force,
                         const double* n, const double* N, const int64_t* f,
                         const int64_t* sdofs, const int64_t* mdofs, const int64_t* mfacets,
                         int64_t r0, int64_t r1, double* b);
int64_t lm_contact_tangent(int64_t P, const uint8_t* flags, const double* share,
                           const double* area, double eps, double weight, const double* n,
                           const double* N, const int64_t* f, const int64_t* sdofs,
                           const int64_t* mdofs, const int64_t* mfacets, const uint8_t* sbc,
                           const uint8_t* mbc, int64_t r0, int64_t r1, const int64_t* rowptr,
                           const int64_t* cols, double* out);
double lm_facet_centres(int64_t nf, const int64_t* facets, const double* x, double* centres);
"""

#: compiler arguments left out: they let the compiler reorder or fuse operations
_REORDERING = ("-fassociative-math", "-freciprocal-math", "-fno-signed-zeros", "-ffast-math",
               "-Ofast")


def enabled() -> bool:
    """Whether the compiled kernels are used (``LAMBDAMUSCLE_CONTACT_KERNELS``, default on;
    ``0``, ``off`` or ``no``: the NumPy reference)."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "off", "no")


def compile_arguments() -> list[str]:
    """The package's compile arguments without reassociation, and without FMA contraction."""
    from lambdamuscle.fem.jit import compile_args

    args = [a for a in compile_args() if not a.startswith("-g") and a not in _REORDERING]
    return args + ["-ffp-contract=off"]


@functools.cache
def kernels():
    """The compiled module (``.lib``, ``.ffi``), built once per source and compiler
    arguments into :func:`.jit.cache_dir` (:func:`.jit.compiled_module`)."""
    from lambdamuscle.fem.jit import compiled_module

    return compiled_module("_lm_contact", SOURCE, CDEF, compile_arguments())


_CTYPES = {np.dtype(np.float64): "double[]", np.dtype(np.int64): "int64_t[]",
           np.dtype(np.uint8): "uint8_t[]"}


def ptr(ffi, a: np.ndarray):
    """A C array over the data of the C-contiguous array ``a`` (float64, int64 or uint8;
    the array must outlive the call it is passed to)."""
    kind = _CTYPES.get(a.dtype)
    if kind is None or not a.flags.c_contiguous:
        raise TypeError(f"contact kernels: need a C-contiguous float64/int64/uint8 array, got "
                        f"{a.dtype} (contiguous: {a.flags.c_contiguous})")
    return ffi.from_buffer(kind, a, require_writable=False)


def facet_centres(facets: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """(centres (F, 3), :func:`~.contact_search.facet_reach`) of facets (F, 4) int64 over
    x (n, 3): x[facets].mean(axis=1) and the largest centre-node distance."""
    mod = kernels()
    out = np.empty((len(facets), 3))
    reach = mod.lib.lm_facet_centres(len(facets), ptr(mod.ffi, facets), ptr(mod.ffi, x),
                                     ptr(mod.ffi, out))
    return out, float(reach)


def nodal_normals(facets: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:func:`~.contact_search.nodal_normals` of facets (F, 4) int64 over x (n, 3)."""
    mod = kernels()
    out = np.empty_like(x)
    mod.lib.lm_nodal_normals(len(facets), ptr(mod.ffi, facets), ptr(mod.ffi, x), len(x),
                             ptr(mod.ffi, out))
    return out


__all__ = ["ENV", "compile_arguments", "enabled", "facet_centres", "kernels", "nodal_normals",
           "ptr"]
