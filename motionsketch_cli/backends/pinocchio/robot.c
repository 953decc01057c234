/* A robot's projector-form terms, projected system and obstacle barrier from its task
   frames' placements and Jacobians (backends.pinocchio.native); the per-point sums are
   projector_core.c's. */
static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* One configuration's twists and attached vectors (backends/pinocchio/twists.py): per frame the joints'
   axes w_i and twists' linear parts v_i (n x 3), dw_ji = w_j x w_i and dv_ji = w_j x v_i -
   w_i x v_j for j < i, else 0 (n x n x 3); per equation K its vector x (the origin or R a),
   d1_i = w_i x x + t v_i, u_i = e x w_i, Z_i = w_i x (x x e) + t v_i x e, x x u_i and
   d1_i x e (n x 3 each); and the along contractions' scratch. */
typedef struct {
    int n, m, F;
    const int64_t *frame;
    const double *moves, *e;
    double *w, *v, *dw, *dv, *x, *d1, *u, *Z, *xu, *d1e, *wV, *vV, *d1V, *s, *T;
} robot_point;

/* The scratch a robot_point needs (doubles). */
static int64_t robot_scratch(int n, int m, int F)
{
    return (int64_t)F * (6 * n + 6 * n * n) + (int64_t)m * (3 + 15 * n)
           + F * 6 * n + 3 + 3 * n + n * n * m;
}

static void robot_layout(robot_point *R, int n, int m, int F, const int64_t *frame,
                         const double *moves, const double *e, double *work)
{
    R->n = n, R->m = m, R->F = F, R->frame = frame, R->moves = moves, R->e = e;
    R->w = work, R->v = R->w + F * 3 * n, R->dw = R->v + F * 3 * n;
    R->dv = R->dw + F * 3 * n * n, R->x = R->dv + F * 3 * n * n, R->d1 = R->x + 3 * m;
    R->u = R->d1 + 3 * n * m, R->Z = R->u + 3 * n * m, R->xu = R->Z + 3 * n * m;
    R->d1e = R->xu + 3 * n * m, R->wV = R->d1e + 3 * n * m, R->vV = R->wV + F * 3 * n;
    R->d1V = R->vV + F * 3 * n, R->s = R->d1V + 3, R->T = R->s + 3 * n;
}

/* The jets at configuration b of B: A = F_c (n x m), dA[j][i][K] = d_j d_i c_K (n n m),
   from the placements H (F x B x 4 x 4) and Jacobians J (F x B x 6 x n). */
