"""The geodesic terms as native code: one C call for R, R_x, R_p and G at every point.

On the Chebyshev default's dozen or two nodes a linearisation is not arithmetic but
numpy's fixed cost per call: the generated metric jet (one call per statement, 70-360
of them) and the ~25 contractions of :func:`lagrangian.covariant_jacobians`, about 2 us
each whatever the size, 0.2-0.3 ms a linearisation (issue 10).  Here the generated
metric's table (:func:`codegen._native_table`: the same common subexpressions, printed
by sympy's C99 printer) and a fixed driver that gathers G = k A + B and its jet from it
and forms

    R_l    = G_lj a_j + b_l,   b_l = d_m g_lj p_j p_m - 1/2 d_l g_jm p_j p_m   (eq. 10)
    R_p,lj = d_m g_lj p_m + d_j g_lm p_m - d_l g_jm p_m
    R_x,lm = d_m d_k g_lj p_j p_k + d_m g_lj a_j - 1/2 d_l d_m g_ij p_i p_j

point by point (the same sums as :func:`lagrangian.covariant_jacobians`, derivative axes
over the metric's ``active`` states) are compiled once by the system's C compiler into a
shared library and called through ctypes.  In the projector form G = k Q + P the table is
the covectors' jet and the driver repeats the sums of :func:`projector.geodesic_terms`
(points first), the m x m inverse of F_c^T F_c by Gauss-Jordan with partial pivoting.

The library lives in the compile cache's folder (``native/``), named by the SHA-256 of
its C text, the compiler and its flags, with the SHA-256 of the library's bytes beside it:
a library that fails that check (a torn or altered file) is rebuilt, never loaded.  No
compiler, a failing or slow build (:data:`BUILD_TIMEOUT`), a table too large
(:data:`MAX_TABLE`), or ``MSKETCH_NATIVE=0`` in the environment: the numpy path serves,
with the same numbers to rounding.  The C text holds nothing of the problem file but
numbers and the functions of the expression language (:mod:`expressions`), printed by
sympy: no user text reaches the compiler.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.factors import DenseLU

#: Environment variable: ``0`` keeps every model on the numpy path.
NATIVE_ENV = "MSKETCH_NATIVE"
#: Compiler flags (no -ffast-math: IEEE arithmetic, as numpy's).
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c99")
#: Seconds a build may take before the numpy path is used instead.
BUILD_TIMEOUT = 120.0
#: Largest table (its C text, characters) compiled: beyond, the compiler's time and memory
#: outgrow what a solve saves (the shipped problems' tables: 0.15-13 kB).
MAX_TABLE = 500_000

_HEADER = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#ifndef M_E
#define M_E 2.71828182845904523536
#endif

%(table)s
"""

_CHEBYSHEV_BODY = r"""
/* The Chebyshev grid's Jacobian dR_i/dv_j = D_ij R_p,i + D2_ij G_i + delta_ij (R_x,i -
   shift G_i) (geodesic.ChebyshevGrid.factorise), M interior nodes of n states, written in
   column-major order for LAPACK's getrf. */
int ms_chebyshev_jacobian(int M, int n, const double *D, const double *D2, const double *Rx,
                          const double *Rp, const double *G, double shift, double *J)
{
    const int64_t size = (int64_t)M * n;
    for (int j = 0; j < M; j++)
        for (int b = 0; b < n; b++) {
            double *column = J + (j * n + b) * size;
            for (int i = 0; i < M; i++) {
                const double d = D[i * M + j], d2 = D2[i * M + j];
                const double *rp = Rp + (i * n) * n + b, *g = G + (i * n) * n + b;
                double *out = column + i * n;
                for (int a = 0; a < n; a++) out[a] = d * rp[a * n] + d2 * g[a * n];
                if (i == j) {
                    const double *rx = Rx + (i * n) * n + b;
                    for (int a = 0; a < n; a++) out[a] += rx[a * n] - shift * g[a * n];
                }
            }
        }
    return 0;
}
"""
_CHEBYSHEV = "\n#include <stdint.h>\n" + _CHEBYSHEV_BODY

#: A table library's Newton matrix in the same call as its terms: the Chebyshev Jacobian
#: assembled from the blocks just computed and factorised by LAPACK's getrf, called through
#: the pointer scipy exports (:func:`_lapack`), so that no block leaves C in between.
_CHEBYSHEV_LU = _CHEBYSHEV_BODY + r"""
typedef void (*ms_getrf)(int *m, int *n, double *a, int *lda, int *ipiv, int *info);
typedef void (*ms_getrs)(char *trans, int *n, int *nrhs, double *a, int *lda, int *ipiv,
                         double *b, int *ldb, int *info);
typedef void (*ms_gemm)(char *ta, char *tb, int *m, int *n, int *k, double *alpha, double *a,
                        int *lda, double *b, int *ldb, double *beta, double *c, int *ldc);
typedef double (*ms_dot)(int *n, double *x, int *incx, double *y, int *incy);

/* The interior nodes' v_t and v_tt (pa: M rows of v_t, then M of v_tt) of the curve
   [start; x; goal] (x the M interior nodes, ends = start, goal): the stacked interior rows of
   D and D^2 (2M x (M + 2), row-major) times the curve, by BLAS's gemm in the arguments
   numpy's matmul passes it (row-major C = A B is column-major C^T = B^T A^T): the same
   numbers as geodesic.ChebyshevGrid.nodes. */
static void chebyshev_nodes(int M, int n, const double *rows, const double *ends,
                            const double *x, double *curve, double *pa, ms_gemm gemm)
{
    int m = n, cols = 2 * M, inner = M + 2;
    double one = 1.0, zero = 0.0;
    char plain = 'N';
    memcpy(curve, ends, sizeof(double) * n);
    memcpy(curve + n, x, sizeof(double) * M * n);
    memcpy(curve + (M + 1) * n, ends + n, sizeof(double) * n);
    gemm(&plain, &plain, &m, &cols, &inner, &one, curve, &m, (double *)rows, &inner, &zero,
         pa, &m);
}

/* What Newton asks of a fused step besides its factors (steady.newton): |R|_2^2 by BLAS's
   dot (numpy's R @ R) and |step|_inf (NaN where a component is), in scalars[0], [1]. */
static void step_sizes(int size, const double *R, const double *step, int solved,
                       ms_dot dot, double *scalars)
{
    int one = 1;
    double largest = 0.0;
    scalars[0] = dot(&size, (double *)R, &one, (double *)R, &one);
    for (int i = 0; i < size && solved; i++) {
        const double s = fabs(step[i]);
        if (isnan(s)) { largest = s; break; }
        if (s > largest) largest = s;
    }
    scalars[1] = solved ? largest : NAN;
}

/* J of the blocks (ms_chebyshev_jacobian), factorised in place with 0-based pivots (scipy's
   convention), and Newton's step -J^-1 R solved with those factors by LAPACK's getrs (the
   routine scipy's dgetrs wraps: the same numbers as solving afterwards), with its sizes
   (step_sizes); -1 where J is not finite, else getrf's info. */
static int chebyshev_lu(int M, int n, const double *D, const double *D2, const double *Rx,
                        const double *Rp, const double *G, double shift, double *J, int *piv,
                        ms_getrf getrf, const double *R, double *step, ms_getrs getrs,
                        ms_dot dot, double *scalars)
{
    int size = M * n, info = 0, one = 1, solved = 0;
    char plain = 'N';
    ms_chebyshev_jacobian(M, n, D, D2, Rx, Rp, G, shift, J);
    for (int64_t i = 0; i < (int64_t)size * size; i++)
        if (!isfinite(J[i])) return -1;
    getrf(&size, &size, J, &size, piv, &info);
    if (info == 0) {
        for (int i = 0; i < size; i++) step[i] = -R[i];
        getrs(&plain, &size, &one, J, &size, piv, step, &size, &solved);
    }
    for (int i = 0; i < size; i++) piv[i] -= 1;
    step_sizes(size, R, step, info == 0, dot, scalars);
    return info;
}
"""

