/* The articulated-body algorithm (Featherstone, Rigid Body Dynamics Algorithms, table 7.1) of a
   fixed-base tree of revolute and prismatic joints (placements.c's joint numbers: joint j of
   J after its parent, at its local placement (R_j, t_j) composed with its motion), and the
   RK4 replay of a robot's torques on it (abareplay.py's loop).

   Spatial vectors are (angular, linear) in each joint's frame.  Joint j's motion from its
   parent's frame, X_j = [E 0; -E [r]x E] with E = Rl^T and r = tl the joint's placement
   (Rl, tl) = (R_j, t_j) M_j(q) in the parent's frame; its motion subspace S_j = (e_j, 0)
   (revolute) or (0, e_j) (prismatic); its body's spatial inertia about the joint's origin
   I = [Ic + m [c]x [c]x^T, m [c]x; m [c]x^T, m 1] (the mass m, the centre of mass c and the
   rotational inertia Ic about it, Pinocchio's Inertia).  The base accelerates by -gravity
   (its weight), and the joint's armature adds to S^T IA S, as Pinocchio's aba has them. */

typedef struct {
    int64_t J;                  /* joints, 0 the world: nv = J - 1, q_j = q[j - 1] */
    const int64_t *parent, *kind;
    const double *axis, *R, *t; /* (J, 3), (J, 3, 3) row-major, (J, 3) */
    const double *I;            /* (J, 6, 6) row-major spatial inertias */
    const double *armature;     /* (J,) */
    const double *gravity;      /* (3,) */
} aba_model;

/* Per-joint scratch: X (36), v (6), c (6), IA (36), pA (6), U (6), D, u, a (6). */
#define ABA_JOINT 104

/* y = X x (6 x 6 row-major). */
static void mul6(const double *X, const double *x, double *y)
{
    for (int r = 0; r < 6; r++) {
        double s = 0;
        for (int c = 0; c < 6; c++)
            s += X[6 * r + c] * x[c];
        y[r] = s;
    }
}

/* y = X^T x. */
static void mul6t(const double *X, const double *x, double *y)
{
    for (int c = 0; c < 6; c++) {
        double s = 0;
        for (int r = 0; r < 6; r++)
            s += X[6 * r + c] * x[r];
        y[c] = s;
    }
}

/* m x s for motion vectors m = (w, v), s = (sw, sv): (w x sw, v x sw + w x sv). */
static void cross_motion(const double *m, const double *s, double *out)
{
    double a[3], b[3];
    out[0] = m[1] * s[2] - m[2] * s[1], out[1] = m[2] * s[0] - m[0] * s[2];
    out[2] = m[0] * s[1] - m[1] * s[0];
    a[0] = m[4] * s[2] - m[5] * s[1], a[1] = m[5] * s[0] - m[3] * s[2];
    a[2] = m[3] * s[1] - m[4] * s[0];
    b[0] = m[1] * s[5] - m[2] * s[4], b[1] = m[2] * s[3] - m[0] * s[5];
    b[2] = m[0] * s[4] - m[1] * s[3];
    out[3] = a[0] + b[0], out[4] = a[1] + b[1], out[5] = a[2] + b[2];
}

/* m x* f for a motion m = (w, v) and a force f = (n, f): (w x n + v x f, w x f). */
static void cross_force(const double *m, const double *f, double *out)
{
    out[0] = m[1] * f[2] - m[2] * f[1] + m[4] * f[5] - m[5] * f[4];
    out[1] = m[2] * f[0] - m[0] * f[2] + m[5] * f[3] - m[3] * f[5];
    out[2] = m[0] * f[1] - m[1] * f[0] + m[3] * f[4] - m[4] * f[3];
    out[3] = m[1] * f[5] - m[2] * f[4], out[4] = m[2] * f[3] - m[0] * f[5];
    out[5] = m[0] * f[4] - m[1] * f[3];
}