static void robot_jets(robot_point *R, int B, int b, const double *H, const double *J,
                       const double *axis, double *A, double *dA)
{
    const int n = R->n, m = R->m;
    for (int f = 0; f < R->F; f++) {
        const double *h = H + ((int64_t)f * B + b) * 16, *jac = J + ((int64_t)f * B + b) * 6 * n;
        const double p[3] = {h[3], h[7], h[11]};
        double *w = R->w + f * 3 * n, *v = R->v + f * 3 * n;
        double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        for (int i = 0; i < n; i++) {
            double wp[3];
            for (int c = 0; c < 3; c++) w[3 * i + c] = jac[(3 + c) * n + i];
            cross3(w + 3 * i, p, wp);
            for (int c = 0; c < 3; c++) v[3 * i + c] = jac[c * n + i] - wp[c];
        }
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double *dwji = dw + 3 * (j * n + i), *dvji = dv + 3 * (j * n + i);
                if (j < i) {
                    double a[3], c2[3];
                    cross3(w + 3 * j, w + 3 * i, dwji);
                    cross3(w + 3 * j, v + 3 * i, a);
                    cross3(w + 3 * i, v + 3 * j, c2);
                    for (int c = 0; c < 3; c++) dvji[c] = a[c] - c2[c];
                } else {
                    dwji[0] = dwji[1] = dwji[2] = 0.0;
                    dvji[0] = dvji[1] = dvji[2] = 0.0;
                }
            }
    }
    for (int K = 0; K < m; K++) {
        const int f = (int)R->frame[K];
        const double *h = H + ((int64_t)f * B + b) * 16, *e = R->e + 3 * K, t = R->moves[K];
        const double *w = R->w + f * 3 * n, *v = R->v + f * 3 * n;
        const double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        double *x = R->x + 3 * K, *d1 = R->d1 + 3 * n * K, *u = R->u + 3 * n * K;
        double *Z = R->Z + 3 * n * K, *xu = R->xu + 3 * n * K, *d1e = R->d1e + 3 * n * K;
        double y[3];
        for (int c = 0; c < 3; c++)
            x[c] = t * h[4 * c + 3] + h[4 * c] * axis[3 * K] + h[4 * c + 1] * axis[3 * K + 1]
                   + h[4 * c + 2] * axis[3 * K + 2];
        cross3(x, e, y);
        for (int i = 0; i < n; i++) {
            double a[3];
            cross3(w + 3 * i, x, d1 + 3 * i);
            for (int c = 0; c < 3; c++) d1[3 * i + c] += t * v[3 * i + c];
            cross3(e, w + 3 * i, u + 3 * i);
            cross3(w + 3 * i, y, Z + 3 * i);
            cross3(v + 3 * i, e, a);
            for (int c = 0; c < 3; c++) Z[3 * i + c] += t * a[c];
            cross3(x, u + 3 * i, xu + 3 * i);
            cross3(d1 + 3 * i, e, d1e + 3 * i);
            A[i * m + K] = dot3(e, d1 + 3 * i);
        }
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                dA[(j * n + i) * m + K] = dot3(dw + 3 * (j * n + i), y)
                                          + t * dot3(dv + 3 * (j * n + i), e)
                                          + dot3(d1 + 3 * j, u + 3 * i);
    }
}

/* T[j][i][K] = sum_k V_k d_k d_j d_i c_K (n x n x m; backends/pinocchio/twists.py.ThirdAlong):
   [dwV_j . Z_i - t dvV_j . u_i - (dwV_i . Z_j - t dvV_i . u_j)] (j < i) + dw_ji . (d1V x e)
   + dwV_i . (d1_j x e) + dwV_j . (x x u_i) + t dvV_j . u_i + w_j . (d1V x u_i),
   with dwV_i = sum_k V_k dw_ki, dvV_i = sum_k V_k dv_ki, d1V = sum_k V_k d1_k. */
static void robot_third(const robot_point *R, const double *V, double *T)
{
    const int n = R->n, m = R->m;
    for (int f = 0; f < R->F; f++) {
        const double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        double *wV = R->wV + f * 3 * n, *vV = R->vV + f * 3 * n;
        for (int i = 0; i < n; i++)
            for (int c = 0; c < 3; c++) {
                double a = 0.0, b = 0.0;
                for (int k = 0; k < n; k++) {
                    a += V[k] * dw[3 * (k * n + i) + c];
                    b += V[k] * dv[3 * (k * n + i) + c];
                }
                wV[3 * i + c] = a, vV[3 * i + c] = b;
            }
    }
    for (int K = 0; K < m; K++) {
        const int f = (int)R->frame[K];
        const double *e = R->e + 3 * K, t = R->moves[K];
        const double *w = R->w + f * 3 * n, *dw = R->dw + f * 3 * n * n;
        const double *wV = R->wV + f * 3 * n, *vV = R->vV + f * 3 * n;
        const double *d1 = R->d1 + 3 * n * K, *u = R->u + 3 * n * K, *Z = R->Z + 3 * n * K;
        const double *xu = R->xu + 3 * n * K, *d1e = R->d1e + 3 * n * K;
        double *d1V = R->d1V, *s = R->s, c1[3];
        for (int c = 0; c < 3; c++) {
            double a = 0.0;
            for (int k = 0; k < n; k++) a += V[k] * d1[3 * k + c];
            d1V[c] = a;
        }
        cross3(d1V, e, c1);
        for (int i = 0; i < n; i++) cross3(d1V, u + 3 * i, s + 3 * i);
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double r = dot3(dw + 3 * (j * n + i), c1) + dot3(wV + 3 * i, d1e + 3 * j)
                           + dot3(wV + 3 * j, xu + 3 * i) + t * dot3(vV + 3 * j, u + 3 * i)
                           + dot3(w + 3 * j, s + 3 * i);
                if (j < i)
                    r += dot3(wV + 3 * j, Z + 3 * i) - t * dot3(vV + 3 * j, u + 3 * i)
                         - dot3(wV + 3 * i, Z + 3 * j) + t * dot3(vV + 3 * i, u + 3 * j);
                T[(j * n + i) * m + K] = r;
            }
    }
}

