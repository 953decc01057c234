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
   numbers as discretise.chebyshev.ChebyshevGrid.nodes. */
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

/* What Newton asks of a fused step besides its factors (solvers.newton.newton): |R|_2^2 by BLAS's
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