/* The motion transform X (6 x 6) of joint j at q from its parent's frame. */
static void joint_transform(const aba_model *M, int64_t j, double q, double *X)
{
    const double *e = M->axis + 3 * j, *Rp = M->R + 9 * j, *tp = M->t + 3 * j;
    double Rl[9], tl[3];
    if (M->kind[j] == 0) {
        const double c = cos(q), s = sin(q), u = 1 - c;
        const double G[9] = {c + u * e[0] * e[0], u * e[0] * e[1] - s * e[2],
                             u * e[0] * e[2] + s * e[1], u * e[1] * e[0] + s * e[2],
                             c + u * e[1] * e[1], u * e[1] * e[2] - s * e[0],
                             u * e[2] * e[0] - s * e[1], u * e[2] * e[1] + s * e[0],
                             c + u * e[2] * e[2]};
        matmul3(Rp, G, Rl);
        tl[0] = tp[0], tl[1] = tp[1], tl[2] = tp[2];
    } else {
        const double d[3] = {e[0] * q, e[1] * q, e[2] * q};
        memcpy(Rl, Rp, sizeof Rl);
        affine3(Rp, d, tp, tl);
    }
    /* E = Rl^T; the lower-left block -E [r]x */
    memset(X, 0, 36 * sizeof(double));
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            X[6 * r + c] = X[6 * (r + 3) + c + 3] = Rl[3 * c + r];
    const double rx[9] = {0, -tl[2], tl[1], tl[2], 0, -tl[0], -tl[1], tl[0], 0};
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            double s = 0;
            for (int k = 0; k < 3; k++)
                s += Rl[3 * k + r] * rx[3 * k + c];
            X[6 * (r + 3) + c] = -s;
        }
}

/* The joint's motion subspace S (6,). */
static void subspace(const aba_model *M, int64_t j, double *S)
{
    const double *e = M->axis + 3 * j;
    memset(S, 0, 6 * sizeof(double));
    memcpy(S + (M->kind[j] == 0 ? 0 : 3), e, 3 * sizeof(double));
}

/* ddq (nv) = aba(q, qd, tau); w: J * ABA_JOINT doubles.  What is not finite propagates, as
   in Pinocchio's. */
static void aba_point(const aba_model *M, const double *q, const double *qd, const double *tau,
                     double *ddq, double *w)
{
    const int64_t J = M->J;
    double *base = w; /* joint 0: v = 0, a = -gravity */
    memset(base, 0, ABA_JOINT * sizeof(double));
    double *a0 = base + 98;
    a0[3] = -M->gravity[0], a0[4] = -M->gravity[1], a0[5] = -M->gravity[2];
    for (int64_t j = 1; j < J; j++) {
        double *X = w + ABA_JOINT * j, *v = X + 36, *c = v + 6, *IA = c + 6, *pA = IA + 36;
        const double *vp = w + ABA_JOINT * M->parent[j] + 36;
        double S[6], Sqd[6], Iv[6];
        joint_transform(M, j, q[j - 1], X);
        subspace(M, j, S);
        mul6(X, vp, v);
        for (int k = 0; k < 6; k++)
            Sqd[k] = S[k] * qd[j - 1], v[k] += Sqd[k];
        cross_motion(v, Sqd, c);
        memcpy(IA, M->I + 36 * j, 36 * sizeof(double));
        mul6(IA, v, Iv);
        cross_force(v, Iv, pA);
    }
    for (int64_t j = J - 1; j >= 1; j--) {
        double *X = w + ABA_JOINT * j, *c = X + 42, *IA = X + 48, *pA = X + 84;
        double *U = X + 90, *D = X + 96, *u = X + 97;
        double S[6];
        subspace(M, j, S);
        mul6(IA, S, U);
        *D = M->armature[j];
        double Sp = 0;
        for (int k = 0; k < 6; k++)
            *D += S[k] * U[k], Sp += S[k] * pA[k];
        *u = tau[j - 1] - Sp;
        if (M->parent[j] == 0)
            continue;
        double *P = w + ABA_JOINT * M->parent[j], *IAp = P + 48, *pAp = P + 84;
        double Ia[36], pa[6], Iac[6], XtIa[36];
        for (int r = 0; r < 6; r++)
            for (int k = 0; k < 6; k++)
                Ia[6 * r + k] = IA[6 * r + k] - U[r] * U[k] / *D;
        mul6(Ia, c, Iac);
        for (int k = 0; k < 6; k++)
            pa[k] = pA[k] + Iac[k] + U[k] * *u / *D;
        /* IA_parent += X^T Ia X, pA_parent += X^T pa */
        for (int r = 0; r < 6; r++)
            for (int k = 0; k < 6; k++) {
                double s = 0;
                for (int l = 0; l < 6; l++)
                    s += X[6 * l + r] * Ia[6 * l + k];
                XtIa[6 * r + k] = s;
            }
        for (int r = 0; r < 6; r++)
            for (int k = 0; k < 6; k++) {
                double s = 0;
                for (int l = 0; l < 6; l++)
                    s += XtIa[6 * r + l] * X[6 * l + k];
                IAp[6 * r + k] += s;
            }
        double Xtp[6];
        mul6t(X, pa, Xtp);
        for (int k = 0; k < 6; k++)
            pAp[k] += Xtp[k];
    }
    for (int64_t j = 1; j < J; j++) {
        double *X = w + ABA_JOINT * j, *c = X + 42, *U = X + 90, *a = X + 98;
        const double *ap = w + ABA_JOINT * M->parent[j] + 98;
        const double D = X[96], u = X[97];
        double S[6];
        subspace(M, j, S);
        mul6(X, ap, a);
        double Ua = 0;
        for (int k = 0; k < 6; k++)
            a[k] += c[k], Ua += U[k] * a[k];
        const double qdd = (u - Ua) / D;
        ddq[j - 1] = qdd;
        for (int k = 0; k < 6; k++)
            a[k] += S[k] * qdd;
    }
}

