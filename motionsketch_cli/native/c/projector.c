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