_METRIC = _CHEBYSHEV_LU + r"""
/* The jet of G = k A + B at one point from the table u: w_e = k u[kA_e] + u[B_e], then the
   gathers (G: n n, dG: r n n, ddG: r r n n). */
static void jet(int n, int r, int ne, const int64_t *kA, const int64_t *Bi, const int64_t *iG,
                const int64_t *idG, const int64_t *iddG, double k, const double *u, double *w,
                double *G, double *dG, double *ddG, int second)
{
    for (int e = 0; e < ne; e++) w[e] = k * u[kA[e]] + u[Bi[e]];
    for (int e = 0; e < n * n; e++) G[e] = w[iG[e]];
    for (int e = 0; e < r * n * n; e++) dG[e] = w[idG[e]];
    if (second)
        for (int e = 0; e < r * r * n * n; e++) ddG[e] = w[iddG[e]];
}

/* b (eq. 10) and dGp[m][l] = sum_j d_m g_lj p_j at one point. */
static void force(int n, int r, const int64_t *act, const double *dG, const double *p,
                  double *dGp, double *b)
{
    for (int m = 0; m < r; m++)
        for (int l = 0; l < n; l++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += dG[(m * n + l) * n + j] * p[j];
            dGp[m * n + l] = s;
        }
    for (int l = 0; l < n; l++) {
        double s = 0.0;
        for (int m = 0; m < r; m++) s += dGp[m * n + l] * p[act[m]];
        b[l] = s;
    }
    for (int m = 0; m < r; m++) {
        double s = 0.0;
        for (int j = 0; j < n; j++) s += dGp[m * n + j] * p[j];
        b[act[m]] -= 0.5 * s;
    }
}

/* G and b at M points (the Lagrangian's split). */
int ms_split(int M, int n, int r, int nu, int ne, const int64_t *act, const int64_t *kA,
             const int64_t *Bi, const int64_t *iG, const int64_t *idG, double k, const double *x,
             const double *p, double *G, double *b, double *work)
{
    double *u = work, *w = u + nu, *dG = w + ne, *dGp = dG + r * n * n;
    for (int i = 0; i < M; i++) {
        table(x + i * n, u);
        jet(n, r, ne, kA, Bi, iG, idG, 0, k, u, w, G + i * n * n, dG, 0, 0);
        force(n, r, act, dG, p + i * n, dGp, b + i * n);
    }
    return 0;
}

/* R, R_x, R_p, G and (d_m G) p at M points (the Lagrangian's linearise; the last for an
   obstacle barrier's factor, lagrangian.barrier_terms). */
int ms_linearise(int M, int n, int r, int nu, int ne, const int64_t *act, const int64_t *kA,
                 const int64_t *Bi, const int64_t *iG, const int64_t *idG, const int64_t *iddG,
                 double k, const double *x, const double *p, const double *a, double *R,
                 double *Rx, double *Rp, double *G, double *dGpout, double *work)
{
    double *u = work, *w = u + nu, *dG = w + ne, *ddG = dG + r * n * n;
    double *dGp = ddG + r * r * n * n, *b = dGp + r * n;
    for (int i = 0; i < M; i++) {
        const double *pi = p + i * n, *ai = a + i * n;
        double *Gi = G + i * n * n, *Rxi = Rx + i * n * n, *Rpi = Rp + i * n * n;
        table(x + i * n, u);
        jet(n, r, ne, kA, Bi, iG, idG, iddG, k, u, w, Gi, dG, ddG, 1);
        force(n, r, act, dG, pi, dGp, b);
        memcpy(dGpout + i * r * n, dGp, sizeof(double) * r * n);
        for (int l = 0; l < n; l++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += Gi[l * n + j] * ai[j];
            R[i * n + l] = s + b[l];
        }
        /* R_p[l][j] = sum_m p_m d_m g_lj + dGp[m][l] in column act[m] - dGp[m][j] in row act[m] */
        for (int e = 0; e < n * n; e++) {
            double s = 0.0;
            for (int m = 0; m < r; m++) s += pi[act[m]] * dG[m * n * n + e];
            Rpi[e] = s;
        }
        for (int m = 0; m < r; m++)
            for (int l = 0; l < n; l++) {
                Rpi[l * n + act[m]] += dGp[m * n + l];
                Rpi[act[m] * n + l] -= dGp[m * n + l];
            }
        /* R_x[l][act[m]] = sum_kj p_k d_k d_m g_lj p_j + sum_j d_m g_lj a_j,
           R_x[act[q]][act[m]] -= 1/2 sum_ij d_m d_q g_ij p_i p_j */
        memset(Rxi, 0, sizeof(double) * n * n);
        for (int m = 0; m < r; m++)
            for (int l = 0; l < n; l++) {
                double s = 0.0;
                for (int j = 0; j < n; j++) {
                    double e = 0.0;
                    for (int q = 0; q < r; q++)
                        e += pi[act[q]] * ddG[((q * r + m) * n + l) * n + j];
                    s += e * pi[j] + dG[(m * n + l) * n + j] * ai[j];
                }
                Rxi[l * n + act[m]] = s;
            }
        for (int m = 0; m < r; m++)
            for (int q = 0; q < r; q++) {
                double h = 0.0;
                const double *d = ddG + (m * r + q) * n * n;
                for (int i2 = 0; i2 < n; i2++)
                    for (int j = 0; j < n; j++) h += d[i2 * n + j] * pi[i2] * pi[j];
                Rxi[act[q] * n + act[m]] -= 0.5 * h;
            }
    }
    return 0;
}

/* ms_linearise, the Chebyshev grid's Newton matrix of its blocks factorised and Newton's
   step (chebyshev_lu): one call a Newton step. */
int ms_linearise_lu(int M, int n, int r, int nu, int ne, const int64_t *act, const int64_t *kA,
                    const int64_t *Bi, const int64_t *iG, const int64_t *idG,
                    const int64_t *iddG, double k, const double *x, double *p,
                    double *a, double *R, double *Rx, double *Rp, double *G,
                    double *dGpout, double *work, const double *D, const double *D2,
                    double shift, double *J, int *piv, ms_getrf getrf, double *step,
                    ms_getrs getrs, ms_dot dot, const double *rows, const double *ends,
                    double *curve, ms_gemm gemm, double *scalars)
{
    chebyshev_nodes(M, n, rows, ends, x, curve, p, gemm);
    ms_linearise(M, n, r, nu, ne, act, kA, Bi, iG, idG, iddG, k, x, p, a, R, Rx, Rp, G, dGpout,
                 work);
    return chebyshev_lu(M, n, D, D2, Rx, Rp, G, shift, J, piv, getrf, R, step, getrs, dot,
                        scalars);
}

/* R = G a + b alone at the interior nodes of the curve [start; x; goal] (chebyshev_nodes):
   the residual of a chord step, a line search or the tangent predictor (at k = 0), with
   ms_linearise's sums. */
int ms_residual_nodes(int M, int n, int r, int nu, int ne, const int64_t *act,
                      const int64_t *kA, const int64_t *Bi, const int64_t *iG,
                      const int64_t *idG, const int64_t *iddG, double k, const double *x,
                      double *p, double *a, double *R, double *G, double *work,
                      const double *rows, const double *ends, double *curve, ms_gemm gemm)
{
    double *u = work, *w = u + nu, *dG = w + ne, *dGp = dG + r * n * n, *b = dGp + r * n;
    (void)iddG;
    chebyshev_nodes(M, n, rows, ends, x, curve, p, gemm);
    for (int i = 0; i < M; i++) {
        const double *ai = a + i * n;
        table(x + i * n, u);
        jet(n, r, ne, kA, Bi, iG, idG, 0, k, u, w, G, dG, 0, 0);
        force(n, r, act, dG, p + i * n, dGp, b);
        for (int l = 0; l < n; l++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += G[l * n + j] * ai[j];
            R[i * n + l] = s + b[l];
        }
    }
    return 0;
}
"""