int64_t ms_aba_scratch(int64_t J)
{
    return ABA_JOINT * J + 16 * (J - 1);
}

/* ddq (B, nv) at B points. */
void ms_aba(const aba_model *M, int64_t B, const double *q, const double *qd,
            const double *tau, double *ddq, double *w)
{
    const int64_t nv = M->J - 1;
    for (int64_t b = 0; b < B; b++)
        aba_point(M, q + nv * b, qd + nv * b, tau + nv * b, ddq + nv * b, w);
}

/* abareplay.py's loop: RK4 over the K knot intervals h (K,) of xdot = scale (qd, aba(q, qd,
   tau)) with the torques tau (2 S K + 1, nv) at the stage times, level l stepping stride[l]
   finest substeps at a time, into x (L, K + 1, 2 nv): x[:, 0] the start; a level stops at the
   first knot whose state is not finite (stored there, NaN after it), and where the finest
   does, every level is NaN after that knot.  Returns whether the finest level stayed
   finite. */
int ms_aba_replay(const aba_model *M, int64_t K, const double *h, const double *tau,
                  int64_t S, int64_t L, const int64_t *stride, const double *start,
                  double scale, double *x, double *w)
{
    const int64_t nv = M->J - 1, n = 2 * nv;
    double *k1 = w + ABA_JOINT * M->J, *k2 = k1 + nv, *k3 = k2 + nv, *k4 = k3 + nv;
    double *q = k4 + nv, *v = q + nv, *q2 = v + nv, *v2 = q2 + nv, *q3 = v2 + nv;
    double *v3 = q3 + nv, *q4 = v3 + nv, *v4 = q4 + nv;
    int64_t lost = K; /* the interval after which the finest level left the finite numbers */
    for (int64_t i = 0; i < L * (K + 1) * n; i++)
        x[i] = NAN;
    for (int64_t l = 0; l < L; l++) {
        double *xl = x + l * (K + 1) * n;
        const int64_t s = stride[l];
        memcpy(xl, start, n * sizeof(double));
        memcpy(q, start, nv * sizeof(double));
        memcpy(v, start + nv, nv * sizeof(double));
        for (int64_t j = 0; j < K; j++) {
            const double H = scale * h[j] / S * s;
            for (int64_t o = 2 * S * j; o < 2 * S * (j + 1); o += 2 * s) {
                aba_point(M, q, v, tau + nv * o, k1, w);
                for (int64_t i = 0; i < nv; i++)
                    q2[i] = q[i] + 0.5 * H * v[i], v2[i] = v[i] + 0.5 * H * k1[i];
                aba_point(M, q2, v2, tau + nv * (o + s), k2, w);
                for (int64_t i = 0; i < nv; i++)
                    q3[i] = q[i] + 0.5 * H * v2[i], v3[i] = v[i] + 0.5 * H * k2[i];
                aba_point(M, q3, v3, tau + nv * (o + s), k3, w);
                for (int64_t i = 0; i < nv; i++)
                    q4[i] = q[i] + H * v3[i], v4[i] = v[i] + H * k3[i];
                aba_point(M, q4, v4, tau + nv * (o + 2 * s), k4, w);
                for (int64_t i = 0; i < nv; i++) {
                    q[i] += H / 6 * (v[i] + 2 * v2[i] + 2 * v3[i] + v4[i]);
                    v[i] += H / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
                }
            }
            memcpy(xl + (j + 1) * n, q, nv * sizeof(double));
            memcpy(xl + (j + 1) * n + nv, v, nv * sizeof(double));
            int alive = 1;
            for (int64_t i = 0; i < nv; i++)
                alive = alive && isfinite(q[i]) && isfinite(v[i]);
            if (!alive) {
                if (l == L - 1)
                    lost = j;
                break;
            }
        }
    }
    for (int64_t l = 0; l < L && lost < K; l++)
        for (int64_t i = (lost + 2) * n; i < (K + 1) * n; i++)
            x[l * (K + 1) * n + i] = NAN;
    return lost == K;
}