/* DD_s = T_p[s] and Hzz[v][s] = sum_K T_z[v][s][K] w_K (every joint active: r = n). */
static void along_robot(const void *ctx, int n, int m, int r, const int64_t *act,
                        const double *pp, const double *z, const double *w, double *DD,
                        double *Hzz)
{
    const robot_point *R = ctx;
    (void)r, (void)act;
    robot_third(R, pp, DD);
    robot_third(R, z, R->T);
    for (int v = 0; v < n; v++)
        for (int s = 0; s < n; s++) {
            double t = 0.0;
            for (int K = 0; K < m; K++) t += R->T[(v * n + s) * m + K] * w[K];
            Hzz[v * n + s] = t;
        }
}

int ms_robot_terms(int M, int n, int m, int F, const int64_t *act, const int64_t *frame,
                   const double *moves, const double *e, const double *axis, double k,
                   int second, const double *H, const double *J, const double *p,
                   const double *a, double *Gout, double *bR, double *Rx, double *Rp,
                   double *cUout, double *work)
{
    robot_point R;
    const int nm = n * m;
    double *A = work, *dA = A + nm, *along = dA + n * nm;
    double *scratch = along + robot_scratch(n, m, F);
    robot_layout(&R, n, m, F, frame, moves, e, along);
    for (int pt = 0; pt < M; pt++) {
        robot_jets(&R, M, pt, H, J, axis, A, dA);
        projector_point(n, m, n, act, A, dA, k, second, p + pt * n, second ? a + pt * n : 0,
                        Gout + pt * n * n, bR + pt * n, Rx + pt * n * n, Rp + pt * n * n,
                        cUout + pt * n * n, scratch, along_robot, &R);
    }
    return 0;
}

int ms_robot_projected(int M, int n, int m, int F, const int64_t *act, const int64_t *frame,
                       const double *moves, const double *e, const double *axis, int first,
                       const double *H, const double *J, const double *uin, double *Pout,
                       double *fout, double *fxout, double *work)
{
    robot_point R;
    const int nm = n * m;
    double *A = work, *dA = A + nm, *along = dA + n * nm;
    double *scratch = along + robot_scratch(n, m, F);
    robot_layout(&R, n, m, F, frame, moves, e, along);
    for (int pt = 0; pt < M; pt++) {
        robot_jets(&R, M, pt, H, J, axis, A, dA);
        projected_point(n, m, n, act, A, dA, first, uin + pt * n, Pout + pt * n * n,
                        fout + pt * n, fxout + pt * n * n, scratch);
    }
    return 0;
}

/* The obstacle barrier beta = 1 + sum c / g^power over obstacle-frame pairs, and its first
   and second derivatives (backends/pinocchio/kinematic.py's barrier): per pair its frame, its kind (0 a sphere:
   params centre, 1 / (radius + margin)^2; 1 a box: params middle, 1 / (half + margin)) and
   g, grad g, hess g of the frame's origin p; dg = grad . J_v, ddg = J_v^T hess J_v +
   grad . H_v with grad . d_a d_b p = dw_ab . (p x grad) + dv_ab . grad + d_a p . (grad x w_b)
   from the twists.  NaN where a frame is inside (g <= 0). */