#: The projector form's terms at one point (:func:`projector.geodesic_terms`) and the
#: projected system's (:func:`projector.projected_velocity`), shared by the table's
#: drivers here and a robot's (:mod:`robots.native`).
PROJECTOR_CORE = r"""
/* The projector form G = I + c Q, c = k - 1, straight from the covectors' jet: the sums of
   projector.geodesic_terms (points first) at one point after another.  A: n x m, dA: r n m,
   ddA: r r n m (derivative axes over act).  With second == 0 only G and b. */
#define MX(a, i, j, cols) a[(i) * (cols) + (j)]

/* the inverse of the m x m matrix W (Gauss-Jordan, partial pivoting); 0 where singular */
static int invert(int m, double *W, double *Winv)
{
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) MX(Winv, i, j, m) = (i == j);
    for (int c = 0; c < m; c++) {
        int piv = c;
        for (int i = c + 1; i < m; i++)
            if (fabs(MX(W, i, c, m)) > fabs(MX(W, piv, c, m))) piv = i;
        if (MX(W, piv, c, m) == 0.0) return 0;
        if (piv != c)
            for (int j = 0; j < m; j++) {
                double t = MX(W, c, j, m);
                MX(W, c, j, m) = MX(W, piv, j, m);
                MX(W, piv, j, m) = t;
                t = MX(Winv, c, j, m);
                MX(Winv, c, j, m) = MX(Winv, piv, j, m);
                MX(Winv, piv, j, m) = t;
            }
        double d = 1.0 / MX(W, c, c, m);
        for (int j = 0; j < m; j++) { MX(W, c, j, m) *= d; MX(Winv, c, j, m) *= d; }
        for (int i = 0; i < m; i++)
            if (i != c) {
                double f = MX(W, i, c, m);
                if (f != 0.0)
                    for (int j = 0; j < m; j++) {
                        MX(W, i, j, m) -= f * MX(W, c, j, m);
                        MX(Winv, i, j, m) -= f * MX(Winv, c, j, m);
                    }
            }
    }
    return 1;
}

/* y = M x, or y += M x, y -= M x (mode 0, 1, -1); M rows x cols, summed in column order */
static void mv(int rows, int cols, const double *M, const double *x, double *y, int mode)
{
    for (int i = 0; i < rows; i++) {
        double t = mode ? y[i] : 0.0;
        if (mode < 0)
            for (int j = 0; j < cols; j++) t -= MX(M, i, j, cols) * x[j];
        else
            for (int j = 0; j < cols; j++) t += MX(M, i, j, cols) * x[j];
        y[i] = t;
    }
}

/* y = M^T x, or y += M^T x (mode 0, 1); M rows x cols, summed in row order */
static void mtv(int rows, int cols, const double *M, const double *x, double *y, int mode)
{
    for (int j = 0; j < cols; j++) {
        double t = mode ? y[j] : 0.0;
        for (int i = 0; i < rows; i++) t += MX(M, i, j, cols) * x[i];
        y[j] = t;
    }
}

/* C = A B (A: rows x inner, B: inner x cols), summed in inner order */
static void mm(int rows, int inner, int cols, const double *A, const double *B, double *C)
{
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++) {
            double t = 0.0;
            for (int l = 0; l < inner; l++) t += MX(A, i, l, inner) * MX(B, l, j, cols);
            MX(C, i, j, cols) = t;
        }
}

/* W = A^T A, its inverse, A^+ = W^-1 A^T (A: n x m) and Q = A A^+ (n x n); 0 where W is
   singular (F_c lost rank) */
static int projector_at(int n, int m, const double *A, double *W, double *Winv, double *Ap,
                        double *Q)
{
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) {
            double t = 0.0;
            for (int l = 0; l < n; l++) t += MX(A, l, i, m) * MX(A, l, j, m);
            MX(W, i, j, m) = t;
        }
    if (!invert(m, W, Winv)) return 0;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < n; j++) {
            double t = 0.0;
            for (int l = 0; l < m; l++) t += MX(Winv, i, l, m) * MX(A, j, l, m);
            MX(Ap, i, j, n) = t;
        }
    mm(n, m, n, A, Ap, Q);
    return 1;
}

/* The second derivatives of A along p and z = P p: DD_s = sum_v p_v d_v d_s A (r x n x m)
   and Hzz[v][s] = z^T (d_v d_s A) w (r x r), from the context ctx (a table's ddA, a robot's
   twists). */
typedef void (*ms_along)(const void *ctx, int n, int m, int r, const int64_t *act,
                         const double *pp, const double *z, const double *w, double *DD,
                         double *Hzz);

/* The terms at one point from A (n x m) and dA (r n m): G and b (second == 0), or G, R,
   R_x, R_p and (d_r G) p; all NaN where F_c lost rank. */
static void projector_point(int n, int m, int r, const int64_t *act, const double *A,
                            const double *dA, double k, int second, const double *pp,
                            const double *ap, double *G, double *bR, double *RX, double *RP,
                            double *cU, double *work, ms_along along, const void *ctx)
{
    const double c = k - 1.0;
    const int nm = n * m, rnm = r * n * m;
    double *W = work;
    double *Winv = W + m * m, *Ap = Winv + m * m, *P = Ap + nm, *D = P + n * n;
    double *w = D + nm, *wa = w + m, *z = wa + m, *za = z + n, *Dw = za + n, *DTz = Dw + n;
    double *ApTDTz = DTz + m, *ApDw = ApTDTz + n, *PDw = ApDw + m, *b = PDw + n;
    double *Ym1 = b + n, *Yn1 = Ym1 + m, *dAw = Yn1 + n, *dAy = dAw + r * n;
    double *dATz = dAy + r * n, *dATy = dATz + r * m, *U = dATy + r * m, *q = U + r * n;
    double *DD = q + r * m, *Hzz = DD + rnm, *S1 = Hzz + r * r, *S2 = S1 + r * n;
    double *e = S2 + r * m, *PD = e + r * n, *PDAp = PD + nm;
    /* A^+, Q = A A^+, P = I - Q, G = I + c Q */
    if (!projector_at(n, m, A, W, Winv, Ap, P)) {
        for (int i = 0; i < n * n; i++) G[i] = NAN;
        for (int i = 0; i < n; i++) bR[i] = NAN;
        if (second)
            for (int i = 0; i < n * n; i++) RX[i] = RP[i] = NAN;
        return;
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            const double t = MX(P, i, j, n);
            MX(P, i, j, n) = (i == j) - t;
            MX(G, i, j, n) = (i == j) + c * t;
        }
    /* w = A^+ p, z = P p = p - A w (and wa, za for a) */
    mv(m, n, Ap, pp, w, 0);
    mv(n, m, A, w, z, 0);
    for (int i = 0; i < n; i++) z[i] = pp[i] - z[i];
    if (second) {
        mv(m, n, Ap, ap, wa, 0);
        mv(n, m, A, wa, za, 0);
        for (int i = 0; i < n; i++) za[i] = ap[i] - za[i];
    }
    /* D = sum_k p_k d_k A; D w, D^T z, A^+T D^T z, A^+ D w, P D w = D w - A A^+ D w */
    for (int i = 0; i < nm; i++) {
        double t = 0.0;
        for (int s = 0; s < r; s++) t += pp[act[s]] * dA[s * nm + i];
        D[i] = t;
    }
    mv(n, m, D, w, Dw, 0);
    mtv(n, m, D, z, DTz, 0);
    mtv(m, n, Ap, DTz, ApTDTz, 0);
    mv(m, n, Ap, Dw, ApDw, 0);
    mv(n, m, A, ApDw, PDw, 0);
    for (int i = 0; i < n; i++) {
        PDw[i] = Dw[i] - PDw[i];
        b[i] = c * (PDw[i] + ApTDTz[i]);
    }
    /* d_r A w, (d_r A)^T z: the force's last term */
    for (int s = 0; s < r; s++) {
        mv(n, m, dA + s * nm, w, dAw + s * n, 0);
        double t = 0.0;
        for (int i = 0; i < n; i++) t += dAw[s * n + i] * z[i];
        b[act[s]] -= c * t;
    }
    if (!second) {
        for (int i = 0; i < n; i++) bR[i] = b[i];
        return;
    }
    /* y_m = wa - A^+ D w + Winv D^T z, y_n = za - P D w - A^+T D^T z */
    mv(m, m, Winv, DTz, Ym1, 0);
    for (int j = 0; j < m; j++) Ym1[j] = wa[j] - ApDw[j] + Ym1[j];
    for (int i = 0; i < n; i++) Yn1[i] = za[i] - PDw[i] - ApTDTz[i];
    for (int s = 0; s < r; s++) {
        const double *dAs = dA + s * nm;
        double *Us = U + s * n, *qs = q + s * m;
        mv(n, m, dAs, Ym1, dAy + s * n, 0);
        mtv(n, m, dAs, z, dATz + s * m, 0);
        mtv(n, m, dAs, Yn1, dATy + s * m, 0);
        /* U_s = (d_s Q) p = (d_s A w)^T P + ((d_s A)^T z)^T A^+ */
        mtv(n, n, P, dAw + s * n, Us, 0);
        mtv(m, n, Ap, dATz + s * m, Us, 1);
        for (int j = 0; j < n; j++) cU[s * n + j] = c * Us[j];
        /* q_s = (d_s A^+) p = Winv (d_s A)^T z - A^+ (d_s A) w */
        mtv(m, m, Winv, dATz + s * m, qs, 0);
        mv(m, n, Ap, dAw + s * n, qs, -1);
    }
    for (int i = 0; i < n; i++)
        bR[i] = ap[i] + c * (ap[i] - za[i]) + b[i];  /* R = G a + b */
    /* R_p = c (P D A^+ + its transpose) + c U_s in column act[s] - c U_s in row act[s] */
    mm(n, n, m, P, D, PD);
    mm(n, m, n, PD, Ap, PDAp);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            MX(RP, i, j, n) = c * (MX(PDAp, i, j, n) + MX(PDAp, j, i, n));
    for (int s = 0; s < r; s++)
        for (int l = 0; l < n; l++) {
            MX(RP, l, act[s], n) += cU[s * n + l];
            MX(RP, act[s], l, n) -= cU[s * n + l];
        }
    along(ctx, n, m, r, act, pp, z, w, DD, Hzz);
    /* S1_s = DD_s w + D q_s, S2_s = DD_s^T z - D^T U_s;
       e_s = P (d_s A y_m + S1_s) + A^+T ((d_s A)^T y_n + S2_s) (as rows) */
    for (int s = 0; s < r; s++) {
        const double *DDs = DD + s * nm;
        for (int i = 0; i < n; i++) {
            double t = 0.0;
            for (int j = 0; j < m; j++)
                t += MX(DDs, i, j, m) * w[j] + q[s * m + j] * MX(D, i, j, m);
            S1[s * n + i] = t + dAy[s * n + i];
        }
        for (int j = 0; j < m; j++) {
            double t = 0.0;
            for (int i = 0; i < n; i++)
                t += z[i] * MX(DDs, i, j, m) - U[s * n + i] * MX(D, i, j, m);
            S2[s * m + j] = t + dATy[s * m + j];
        }
        mtv(n, n, P, S1 + s * n, e + s * n, 0);
        mtv(m, n, Ap, S2 + s * m, e + s * n, 1);
    }
    /* R_x[l][act[s]] = c e_s[l]; R_x[act[v]][act[s]] -= c/2 H[v][s],
       H[v][s] = 2 (Hzz[v][s] + (d_v A)^T z . q_s - d_v A w . U_s) */
    memset(RX, 0, sizeof(double) * n * n);
    for (int s = 0; s < r; s++)
        for (int l = 0; l < n; l++) MX(RX, l, act[s], n) = c * e[s * n + l];
    for (int v = 0; v < r; v++)
        for (int s = 0; s < r; s++) {
            double t = Hzz[v * r + s];
            for (int i = 0; i < m; i++) t += dATz[v * m + i] * q[s * m + i];
            for (int i = 0; i < n; i++) t -= dAw[v * n + i] * U[s * n + i];
            MX(RX, act[v], act[s], n) -= c * t;
        }
}

/* The projected control system xdot = P(x) u at one point: P, f = P u and (first) f_x =
   d(P u)/dx = -(d_r Q) u on the active columns, (d_r Q) u = P (d_r A) w + A^+T (d_r A)^T f,
   w = A^+ u (projector.projected_velocity); all NaN where F_c lost rank. */
static void projected_point(int n, int m, int r, const int64_t *act, const double *A,
                            const double *dA, int first, const double *ui, double *P,
                            double *f, double *fx, double *work)
{
    const int nm = n * m;
    double *W = work, *Winv = W + m * m;
    double *Ap = Winv + m * m, *w = Ap + nm, *dAw = w + m, *dATf = dAw + n, *dQu = dATf + m;
    if (!projector_at(n, m, A, W, Winv, Ap, P)) {
        for (int i = 0; i < n * n; i++) P[i] = NAN;
        for (int i = 0; i < n; i++) f[i] = NAN;
        if (first)
            for (int i = 0; i < n * n; i++) fx[i] = NAN;
        return;
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) MX(P, i, j, n) = (i == j) - MX(P, i, j, n);
    mv(m, n, Ap, ui, w, 0);
    mv(n, m, A, w, f, 0);
    for (int i = 0; i < n; i++) f[i] = ui[i] - f[i];
    if (!first)
        return;
    memset(fx, 0, sizeof(double) * n * n);
    for (int s = 0; s < r; s++) {
        const double *dAs = dA + s * nm;
        mv(n, m, dAs, w, dAw, 0);
        mtv(n, m, dAs, f, dATf, 0);
        mv(n, n, P, dAw, dQu, 0);
        mtv(m, n, Ap, dATf, dQu, 1);
        for (int i = 0; i < n; i++) MX(fx, i, act[s], n) = -dQu[i];
    }
}
"""

