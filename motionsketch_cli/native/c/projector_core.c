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
