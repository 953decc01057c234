#include <stdint.h>

/* The Chebyshev grid's Jacobian dR_i/dv_j = D_ij R_p,i + D2_ij G_i + delta_ij (R_x,i -
   shift G_i) (discretise.chebyshev.ChebyshevGrid.factorise), M interior nodes of n states, written in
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