_PROJECTOR = PROJECTOR_CORE + _CHEBYSHEV_LU + r"""
/* DD and Hzz from a table's ddA (r r n m, derivative axes over act): ctx is ddA. */
static void along_table(const void *ctx, int n, int m, int r, const int64_t *act,
                        const double *pp, const double *z, const double *w, double *DD,
                        double *Hzz)
{
    const double *ddA = ctx;
    const int nm = n * m;
    for (int s = 0; s < r; s++)
        for (int i = 0; i < nm; i++) {
            double t = 0.0;
            for (int v = 0; v < r; v++) t += pp[act[v]] * ddA[(v * r + s) * nm + i];
            DD[s * nm + i] = t;
        }
    for (int v = 0; v < r; v++)
        for (int s = 0; s < r; s++) {
            const double *dd = ddA + (v * r + s) * nm;
            double t = 0.0;
            for (int i = 0; i < n; i++) {
                double ti = 0.0;
                for (int j = 0; j < m; j++) ti += MX(dd, i, j, m) * w[j];
                t += z[i] * ti;
            }
            Hzz[v * r + s] = t;
        }
}

int ms_projector(int M, int n, int m, int r, int nu, const int64_t *act, const int64_t *iA,
                 const int64_t *idA, const int64_t *iddA, double k, int second,
                 const double *x, const double *p, const double *a, double *Gout,
                 double *bR, double *Rx, double *Rp, double *cUout, double *work)
{
    const int nm = n * m, rnm = r * n * m;
    double *u = work, *A = u + nu, *dA = A + nm, *ddA = dA + rnm, *scratch = ddA + r * rnm;
    for (int pt = 0; pt < M; pt++) {
        table(x + pt * n, u);
        for (int i = 0; i < nm; i++) A[i] = u[iA[i]];
        for (int i = 0; i < rnm; i++) dA[i] = u[idA[i]];
        if (second)
            for (int i = 0; i < r * rnm; i++) ddA[i] = u[iddA[i]];
        projector_point(n, m, r, act, A, dA, k, second, p + pt * n, second ? a + pt * n : 0,
                        Gout + pt * n * n, bR + pt * n, Rx + pt * n * n, Rp + pt * n * n,
                        cUout + pt * r * n, scratch, along_table, ddA);
    }
    return 0;
}

int ms_projected(int M, int n, int m, int r, int nu, const int64_t *act, const int64_t *iA,
                 const int64_t *idA, int first, const double *x, const double *uin,
                 double *Pout, double *fout, double *fxout, double *work)
{
    const int nm = n * m, rnm = r * n * m;
    double *u = work, *A = u + nu, *dA = A + nm, *scratch = dA + rnm;
    for (int pt = 0; pt < M; pt++) {
        table(x + pt * n, u);
        for (int i = 0; i < nm; i++) A[i] = u[iA[i]];
        if (first)
            for (int i = 0; i < rnm; i++) dA[i] = u[idA[i]];
        projected_point(n, m, r, act, A, dA, first, uin + pt * n, Pout + pt * n * n,
                        fout + pt * n, fxout + pt * n * n, scratch);
    }
    return 0;
}

/* ms_projector (with a), the Chebyshev grid's Newton matrix of its blocks factorised and
   Newton's step (chebyshev_lu): one call a Newton step. */
int ms_projector_lu(int M, int n, int m, int r, int nu, const int64_t *act, const int64_t *iA,
                    const int64_t *idA, const int64_t *iddA, double k, const double *x,
                    double *p, double *a, double *Gout, double *bR, double *Rx,
                    double *Rp, double *cUout, double *work, const double *D,
                    const double *D2, double shift, double *J, int *piv, ms_getrf getrf,
                    double *step, ms_getrs getrs, ms_dot dot, const double *rows,
                    const double *ends, double *curve, ms_gemm gemm, double *scalars)
{
    chebyshev_nodes(M, n, rows, ends, x, curve, p, gemm);
    ms_projector(M, n, m, r, nu, act, iA, idA, iddA, k, 1, x, p, a, Gout, bR, Rx, Rp, cUout,
                 work);
    return chebyshev_lu(M, n, D, D2, Rx, Rp, Gout, shift, J, piv, getrf, bR, step, getrs, dot,
                        scalars);
}
"""


