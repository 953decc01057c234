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
