/* The velocity of a control system and the replay of its controls (controls/follow.py's
   replay, issue 34):
   classical RK4 of xdot = s (f0(x) + B(x) u) over the knot intervals at several levels of
   substeps at once, the controls given at every stage time of the finest level.  The
   table (a generated velocity table: f0's and B's distinct entries, slot 0 zero) comes
   before this file; f0_i = tab[gf[i]], B_ik = tab[gB[i p + k]].

   The same operations in the same order as the numpy path (rk4_step), so that the two give
   the same numbers to rounding (B u summed over k in order, after the drift). */

static void ms_velocity(const double *restrict x, const double *restrict u, int n, int p,
                        double s, const int64_t *restrict gf, const int64_t *restrict gB,
                        double *restrict tab, double *restrict out)
{
    table(x, tab);
    for (int i = 0; i < n; i++) {
        double bu = 0.0;
        for (int k = 0; k < p; k++)
            bu += tab[gB[(int64_t)i * p + k]] * u[k];
        out[i] = s * (tab[gf[i]] + bu);
    }
}

/* out (n) = s (f0(x) + B(x) u) at one point (a followed path's integrator asks point by
   point); tab: the table's size. */
void ms_velocity_at(int n, int p, double s, const double *restrict x,
                    const double *restrict u, const int64_t *restrict gf,
                    const int64_t *restrict gB, double *restrict tab, double *restrict out)
{
    ms_velocity(x, u, n, p, s, gf, gB, tab, out);
}

/* One RK4 step of size H from X (n) with the controls u0, um, u1 (p each); work: 5 n. */
static void ms_rk4(double *restrict X, const double *u0, const double *um, const double *u1,
                   double H, int n, int p, double s, const int64_t *gf, const int64_t *gB,
                   double *tab, double *restrict work)
{
    double *k1 = work, *k2 = work + n, *k3 = work + 2 * n, *k4 = work + 3 * n;
    double *y = work + 4 * n;
    const double half = 0.5 * H, sixth = H / 6;
    ms_velocity(X, u0, n, p, s, gf, gB, tab, k1);
    for (int i = 0; i < n; i++) y[i] = X[i] + half * k1[i];
    ms_velocity(y, um, n, p, s, gf, gB, tab, k2);
    for (int i = 0; i < n; i++) y[i] = X[i] + half * k2[i];
    ms_velocity(y, um, n, p, s, gf, gB, tab, k3);
    for (int i = 0; i < n; i++) y[i] = X[i] + H * k3[i];
    ms_velocity(y, u1, n, p, s, gf, gB, tab, k4);
    for (int i = 0; i < n; i++)
        X[i] = X[i] + sixth * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

/* x (L, J + 1, n): the path at the knots for each level, from start (n); h (J) the knot
   intervals; U ((2 S J + 1), p) the controls at the stage times (2 S per interval, the
   finest unit h_j / 2 S, then the last knot); stride (L) the finest substeps per step of
   each level (S / its substeps).  Returns 1 where the finest level stayed finite, else 0
   (the knots after the one where it left the finite numbers are NaN at every level).
   work: L n + 5 n doubles; tab: the table's size. */
int ms_replay(int J, int n, int p, int L, int S, double s, const double *restrict h,
              const double *restrict U, const int *restrict stride,
              const double *restrict start, const int64_t *restrict gf,
              const int64_t *restrict gB, double *restrict tab, double *restrict work,
              double *restrict x)
{
    double *X = work, *scratch = work + (int64_t)L * n;
    const int64_t row = (int64_t)(J + 1) * n;
    for (int l = 0; l < L; l++)
        for (int i = 0; i < n; i++)
            X[l * n + i] = x[l * row + i] = start[i];
    for (int j = 0; j < J; j++) {
        const int64_t base = (int64_t)2 * S * j;
        for (int i = 0; i < S; i++)
            for (int l = 0; l < L; l++) {
                const int w = stride[l];
                if (i % w)
                    continue;
                const double H = h[j] / S * w;
                const int64_t o = base + 2 * i;
                ms_rk4(X + l * n, U + o * p, U + (o + w) * p, U + (o + 2 * w) * p, H, n, p,
                       s, gf, gB, tab, scratch);
            }
        for (int l = 0; l < L; l++)
            for (int i = 0; i < n; i++)
                x[l * row + (int64_t)(j + 1) * n + i] = X[l * n + i];
        for (int i = 0; i < n; i++)
            if (!isfinite(X[(L - 1) * n + i])) {
                for (int l = 0; l < L; l++)
                    for (int64_t q = (int64_t)(j + 2) * n; q < row; q++)
                        x[l * row + q] = NAN;
                return 0;
            }
    }
    return 1;
}