class ChebyshevJacobian:
    """The Chebyshev grid's dense Jacobian assembled in C (one call instead of the stacked
    product, the diagonal's gather and their temporaries: :meth:`geodesic.ChebyshevGrid.
    factorise`), in column-major order, so that LAPACK factorises it in place; from the M
    interior blocks ``D``, ``D2`` of the differentiation matrices, and with ``rows`` (their
    interior rows whole, stacked: shape (2M, M + 2)) the fused calls' v_t and v_tt of a
    curve (``chebyshev_nodes``)."""

    def __init__(self, lib: ctypes.CDLL, D: np.ndarray, D2: np.ndarray, rows: np.ndarray
                 ) -> None:
        self.M = len(D)
        self._D, self._D2 = np.ascontiguousarray(D), np.ascontiguousarray(D2)
        self._rows = np.ascontiguousarray(rows)
        self.addresses = (self._D.ctypes.data, self._D2.ctypes.data)
        self.rows = self._rows.ctypes.data
        self._call = lib.ms_chebyshev_jacobian
        self._call.argtypes = [INT] * 2 + [PTR] * 5 + [ctypes.c_double, PTR]
        self._call.restype = INT

    def __call__(self, Rx: np.ndarray, Rp: np.ndarray, G: np.ndarray, shift: float
                 ) -> np.ndarray:
        M, n = self.M, Rx.shape[-1]
        blocks = np.empty((3, M, n, n))  # one copy in, one address taken
        blocks[0], blocks[1], blocks[2] = Rx, Rp, G
        at = blocks.ctypes.data
        J = np.empty((M * n, M * n), order="F")
        self._call(M, n, *self.addresses, at, at + 8 * M * n * n, at + 16 * M * n * n,
                   float(shift), J.ctypes.data)
        return J


class ChebyshevNodes:
    """What a fused call needs of a Chebyshev grid (:meth:`NativeTerms.linearise_lu`): its
    node count's :class:`ChebyshevJacobian` (with the rows of D and D^2) and its ends (the
    start and the goal, contiguous) at an address."""

    def __init__(self, jacobian: ChebyshevJacobian, start: np.ndarray, goal: np.ndarray
                 ) -> None:
        self.jacobian = jacobian
        self._ends = np.concatenate((start, goal), dtype=float)
        self.ends = self._ends.ctypes.data


def chebyshev_jacobian(M: int) -> ChebyshevJacobian | None:
    """The C assembly of the Jacobian of a Chebyshev grid of M nodes (its interior
    differentiation matrices), or None (native code off, no library).  Made once a process
    per M and library: its argument types and addresses were 20 of a grid's 32 us, and a
    solve makes 2-6 grids."""
    if not enabled():
        return None
    lib = library(_CHEBYSHEV)
    return None if lib is None else _jacobian_for(lib, M)


@functools.lru_cache(maxsize=32)
def _jacobian_for(lib: ctypes.CDLL, M: int) -> ChebyshevJacobian:
    from motionsketch_cli.discretise.chebyshev import differentiation

    D, D2 = differentiation(M)
    return ChebyshevJacobian(lib, D[1:-1, 1:-1], D2[1:-1, 1:-1],
                             np.concatenate([D[1:-1], D2[1:-1]]))


def enabled() -> bool:
    """Whether native code may be built and used (not ``MSKETCH_NATIVE=0``)."""
    return os.environ.get(NATIVE_ENV, "1").strip() != "0"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


@functools.cache
def _version(cc: str) -> str:
    try:
        done = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return cc
    return (done.stdout.splitlines() or [cc])[0].strip()


def compiler_version() -> str | None:
    """The first line of the C compiler's ``--version``, or None where native code is off
    or no compiler is found (what decides the native terms' last bits)."""
    cc = _compiler() if enabled() else None
    return None if cc is None else _version(cc)


def _folder() -> Path:
    # the compile cache's folder (``msketch cache info`` / ``clear`` count and remove the
    # libraries there); cache.py does not import this module
    from motionsketch_cli.io.cache import NATIVE_FOLDER, cache_dir

    return cache_dir() / NATIVE_FOLDER


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