int ms_robot_barrier(int M, int n, int pairs, const int64_t *pframe, const int64_t *kind,
                     const double *params, double c, double power, double box_power,
                     int F, const double *H, const double *J, double *bout, double *dbout,
                     double *ddbout, double *work)
{
    double *w = work, *v = w + 3 * n, *dg = v + 3 * n, *ddg = dg + n;
    for (int pt = 0; pt < M; pt++) {
        double *db = dbout + pt * n, *ddb = ddbout + pt * n * n;
        double b = 1.0;
        memset(db, 0, sizeof(double) * n);
        memset(ddb, 0, sizeof(double) * n * n);
        for (int o = 0; o < pairs; o++) {
            const int f = (int)pframe[o];
            const double *h = H + ((int64_t)f * M + pt) * 16;
            const double *jac = J + ((int64_t)f * M + pt) * 6 * n, *q = params + 6 * o;
            const double p[3] = {h[3], h[7], h[11]};
            double g, grad[3], hess[3], pg[3];  /* hess is diagonal for both kinds */
            if (kind[o] == 0) {
                g = -1.0;
                for (int a = 0; a < 3; a++) {
                    const double r = p[a] - q[a];
                    g += r * r * q[3];
                    grad[a] = 2.0 * r * q[3];
                    hess[a] = 2.0 * q[3];
                }
            } else {
                g = -1.0;
                for (int a = 0; a < 3; a++) {
                    const double z = (p[a] - q[a]) * q[3 + a];
                    g += pow(z, box_power) / 3.0;
                    grad[a] = box_power * pow(z, box_power - 1.0) * q[3 + a] / 3.0;
                    hess[a] = box_power * (box_power - 1.0) * pow(z, box_power - 2.0)
                              * q[3 + a] * q[3 + a] / 3.0;
                }
            }
            for (int i = 0; i < n; i++) {
                double wp[3];
                for (int a = 0; a < 3; a++) w[3 * i + a] = jac[(3 + a) * n + i];
                cross3(w + 3 * i, p, wp);
                for (int a = 0; a < 3; a++) v[3 * i + a] = jac[a * n + i] - wp[a];
                dg[i] = 0.0;
                for (int a = 0; a < 3; a++) dg[i] += grad[a] * jac[a * n + i];
            }
            cross3(p, grad, pg);
            for (int i = 0; i < n; i++)
                for (int j = 0; j < n; j++) {
                    double t = 0.0, gw[3];
                    for (int a = 0; a < 3; a++) t += jac[a * n + i] * hess[a] * jac[a * n + j];
                    cross3(grad, w + 3 * j, gw);
                    for (int a = 0; a < 3; a++) t += jac[a * n + i] * gw[a];
                    if (i < j) {
                        double dw[3], x1[3], x2[3];
                        cross3(w + 3 * i, w + 3 * j, dw);
                        cross3(w + 3 * i, v + 3 * j, x1);
                        cross3(w + 3 * j, v + 3 * i, x2);
                        t += dot3(dw, pg);
                        for (int a = 0; a < 3; a++) t += (x1[a] - x2[a]) * grad[a];
                    }
                    ddg[i * n + j] = t;
                }
            const double gp = g > 0 ? g : NAN;
            const double c1 = power * c / pow(gp, power + 1.0);
            const double c2 = power * (power + 1.0) * c / pow(gp, power + 2.0);
            b += c / pow(gp, power);
            for (int i = 0; i < n; i++) {
                db[i] -= c1 * dg[i];
                for (int j = 0; j < n; j++)
                    ddb[i * n + j] += c2 * dg[i] * dg[j] - c1 * ddg[i * n + j];
            }
        }
        bout[pt] = b;
    }
    return 0;
}

int64_t ms_robot_scratch(int n, int m, int F)
{
    const int r = n;
    return (int64_t)n * m * (1 + n) + robot_scratch(n, m, F) + 2 * m * m + 3 * n * m
           + 2 * n * n + 5 * m + 7 * n + 5 * r * n + 4 * r * m + r * n * m + r * r;
}