#: Whether built libraries are kept in the compile cache's folder (``msketch solve
#: --no-cache``: built in a temporary folder, removed once loaded).
_PERSIST = [True]


def keep_libraries(keep: bool) -> None:
    """Keep the libraries built from now on in the compile cache (the default), or not."""
    _PERSIST[0] = bool(keep)


def library(source: str) -> ctypes.CDLL | None:
    """The shared library of ``source``, built or taken from the folder; None where no
    compiler or the build fails (then the numpy path is used)."""
    return _built(source) if _PERSIST[0] else _transient(source)


@functools.lru_cache(maxsize=64)
def _built(source: str) -> ctypes.CDLL | None:
    """:func:`library` kept in the compile cache's folder (once a process per source)."""
    return _build_in(source, _folder())


@functools.lru_cache(maxsize=64)
def _transient(source: str) -> ctypes.CDLL | None:
    """:func:`library` built in a temporary folder, removed once loaded (the loaded library
    outlives its file); once a process per source, as :func:`_built`."""
    with tempfile.TemporaryDirectory() as folder:
        return _build_in(source, Path(folder))


def _build_in(source: str, folder: Path) -> ctypes.CDLL | None:
    """The library of ``source`` in ``folder``: loaded where it is there with its digest,
    else built there."""
    cc = _compiler()
    if cc is None:
        return None
    name = _sha("\0".join((source, cc, *FLAGS)).encode())[:32]
    lib, check = folder / f"{name}.so", folder / f"{name}.sha256"
    try:
        if lib.exists() and check.exists() and check.read_text().strip() == _sha(
                lib.read_bytes()):
            return ctypes.CDLL(str(lib))
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file, built = Path(tmp) / "terms.c", Path(tmp) / "terms.so"
            c_file.write_text(source)
            subprocess.run([cc, *FLAGS, "-o", str(built), str(c_file), "-lm"],
                           check=True, capture_output=True, timeout=BUILD_TIMEOUT)
            (Path(tmp) / "sha256").write_text(_sha(built.read_bytes()) + "\n")
            # atomic: a reader sees the old files or the whole new ones (and a library that
            # does not match its recorded digest is rebuilt, never loaded)
            os.replace(built, lib)
            os.replace(Path(tmp) / "sha256", check)
        return ctypes.CDLL(str(lib))
    except (OSError, subprocess.SubprocessError):
        return None


INT = ctypes.c_int
PTR = ctypes.c_void_p


class Arena:
    """One block of memory per point count holding a native call's inputs, outputs and
    scratch, its address taken once: numpy's ``.ctypes`` costs 3 us a use, more than the
    call itself on 16 nodes.  The inputs are copied in and the outputs out in one piece
    (the caller owns what it gets), under a lock (a model may serve several threads)."""

    def __init__(self, size: Callable[[int], int]) -> None:
        self._size, self._blocks = size, {}
        self.lock = threading.Lock()

    def block(self, M: int) -> tuple[np.ndarray, int]:
        """The block for M points and its address (the last 8 point counts are kept)."""
        block, at, _ = self._entry(M)
        return block, at

    def addresses(self, M: int, layout: Callable[[int, int], tuple]
                  ) -> tuple[np.ndarray, tuple]:
        """The block for M points and ``layout(M, at)`` of its address ``at`` -- a call's
        arguments that point into it --, worked out once while the block lives (a Newton
        step's 14 offsets were 2.5 of its ~60 us); ``layout`` is the key (one per call)."""
        block, at, layouts = self._entry(M)
        found = layouts.get(layout)
        if found is None:
            found = layouts[layout] = layout(M, at)
        return block, found

    def _entry(self, M: int) -> tuple[np.ndarray, int, dict]:
        found = self._blocks.get(M)
        if found is None:
            if len(self._blocks) >= 8:
                self._blocks.pop(next(iter(self._blocks)))
            block = np.empty(self._size(M))
            found = self._blocks[M] = (block, block.ctypes.data, {})
        return found


@functools.cache
def _lapack(name: str) -> int:
    """The address of LAPACK's ``name`` as scipy exports it (``scipy.linalg.cython_lapack``:
    the same routine its wrappers call), for C to call."""
    from scipy.linalg import cython_lapack

    return _exported(cython_lapack.__pyx_capi__[name])


@functools.cache
def _blas(name: str) -> int:
    """The address of BLAS's ``name`` as scipy exports it (``scipy.linalg.cython_blas``)."""
    from scipy.linalg import cython_blas

    return _exported(cython_blas.__pyx_capi__[name])


def _exported(capsule: Any) -> int:
    """The function pointer a Cython module exports in ``capsule``."""
    # prototypes of their own: the shared ctypes.pythonapi functions keep their argtypes
    api = ctypes.pythonapi
    get_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", api))
    get_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
        ("PyCapsule_GetPointer", api))
    return get_pointer(capsule, get_name(capsule))


class _LUArena(Arena):
    """The blocks C writes a Chebyshev Newton matrix's LU, its int32 pivots and Newton's step
    to (:meth:`NativeTerms.linearise_lu`: :meth:`factors`, read by :func:`_factors`),
    apart from the terms' (whose point counts may be a grid of differences': no (M n)^2
    there), for n states a point."""

    def __init__(self, n: int) -> None:
        super().__init__(lambda M: (M * n) ** 2 + 2 * M * n + 2)
        self.n = n

    def factors(self, M: int) -> tuple[np.ndarray, tuple[tuple[int, ...], int]]:
        """The block for M points, the fused call's arguments into it for the factors and
        the step, and the address of the step's sizes (``step_sizes``: after the step)."""
        return self.addresses(M, self._layout)

    def _layout(self, M: int, at: int) -> tuple[tuple[int, ...], int]:
        """(J, pivots, getrf, step, getrs, ddot) for M n unknowns in the block at ``at``, and
        the address after the step."""
        size = M * self.n
        return ((at, at + 8 * size * size, _lapack("dgetrf"), at + 8 * (size * size + size),
                 _lapack("dgetrs"), _blas("ddot")), at + 8 * (size * size + 2 * size))


def _factors(block: np.ndarray, size: int, info: int) -> Any:
    """The DenseLU of the factors C left in ``block`` (the LU, the int32 pivots, then Newton's
    step for the call's residual: :attr:`factors.DenseLU.newton_step`), views of one copy,
    with the residual's |R|_2 and the step's |dy|_inf C worked out after them."""
    if info != 0:
        raise np.linalg.LinAlgError("the matrix is not finite" if info < 0 else
                                    f"the matrix is singular (getrf info {info})")
    square = size * size
    kept = block[:square + 2 * size + 2].copy()
    squares, largest = kept[square + 2 * size:].tolist()
    return DenseLU.from_factors(kept[:square].reshape(size, size, order="F"),
                                kept[square:square + size].view(np.int32)[:size],
                                kept[square + size:square + 2 * size],
                                residual_norm=math.sqrt(squares), step_size=largest)


def _fused_lu(terms: NativeTerms | NativeProjector, call: Any, y: np.ndarray, k: float,
              grid: ChebyshevNodes, shift: float, outputs: int) -> tuple[np.ndarray, Any]:
    """One fused Chebyshev Newton step of ``terms``' C ``call`` (``ms_linearise_lu``,
    ``ms_projector_lu``: the same arguments after their terms' own) at the interior values
    ``y``: (a copy of the first ``outputs`` values the call wrote after x, p, a, the
    DenseLU of its factors, :func:`_factors`)."""
    mn = len(y)
    with terms._arena.lock, terms._lus.lock:
        block, (head, pointers, curve) = terms._arena.addresses(mn // terms.n, terms._layout)
        factors, (trailing, sizes) = terms._lus.factors(mn // terms.n)
        block[:mn] = y
        info = call(*head, float(k), *pointers, *grid.jacobian.addresses, float(shift),
                    *trailing, grid.jacobian.rows, grid.ends, curve, _blas("dgemm"), sizes)
        out = block[3 * mn:3 * mn + outputs].copy()
        return out, _factors(factors, mn, info)


class NativeTerms:
    """R, R_x, R_p and G (:meth:`linearise`), G and b (:meth:`split`) of the energy
    p^T G p, from the compiled table of a model's generated metric (``native_metric``)."""

    def __init__(self, lib: ctypes.CDLL, n: int, active: np.ndarray, nu: int,
                 gathers: tuple[np.ndarray, ...]) -> None:
        self.n, self.r, self.nu = n, len(active), nu
        self.active = np.asarray(active, dtype=np.intp)  # the states G depends on
        kA, B, iG, idG, iddG = (np.ascontiguousarray(g, dtype=np.int64) for g in gathers)
        self._keep = (np.ascontiguousarray(active, dtype=np.int64), kA, B, iG, idG, iddG)
        self.ne = len(kA)
        r, n2 = self.r, n * n
        work = nu + self.ne + r * n2 + r * r * n2 + r * n + n  # the C driver's scratch
        # layout: x, p, a | R, Rx, Rp, G, (d_m G) p (the outputs, contiguous) | scratch |
        # the curve (linearise_lu's v_t and v_tt)
        self._arena = Arena(lambda M: 4 * M * n + 3 * M * n2 + M * r * n + work
                            + (M + 2) * n)
        self._work = work
        self._lus = _LUArena(n)
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        self._lin = lib.ms_linearise
        self._lin.argtypes = [INT] * 5 + [PTR] * 6 + [ctypes.c_double] + [PTR] * 9
        self._lin.restype = INT
        self._split = lib.ms_split
        self._split.argtypes = [INT] * 5 + [PTR] * 5 + [ctypes.c_double] + [PTR] * 5
        self._split.restype = INT
        self._lin_lu = lib.ms_linearise_lu
        self._lin_lu.argtypes = (self._lin.argtypes + [PTR, PTR, ctypes.c_double] + [PTR] * 5
                                 + [PTR] * 6)
        self._lin_lu.restype = INT
        self._res = lib.ms_residual_nodes
        self._res.argtypes = [INT] * 5 + [PTR] * 6 + [ctypes.c_double] + [PTR] * 10
        self._res.restype = INT

    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, ...]:
        """(R, R_x, R_p, G, (d_m G) p), shapes (M, n), (M, n, n) x 3, (M, r, n)."""
        M, n = np.shape(x)
        mn, mnn, mrn = M * n, M * n * n, M * self.r * n
        with self._arena.lock:
            block, (head, pointers, _) = self._arena.addresses(M, self._layout)
            block[:3 * mn].reshape(3, M, n)[...] = (x, p, a)
            self._lin(*head, float(k), *pointers)
            out = block[3 * mn:4 * mn + 3 * mnn + mrn].copy()
        return (out[:mn].reshape(M, n), *out[mn:mn + 3 * mnn].reshape(3, M, n, n),
                out[mn + 3 * mnn:].reshape(M, self.r, n))

    def linearise_lu(self, y: np.ndarray, k: float, grid: ChebyshevNodes, shift: float
                     ) -> tuple:
        """:meth:`linearise`'s terms at the interior nodes of the Chebyshev grid's curve with
        the interior values ``y`` (its v_t and v_tt by C's gemm: ``chebyshev_nodes``) and the
        grid's Newton matrix of their blocks (:meth:`ChebyshevJacobian.__call__`)
        factorised, in one call: (R, (R_x, R_p, G), lu) with lu a :class:`factors.DenseLU`
        that holds Newton's step for R (and |R|_2, |step|_inf).

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        n = self.n
        mn = len(y)
        M = mn // n
        out, lu = _fused_lu(self, self._lin_lu, y, k, grid, shift, mn + 3 * mn * n)
        return out[:mn].reshape(M, n), out[mn:].reshape(3, M, n, n), lu  # R, R_x, R_p, G

    def residual_nodes(self, y: np.ndarray, k: float, grid: ChebyshevNodes) -> np.ndarray:
        """R = G a + b alone, shape (M, n), at the interior nodes of the Chebyshev grid's
        curve with interior values ``y`` (as :meth:`linearise_lu` forms them), in one call
        with the sums of its R (numpy's einsum rounds differently: the last bits)."""
        n = self.n
        mn = len(y)
        with self._arena.lock:
            block, (head, pointers, curve) = self._arena.addresses(mn // n, self._layout)
            block[:mn] = y
            x, p, a, R, _, _, G, _, work = pointers
            self._res(*head, float(k), x, p, a, R, G, work, grid.jacobian.rows, grid.ends,
                      curve, _blas("dgemm"))
            return block[3 * mn:4 * mn].reshape(mn // n, n).copy()

    def _layout(self, M: int, at: int) -> tuple[tuple, tuple, int]:
        """ms_linearise's arguments before k (the sizes, the gathers) and after it (x, p, a,
        R, R_x, R_p, G, (d_m G) p, the scratch in the block at ``at``), and the curve's
        address (linearise_lu's)."""
        n = self.n
        mn, mnn, mrn = M * n, M * n * n, M * self.r * n
        return ((M, n, self.r, self.nu, self.ne, *self._addresses),
                (at, at + 8 * mn, at + 16 * mn, at + 24 * mn, at + 32 * mn,
                 at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn),
                 at + 8 * (4 * mn + 3 * mnn), at + 8 * (4 * mn + 3 * mnn + mrn)),
                at + 8 * (4 * mn + 3 * mnn + mrn + self._work))

    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._arena.lock:  # layout: x, p | G, b | scratch
            block, at = self._arena.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (x, p)
            self._split(M, n, self.r, self.nu, self.ne, *self._addresses[:5], float(k), at,
                        at + 8 * mn, at + 16 * mn, at + 8 * (2 * mn + mnn),
                        at + 8 * (3 * mn + mnn))
            out = block[2 * mn:3 * mn + mnn].copy()
        return out[:mnn].reshape(M, n, n), out[mnn:].reshape(M, n)


def _table(model: Any, name: str) -> tuple | None:
    """The model's generated C table ``name`` (``native_metric``, ``native_covectors``) and
    its index arrays, and the library built from it with its driver, or None (see
    :func:`native_terms`)."""
    functions = getattr(model, "functions", None) or {}
    if not enabled() or name not in functions or getattr(model, "has_drift", False):
        return None
    table, nu, *gathers = functions[name]()
    if len(table) > MAX_TABLE:
        return None
    driver = _METRIC if name == "native_metric" else _PROJECTOR
    lib = library(_HEADER % {"table": table} + driver)
    if lib is None:
        return None
    return lib, nu, gathers, np.asarray(functions["active"](), dtype=np.int64)


def native_terms(model: Any) -> NativeTerms | None:
    """The native terms of the model's generated metric G = k A + B, or None: native code
    disabled, no such metric in C (a projector form, a robot, a system with drift), a table
    too large, or no library (no compiler, a failed build).  An obstacle barrier's factor is
    the Lagrangian's to apply (:func:`lagrangian.barrier_terms`)."""
    if getattr(model, "form", "projector") == "projector":
        return None
    found = _table(model, "native_metric")
    if found is None or model.functions["metric_form"]() != model.form:
        return None
    lib, nu, gathers, active = found
    return NativeTerms(lib, model.n, active, nu, tuple(gathers))


class NativeProjector:
    """The geodesic terms of the projector form G = I + (k - 1) Q straight from the
    covectors' jet (:func:`projector.geodesic_terms`, whose sums the C driver repeats point
    by point), from the compiled table of the model's ``native_covectors``."""

    def __init__(self, lib: ctypes.CDLL, n: int, m: int, active: np.ndarray, nu: int,
                 gathers: tuple[np.ndarray, ...]) -> None:
        self.n, self.m, self.r, self.nu = n, m, len(active), nu
        self.active = np.asarray(active, dtype=np.intp)  # the states F_c depends on
        self._keep = (np.ascontiguousarray(active, dtype=np.int64),
                      *(np.ascontiguousarray(g, dtype=np.int64) for g in gathers))
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        r, nm, n2 = self.r, n * m, n * n
        work = (nu + 4 * nm + 2 * r * nm + r * r * nm + 2 * m * m + 2 * n2 + 5 * m + 7 * n
                + 5 * r * n + 4 * r * m + r * r)  # the C driver's scratch
        # layout: x, p, a | G, R (or b), Rx, Rp, (d_r G) p (the outputs, contiguous) | scratch
        # | the curve (linearise_lu's v_t and v_tt)
        self._arena = Arena(lambda M: 4 * M * n + 3 * M * n2 + M * r * n + work
                            + (M + 2) * n)
        self._work = work
        self._lus = _LUArena(n)
        self._call = lib.ms_projector
        self._call.argtypes = ([INT] * 5 + [PTR] * 4 + [ctypes.c_double, INT]
                               + [PTR] * 9)
        self._call.restype = INT
        self._call_lu = lib.ms_projector_lu
        self._call_lu.argtypes = ([INT] * 5 + [PTR] * 4 + [ctypes.c_double] + [PTR] * 11
                                  + [ctypes.c_double] + [PTR] * 11)
        self._call_lu.restype = INT
        # the projected system: x, u | P, f, f_x (the outputs, contiguous) | scratch
        scratch = nu + nm + r * nm + 2 * m * m + nm + m + n + m + n
        self._system = Arena(lambda M: 3 * M * n + 2 * M * n2 + scratch)
        self._projected = lib.ms_projected
        self._projected.argtypes = [INT] * 5 + [PTR] * 3 + [INT] + [PTR] * 6
        self._projected.restype = INT

    def projected(self, x: np.ndarray, u: np.ndarray, first: bool
                  ) -> tuple[np.ndarray, ...]:
        """(P, P u) and with ``first`` also d(P u)/dx, shapes (M, n, n), (M, n), (M, n, n),
        of the projected control system (:func:`projector.projected_velocity`)."""
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._system.lock:
            block, at = self._system.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (x, u)
            self._projected(M, n, self.m, self.r, self.nu, *self._addresses[:3], int(first),
                            at, at + 8 * mn, at + 16 * mn, at + 8 * (2 * mn + mnn),
                            at + 8 * (3 * mn + mnn), at + 8 * (3 * mn + 2 * mnn))
            out = block[2 * mn:3 * mn + (2 * mnn if first else mnn)].copy()
        return projected_outputs(out, M, n, first)

    def linearise_lu(self, y: np.ndarray, k: float, grid: ChebyshevNodes, shift: float
                     ) -> tuple:
        """:meth:`terms` with ``a`` at the interior nodes of the Chebyshev grid's curve with
        the interior values ``y`` and the grid's Newton matrix factorised, in one call:
        (R, (R_x, R_p, G), lu) (:meth:`NativeTerms.linearise_lu`)."""
        n, mn = self.n, len(y)
        out, lu = _fused_lu(self, self._call_lu, y, k, grid, shift,
                            mn + 3 * mn * n + mn * self.r)
        G, R, Rx, Rp, _ = projector_outputs(out, mn // n, n, self.r, True)
        return R, (Rx, Rp, G), lu

    def _layout(self, M: int, at: int) -> tuple[tuple, tuple, int]:
        """ms_projector_lu's arguments before k (the sizes, the gathers) and after it (x, p,
        a, G, R, R_x, R_p, (d_r G) p, the scratch in the block at ``at``), and the curve's
        address (linearise_lu's)."""
        n = self.n
        mn, mnn = M * n, M * n * n
        outputs = 4 * mn + 3 * mnn + M * self.r * n
        return ((M, n, self.m, self.r, self.nu, *self._addresses),
                (at, at + 8 * mn, at + 16 * mn, at + 24 * mn, at + 8 * (3 * mn + mnn),
                 at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn),
                 at + 8 * (4 * mn + 3 * mnn), at + 8 * outputs),
                at + 8 * (outputs + self._work))

    def terms(self, x: np.ndarray, p: np.ndarray, a: np.ndarray | None, k: float
              ) -> tuple[np.ndarray, ...]:
        """(G, b) without ``a``; (G, R, R_x, R_p, (d_r G) p) with it (as
        :func:`projector.geodesic_terms` with ``velocity_derivative``)."""
        second = a is not None
        M, n = np.shape(x)
        mn, mnn, r = M * n, M * n * n, self.r
        with self._arena.lock:
            block, at = self._arena.block(M)
            block[:3 * mn].reshape(3, M, n)[...] = (x, p, a if second else p)
            G, bR = at + 24 * mn, at + 8 * (3 * mn + mnn)
            Rx, Rp = at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn)
            cU = at + 8 * (4 * mn + 3 * mnn)
            self._call(M, n, self.m, r, self.nu, *self._addresses, float(k), int(second), at,
                       at + 8 * mn, at + 16 * mn, G, bR, Rx, Rp, cU,
                       at + 8 * (4 * mn + 3 * mnn + M * r * n))
            out = block[3 * mn:(4 * mn + 3 * mnn + M * r * n) if second else 4 * mn + mnn
                        ].copy()
        return projector_outputs(out, M, n, r, second)


def projector_outputs(out: np.ndarray, M: int, n: int, r: int, second: bool
                      ) -> tuple[np.ndarray, ...]:
    """The projector terms a C driver wrote in one piece, as arrays: (G, b), or with
    ``second`` (G, R, R_x, R_p, (d_r G) p), shapes (M, n, n), (M, n), ..., (M, r, n)."""
    mn, mnn = M * n, M * n * n
    G, bR = out[:mnn].reshape(M, n, n), out[mnn:mnn + mn].reshape(M, n)
    if not second:
        return G, bR
    rest = out[mnn + mn:]
    return (G, bR, rest[:mnn].reshape(M, n, n), rest[mnn:2 * mnn].reshape(M, n, n),
            rest[2 * mnn:].reshape(M, r, n))


def projected_outputs(out: np.ndarray, M: int, n: int, first: bool) -> tuple[np.ndarray, ...]:
    """The projected system a C driver wrote in one piece: (P, P u[, d(P u)/dx])."""
    mn, mnn = M * n, M * n * n
    P, f = out[:mnn].reshape(M, n, n), out[mnn:mnn + mn].reshape(M, n)
    return (P, f, out[mnn + mn:].reshape(M, n, n)) if first else (P, f)


def native_projector(model: Any) -> NativeProjector | None:
    """The native terms of the model's projector form, or None (see :func:`native_terms`;
    also where the problem has no covectors)."""
    if getattr(model, "form", None) != "projector" or not getattr(model, "m", 0):
        return None
    own = getattr(model, "native_projector", None)  # a model with its own C (a robot's)
    if own is not None:
        return own() if enabled() else None
    found = _table(model, "native_covectors")
    if found is None:
        return None
    lib, nu, gathers, active = found
    return NativeProjector(lib, model.n, model.m, active, nu, tuple(gathers))
