/* The exact-distance barrier of a robot among world shapes, with its gradient and Hessian in
   the joints (backends.pinocchio.distance_native; the numbers of distance_barrier.py): its
   own forward kinematics from the reduced Pinocchio model's numbers (placements.c, shared
   with checker.c), the frames' (collision spheres') world positions and point Jacobians,
   the shapes' jets of spec/distance.py and the self-collision pairs' of
   selfcollision.pair_barrier.

   The model comes as two arrays, read by distance_open: I (int64) and D (double),

     I = [nq, J, F, S, E, K, G, X, ipow | parent[J], idx_q[J], type[J] | joint[F] |
          sstart[J + 1], support[sstart[J]] | fstart[F + 1], entry[E] | kind[S] |
          a[K], b[K] | pstart[G + 1], gja[G], gjb[G], xstart[G + 1], xjoint[X], xside[X]]
     D = [axis[3 J], R[9 J], t[3 J] | local[3 F] | param[17 S] | s[K] | c, p, reach |
          cut[2 S] | pcut[2 K] | bound[S] | meshes]

   Joints: J of them (0 the universe), each placed by (R, t) in its parent's frame (R
   row-major) and moving by a rotation by q about its unit axis (type 0) or a translation by
   q along it (type 1): oMi[j] = oMi[parent[j]] * (R, t) * M_j(q[idx_q[j]]).  The joints that
   move joint j (j and its ancestors but the universe), root first, are support[sstart[j] ..
   sstart[j + 1]] (their coordinates increase along it).  Frames: F points ``local`` of their
   joints, p_f = oMi[joint].R local + oMi[joint].t, with their Jacobian's columns, for the
   joints i that move them (world axis w_i through o_i),

     J_f,i = w_i x (p_f - o_i)   (revolute),     J_f,i = w_i   (prismatic),

   and second derivatives H_f[i, k] = H_f[k, i] = w_i x J_f,k for i a revolute joint that
   moves k (pointjets.py).

   World: S shapes of kind and numbers param (17 each, the margin last; kinds as checker.c's), E entries
   (entry[e] the shape of entry e, those of frame f entry[fstart[f] ..]), each a term
   c / g^p of beta = 1 + sum c / g^p at the frame's position y, with g the shape's barrier
   function (spec/distance.py):

     0 sphere     m, rho^2:          g = |y - m|^2 / rho^2 - 1
     1 box        m, ., h, l:        z = y - m,        g = (1 + d / l)^2 - 1, d = box(z; h)
     2 turned box m, R, h, l:        z = R^T (y - m),  as 1
     3 cylinder   m, e, r, H, l:     d beside, beyond a face or a rim (spec/distance.py)
     4 capsule    m, e, L, r, l:     d = |y - m - clip(t, -L, L) e| - r
     5 mesh       m, o, P, T, closed, rho, ., l at 15:  d = |y - c| - margin, c the nearest
                  point of the mesh at meshes + o (meshdistance.c: P leaves, T triangles,
                  closed whether it has an inside; rho its ball's radius about m)

   with the box's numbers at param[12 ..] (its R, the identity for kind 1, at param[3 ..]).
   Self: K pairs of frames (a, b), g = s |d|^2 - 1, d = p_a - p_b, s = 1 / (r_a + r_b +
   margin)^2, in G groups by their frames' joints (gja, gjb), group g's pairs pstart[g] ..;
   the joints that move one frame of a group's and not the other are xjoint[xstart[g] ..],
   their coordinates increasing, xside 0 for a's and 1 for b's.

   Per term w1 = -p c / g^(p + 1) and w2 = p (p + 1) c / g^(p + 2) (ipow: p as an integer
   1 .. 16, else 0 and pow).  The terms are summed per frame first, the world's
   phi'_f = sum w1 grad g, phi''_f = sum (w2 grad g grad g^T + w1 hess g), and a pair's
   gamma = 2 s w1 as phi'_a += gamma d, phi'_b -= gamma d, phi''_a += gamma I, phi''_b +=
   gamma I, and carried to the joints once per frame,

     dbeta += J_f^T phi'_f,    ddbeta += J_f^T phi''_f J_f + phi'_f . H_f.

   What of a pair's second derivatives, 4 s^2 w2 u u^T + gamma dJ^T dJ (dJ = J_a - J_b,
   u = dJ^T d: selfcollision.pair_barrier's), that leaves is summed over a group's pairs
   through moments.  mu u u^T, mu = 4 s^2 w2, lives on the columns of one frame alone (u is
   0 on the joints that move both: they move the pair rigidly), where u_i = alpha_i . z,
   z = (r_a x d, d), alpha_i = (w_i, w_i x (o_ja - o_i)) for a revolute joint, (0, w_i) for
   a prismatic one, negated for b's (J_b,i . d = J_a,i . d, (w_i x d) . d = 0): it is
   alpha^T Z alpha, Z = sum mu z z^T.  And -gamma (J_a^T J_b + J_b^T J_a), from the moments
   about the joints' origins o_ja, o_jb (r_a = p_a - o_ja, r_b = p_b - o_jb):
   Gamma = sum gamma, m_a = sum gamma r_a, m_b = sum gamma r_b, M = sum gamma r_a r_b^T.
   With J_a,i = w_i x r_a + c_i, c_i = w_i x (o_ja - o_i) (revolute; 0 x r_a + w_i for a
   prismatic joint), and J_b,j alike,

     sum gamma J_a,i . J_b,j = (w_i . w_j) tr M - w_j . M w_i + c_i . (w_j x m_b)
                               + c_j . (w_i x m_a) + Gamma c_i . c_j

   (a prismatic joint's w x terms dropped).

   With a reach R > 0 (metric.barrier.reach, reach.py), each term is c / g^p S(x), S the
   smootherstep 1 - x^3 (10 - 15 x + 6 x^2) of x = (g - g_a) / (g_R - g_a), 1 below g_a and
   0 beyond g_R, where (g_a, g_R) of a shape is cut[2 s ..] and of a pair pcut[2 k ..]: the
   term's g at the gaps R / 2 and R.  A shape whose bounding ball (its squared radius plus R,
   bound[s]) holds no frame adds nothing there and is skipped before its distance, a pair
   beyond its g_R is skipped after its g, and a frame with no term left carries nothing to
   the joints.  Without a reach (0) g_a = g_R = inf and bound = inf: the terms above.

   Where a term has no value (g <= 0: a frame inside a shape, a pair inside its reach) or q
   is not finite, beta and its derivatives are NaN (every entry), as numpy's. */

typedef struct {
    int64_t nq, J, F, S, E, K, G, X, ipow;
    const int64_t *parent, *idx_q, *type, *joint, *sstart, *support, *fstart, *entry, *kind;
    const int64_t *a, *b, *pstart, *gja, *gjb, *xstart, *xjoint, *xside;
    const double *axis, *R, *t, *local, *param, *s, *cut, *pcut, *bound, *mesh;
    double c, p, reach;
    /* scratch: the joints' world placements and axes, the frames' positions, phi' and the
       pairs' gammas, their Jacobians (F x nq x 3, zero outside their joints' columns) */
    double *oR, *ot, *w, *pos, *phi, *phiI, *Jf;
} distance;

/* Doubles of scratch a call needs: 15 J + 7 F + 3 nq F. */
int64_t ms_distance_scratch(const int64_t *I)
{
    return 15 * I[1] + 7 * I[2] + 3 * I[0] * I[2];
}

static void distance_open(distance *C, const int64_t *I, const double *D, double *work)
{
    C->nq = I[0], C->J = I[1], C->F = I[2], C->S = I[3], C->E = I[4], C->K = I[5];
    C->G = I[6], C->X = I[7], C->ipow = I[8];
    const int64_t *i = I + 9;
    C->parent = i, C->idx_q = i + C->J, C->type = i + 2 * C->J, i += 3 * C->J;
    C->joint = i, i += C->F;
    C->sstart = i, i += C->J + 1;
    C->support = i, i += C->sstart[C->J];
    C->fstart = i, i += C->F + 1;
    C->entry = i, i += C->E;
    C->kind = i, i += C->S;
    C->a = i, C->b = i + C->K, i += 2 * C->K;
    C->pstart = i, i += C->G + 1;
    C->gja = i, C->gjb = i + C->G, i += 2 * C->G;
    C->xstart = i, i += C->G + 1;
    C->xjoint = i, C->xside = i + C->X;
    C->axis = D, C->R = D + 3 * C->J, C->t = D + 12 * C->J, D += 15 * C->J;
    C->local = D, D += 3 * C->F;
    C->param = D, D += 17 * C->S;
    C->s = D, D += C->K;
    C->c = D[0], C->p = D[1], C->reach = D[2], D += 3;
    C->cut = D, D += 2 * C->S;
    C->pcut = D, D += 2 * C->K;
    C->bound = D, C->mesh = D + C->S;
    C->oR = work, C->ot = work + 9 * C->J, C->w = work + 12 * C->J;
    C->pos = work + 15 * C->J, C->phi = C->pos + 3 * C->F, C->phiI = C->phi + 3 * C->F;
    C->Jf = C->phiI + C->F;
    /* the columns no joint of a frame moves stay zero */
    memset(C->Jf, 0, (size_t)(3 * C->nq * C->F) * sizeof(double));
}

static inline double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* The joints' world placements and axes and the frames' positions at q (placements.c's
   forward kinematics), with the frames' Jacobians where ``jacobians``; 0 where q is not
   finite. */
static int distance_place(distance *C, const double *q, int jacobians)
{
    if (!place_joints(C->J, C->nq, C->parent, C->type, C->idx_q, C->axis, C->R, C->t, q, C->oR,
                      C->ot))
        return 0;
    static const double zero[3] = {0, 0, 0};
    for (int64_t j = 1; j < C->J; j++) /* the world axes (a joint's motion keeps its axis) */
        affine3(C->oR + 9 * j, C->axis + 3 * j, zero, C->w + 3 * j);
    for (int64_t f = 0; f < C->F; f++) {
        const int64_t j = C->joint[f];
        double *p = C->pos + 3 * f;
        affine3(C->oR + 9 * j, C->local + 3 * f, C->ot + 3 * j, p);
        if (!jacobians)
            continue;
        for (int64_t k = C->sstart[j]; k < C->sstart[j + 1]; k++) {
            const int64_t i = C->support[k];
            double *col = C->Jf + 3 * (f * C->nq + C->idx_q[i]);
            const double *wi = C->w + 3 * i, *oi = C->ot + 3 * i;
            if (C->type[i] == 0) {
                const double r[3] = {p[0] - oi[0], p[1] - oi[1], p[2] - oi[2]};
                cross3(wi, r, col);
            } else {
                col[0] = wi[0], col[1] = wi[1], col[2] = wi[2];
            }
        }
    }
    return 1;
}

/* The weights of a term c / g^p: its value v, w1 = -p v / g and w2 = -(p + 1) w1 / g (g^p by
   products for an integer p, ipow, else pow). */
static inline void term_weights(const distance *C, double g, double *v, double *w1, double *w2)
{
    const double ig = 1.0 / g;
    if (C->ipow > 0) {
        double out = ig;
        for (int64_t i = 1; i < C->ipow; i++)
            out *= ig;
        *v = C->c * out;
    } else {
        *v = C->c / pow(g, C->p);
    }
    *w1 = -C->p * *v * ig;
    *w2 = -(C->p + 1) * *w1 * ig;
}

/* c / g^p alone, as term_weights gives it (the value path's beta is the jets' to the bit). */
static inline double term_value(const distance *C, double g)
{
    if (C->ipow == 0)
        return C->c / pow(g, C->p);
    const double ig = 1.0 / g;
    double out = ig;
    for (int64_t i = 1; i < C->ipow; i++)
        out *= ig;
    return C->c * out;
}

/* The smootherstep S(x) = 1 - x^3 (10 - 15 x + 6 x^2) of the fade (the header), one
   expression for the jets and the values (the same bits). */
static inline double fade(double x)
{
    return 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
}

/* The weights of a term c / g^p S within a reach (the header): 0 beyond g_R (ga, gR: the
   term's cut), else 1 with v, w1, w2 of c / g^p S, which are term_weights' below g_a. */
static inline int cut_weights(const distance *C, double g, const double *cut, double *v,
                              double *w1, double *w2)
{
    if (g >= cut[1])
        return 0;
    term_weights(C, g, v, w1, w2);
    if (g > cut[0]) { /* the fade: S, S' and S'' in g */
        const double width = cut[1] - cut[0], x = (g - cut[0]) / width, y = 1.0 - x;
        const double S = fade(x);
        const double S1 = -30.0 * x * x * y * y / width;
        const double S2 = -60.0 * x * y * (y - x) / (width * width);
        *w2 = *w2 * S + 2.0 * *w1 * S1 + *v * S2;
        *w1 = *w1 * S + *v * S1;
        *v *= S;
    }
    return 1;
}

/* c / g^p S alone, as cut_weights gives it (the value path's beta is the jets' to the bit). */
static inline double cut_value(const distance *C, double g, const double *cut)
{
    if (g >= cut[1])
        return 0.0;
    double v = term_value(C, g);
    if (g > cut[0]) {
        const double x = (g - cut[0]) / (cut[1] - cut[0]);
        v *= fade(x);
    }
    return v;
}

/* mesh_hold (meshdistance.c) of the mesh of numbers w at y, its nearest point sought within
   the reach of its margin (beyond, its term adds nothing), everywhere without a reach. */
static inline int mesh_at(const distance *C, const double *w, const double *y, double *d0,
                          double *u, double *e, int *region)
{
    const double limit = C->reach > 0 ? w[16] + C->reach : INFINITY;
    return mesh_hold(C->mesh + (int64_t)w[3], (int64_t)w[4], (int64_t)w[5], w[6] != 0, y,
                     limit, d0, u, e, region);
}

/* H += a u u^T for the symmetric 3 x 3 H packed as xx, xy, xz, yy, yz, zz. */
static inline void outer_add(double *H, double a, const double *u)
{
    const double au[3] = {a * u[0], a * u[1], a * u[2]};
    H[0] += au[0] * u[0], H[1] += au[0] * u[1], H[2] += au[0] * u[2];
    H[3] += au[1] * u[1], H[4] += au[1] * u[2], H[5] += au[2] * u[2];
}

static inline double sign_of(double x)
{
    return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0);
}

/* The term of the shape of kind k and numbers w at the frame's position y added to beta,
   phi' and phi'' (packed; the caller's); 0 where it has no value (g <= 0).  Beside the
   sphere's, with d the distance, u = grad d and hess d = hu u u^T + what its region adds
   (spec/distance.py), g = (1 + d / l)^2 - 1 and its slope sl = 2 (1 + d / l) / l:

     phi' += w1 sl u,
     phi'' += (w2 sl^2 + 2 w1 / l^2 + w1 sl hu) u u^T + w1 sl (hess d - hu u u^T),

   with hess d - hu u u^T (hu) R P_A R^T / d (-1 / d) beside a box's edge or corner, 0 (0) on
   its face; 0 (0) beyond a cylinder's face, (I - e e^T) / rho (-1 / rho) beside it,
   ((1 - a / rho) (n n^T + e e^T) + a / rho I) / d (-1 / d) beyond a rim; (I - [|t| < L] e
   e^T) / |gap| (-1 / |gap|) for a capsule; 0 (0) on a mesh's face, (I - e e^T) / d0 (-1 / d0)
   by its edge e, I / d0 (-1 / d0) by a corner (d0 = |y - c|).  Returns 0 inside the shape (no value), 1 where
   the term adds nothing (beyond the reach), 2 where it adds. */
static inline int world_term(const distance *C, int64_t sh, const double *y, double *value,
                             double *phi, double *Phi)
{
    const int64_t k = C->kind[sh];
    const double *w = C->param + 17 * sh, *cut = C->cut + 2 * sh;
    const double r[3] = {y[0] - w[0], y[1] - w[1], y[2] - w[2]};
    if (dot3(r, r) >= C->bound[sh])
        return 1;
    double v, w1, w2;
    if (k == 0) { /* g = |r|^2 / rho^2 - 1, grad g = 2 r / rho^2, hess g = 2 / rho^2 I */
        const double rho2 = w[3], g = dot3(r, r) / rho2 - 1;
        if (!(g > 0))
            return 0;
        if (!cut_weights(C, g, cut, &v, &w1, &w2))
            return 1;
        const double grad[3] = {2 * r[0] / rho2, 2 * r[1] / rho2, 2 * r[2] / rho2};
        const double diagonal = w1 * (2 / rho2);
        *value += v;
        phi[0] += w1 * grad[0], phi[1] += w1 * grad[1], phi[2] += w1 * grad[2];
        outer_add(Phi, w2, grad);
        Phi[0] += diagonal, Phi[3] += diagonal, Phi[5] += diagonal;
        return 2;
    }
    const double *R = w + 3, *e = w + 3;
    double d, d0 = 1, u[3], n[3] = {0, 0, 0}, rho = 1, a = 0, hu = 0; /* d0: to the shape
                                                                         itself, d = d0 - m */
    int active[3] = {0, 0, 0}, region = 0; /* box: edges or corner; cylinder: 1 face, 2 side,
                                              3 rim; capsule: 1 beside its segment */
    if (k == 1 || k == 2) { /* z = R^T r, w_i = |z_i| - h_i on the active axes A */
        const double *h = w + 12;
        double z[3], o[3];
        if (k == 1)
            z[0] = r[0], z[1] = r[1], z[2] = r[2];
        else
            z[0] = r[0] * R[0] + r[1] * R[3] + r[2] * R[6],
            z[1] = r[0] * R[1] + r[1] * R[4] + r[2] * R[7],
            z[2] = r[0] * R[2] + r[1] * R[5] + r[2] * R[8];
        o[0] = fabs(z[0]) - h[0], o[1] = fabs(z[1]) - h[1], o[2] = fabs(z[2]) - h[2];
        active[0] = o[0] > 0, active[1] = o[1] > 0, active[2] = o[2] > 0;
        region = active[0] + active[1] + active[2];
        if (!region)
            return 0;
        o[0] = active[0] ? o[0] : 0.0, o[1] = active[1] ? o[1] : 0.0;
        o[2] = active[2] ? o[2] : 0.0;
        d0 = sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        const double gz[3] = {sign_of(z[0]) * o[0] / d0, sign_of(z[1]) * o[1] / d0,
                              sign_of(z[2]) * o[2] / d0};
        d = d0 - w[16]; /* the box grown by its margin, edges rounded */
        if (k == 1)
            u[0] = gz[0], u[1] = gz[1], u[2] = gz[2];
        else
            u[0] = R[0] * gz[0] + R[1] * gz[1] + R[2] * gz[2],
            u[1] = R[3] * gz[0] + R[4] * gz[1] + R[5] * gz[2],
            u[2] = R[6] * gz[0] + R[7] * gz[1] + R[8] * gz[2];
        hu = region > 1 ? -1.0 / d0 : 0.0;
    } else if (k == 3) { /* a = rho - r, b = |t| - H, d less the margin */
        const double t = dot3(r, e);
        const double radial[3] = {r[0] - t * e[0], r[1] - t * e[1], r[2] - t * e[2]};
        rho = sqrt(dot3(radial, radial));
        a = rho - w[6];
        const double b = fabs(t) - w[7], st = sign_of(t);
        if (b > 0 && a <= 0) { /* beyond a face: d = b, u = sign(t) e, hess d = 0 */
            d0 = b, d = b - w[16], region = 1;
            u[0] = st * e[0], u[1] = st * e[1], u[2] = st * e[2];
        } else if (!(a > 0)) {
            return 0;
        } else {
            n[0] = radial[0] / rho, n[1] = radial[1] / rho, n[2] = radial[2] / rho;
            if (!(b > 0)) { /* beside it: d = a, u = n */
                d0 = a, d = a - w[16], region = 2, hu = -1.0 / rho;
                u[0] = n[0], u[1] = n[1], u[2] = n[2];
            } else { /* beyond a rim: d = hypot(a, b), u = (a n + b sign(t) e) / d */
                d0 = hypot(a, b);
                d = d0 - w[16], region = 3, hu = -1.0 / d0;
                u[0] = (a * n[0] + b * st * e[0]) / d0;
                u[1] = (a * n[1] + b * st * e[1]) / d0;
                u[2] = (a * n[2] + b * st * e[2]) / d0;
            }
        }
    } else if (k == 5) { /* the mesh's nearest point (meshdistance.c), e in n */
        const int hold = mesh_at(C, w, y, &d0, u, n, &region);
        if (hold != 2)
            return hold;
        d = d0 - w[16], hu = region ? -1.0 / d0 : 0.0;
    } else { /* the segment's nearest point, |gap| = rho */
        const double t = dot3(r, e), L = w[6];
        const double clip = t < -L ? -L : (t > L ? L : t);
        const double gap[3] = {r[0] - clip * e[0], r[1] - clip * e[1], r[2] - clip * e[2]};
        rho = sqrt(dot3(gap, gap));
        d = rho - w[7];
        if (!(d > 0))
            return 0;
        u[0] = gap[0] / rho, u[1] = gap[1] / rho, u[2] = gap[2] / rho;
        hu = -1.0 / rho, region = fabs(t) < L;
    }
    const double ell = w[k == 3 || k == 4 ? 8 : 15], f = 1.0 + d / ell;
    const double g = f * f - 1.0, slope = 2.0 * f / ell;
    if (!(g > 0))
        return 0;
    if (!cut_weights(C, g, cut, &v, &w1, &w2))
        return 1;
    const double wa = w1 * slope;
    *value += v;
    phi[0] += wa * u[0], phi[1] += wa * u[1], phi[2] += wa * u[2];
    outer_add(Phi, w2 * slope * slope + w1 * (2.0 / (ell * ell)) + wa * hu, u);
    if (k == 1 || k == 2) {
        if (region < 2)
            return 2;
        const double s = wa / d0;
        for (int i = 0; i < 3; i++)
            if (active[i]) {
                if (k == 1) {
                    Phi[i == 0 ? 0 : (i == 1 ? 3 : 5)] += s;
                } else {
                    const double col[3] = {R[i], R[3 + i], R[6 + i]};
                    outer_add(Phi, s, col);
                }
            }
    } else if (k == 3 && region == 2) {
        const double s = wa / rho;
        outer_add(Phi, -s, e);
        Phi[0] += s, Phi[3] += s, Phi[5] += s;
    } else if (k == 3 && region == 3) {
        const double s = wa / d0, side = (1.0 - a / rho) * s, around = a / rho * s;
        outer_add(Phi, side, n);
        outer_add(Phi, side, e);
        Phi[0] += around, Phi[3] += around, Phi[5] += around;
    } else if (k == 5 && region) {
        const double s = wa / d0;
        if (region == 1)
            outer_add(Phi, -s, n);
        Phi[0] += s, Phi[3] += s, Phi[5] += s;
    } else if (k == 4) {
        const double s = wa / rho;
        if (region)
            outer_add(Phi, -s, e);
        Phi[0] += s, Phi[3] += s, Phi[5] += s;
    }
    return 2;
}

/* g alone (the value path), world_term's to the bit; -1 inside the shape (no value), +inf
   where a mesh has no point within its limit. */
static double barrier_value(const distance *C, int64_t k, const double *w, const double *y)
{
    const double r[3] = {y[0] - w[0], y[1] - w[1], y[2] - w[2]};
    double d;
    switch (k) {
    case 0:
        return dot3(r, r) / w[3] - 1;
    case 1:
    case 2: {
        double z[3], out2 = 0;
        int any = 0;
        if (k == 1)
            z[0] = r[0], z[1] = r[1], z[2] = r[2];
        else
            for (int c = 0; c < 3; c++)
                z[c] = r[0] * w[3 + c] + r[1] * w[6 + c] + r[2] * w[9 + c];
        for (int i = 0; i < 3; i++) {
            const double over = fabs(z[i]) - w[12 + i];
            if (over > 0)
                any = 1, out2 += over * over;
        }
        if (!any)
            return -1.0;
        d = sqrt(out2) - w[16];
        break;
    }
    case 3: {
        const double *e = w + 3, t = dot3(r, e);
        const double radial[3] = {r[0] - t * e[0], r[1] - t * e[1], r[2] - t * e[2]};
        const double a = sqrt(dot3(radial, radial)) - w[6], h = fabs(t) - w[7];
        if (a > 0 && h > 0)
            d = hypot(a, h) - w[16];
        else if (a > 0 || h > 0)
            d = (a > h ? a : h) - w[16];
        else
            return -1.0;
        break;
    }
    case 5: {
        double d0, u[3], e[3];
        int region;
        const int hold = mesh_at(C, w, y, &d0, u, e, &region);
        if (hold != 2)
            return hold ? INFINITY : -1.0;
        d = d0 - w[16];
        break;
    }
    default: {
        const double *e = w + 3, t = dot3(r, e), L = w[6];
        const double clip = t < -L ? -L : (t > L ? L : t);
        const double gap[3] = {r[0] - clip * e[0], r[1] - clip * e[1], r[2] - clip * e[2]};
        d = sqrt(dot3(gap, gap)) - w[7];
    }
    }
    const double ell = w[k == 3 || k == 4 ? 8 : 15], f = 1.0 + d / ell;
    return f * f - 1.0;
}

/* The pairs of group g0 at the placed configuration: their terms of beta, phi' and phi''
   (phi, phiI), and into ddb (upper triangle) mu u u^T = alpha^T Z alpha and -gamma (J_a^T
   J_b + J_b^T J_a) from the group's moments (the header); 0 where a term has no value. */
static int pair_group(distance *C, int64_t g0, double *value, double *ddb)
{
    const int64_t n = C->nq, ja = C->gja[g0], jb = C->gjb[g0];
    const int64_t x0 = C->xstart[g0], m = C->xstart[g0 + 1] - x0;
    const double *oa = C->ot + 3 * ja, *ob = C->ot + 3 * jb;
    double Gamma = 0, ma[3] = {0, 0, 0}, mb[3] = {0, 0, 0}, M[9] = {0}, Z[21] = {0};
    int any = 0;
    for (int64_t k = C->pstart[g0]; k < C->pstart[g0 + 1]; k++) {
        const int64_t fa = C->a[k], fb = C->b[k];
        const double *pa = C->pos + 3 * fa, *pb = C->pos + 3 * fb, s = C->s[k];
        const double d[3] = {pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]};
        const double g = s * dot3(d, d) - 1.0;
        if (!(g > 0))
            return 0;
        double v, w1, w2;
        if (!cut_weights(C, g, C->pcut + 2 * k, &v, &w1, &w2))
            continue;
        any = 1;
        const double gamma = 2 * s * w1, mu = 4 * s * s * w2;
        *value += v;
        double *phia = C->phi + 3 * fa, *phib = C->phi + 3 * fb;
        phia[0] += gamma * d[0], phia[1] += gamma * d[1], phia[2] += gamma * d[2];
        phib[0] -= gamma * d[0], phib[1] -= gamma * d[1], phib[2] -= gamma * d[2];
        C->phiI[fa] += gamma, C->phiI[fb] += gamma;
        const double ra[3] = {pa[0] - oa[0], pa[1] - oa[1], pa[2] - oa[2]};
        const double rb[3] = {pb[0] - ob[0], pb[1] - ob[1], pb[2] - ob[2]};
        Gamma += gamma;
        const double gr[3] = {gamma * ra[0], gamma * ra[1], gamma * ra[2]};
        ma[0] += gr[0], ma[1] += gr[1], ma[2] += gr[2];
        mb[0] += gamma * rb[0], mb[1] += gamma * rb[1], mb[2] += gamma * rb[2];
        M[0] += gr[0] * rb[0], M[1] += gr[0] * rb[1], M[2] += gr[0] * rb[2];
        M[3] += gr[1] * rb[0], M[4] += gr[1] * rb[1], M[5] += gr[1] * rb[2];
        M[6] += gr[2] * rb[0], M[7] += gr[2] * rb[1], M[8] += gr[2] * rb[2];
        if (m) { /* Z += mu z z^T, packed upper */
            const double z[6] = {ra[1] * d[2] - ra[2] * d[1], ra[2] * d[0] - ra[0] * d[2],
                                 ra[0] * d[1] - ra[1] * d[0], d[0], d[1], d[2]};
            const double mz[6] = {mu * z[0], mu * z[1], mu * z[2], mu * z[3], mu * z[4],
                                  mu * z[5]};
            Z[0] += mz[0] * z[0], Z[1] += mz[0] * z[1], Z[2] += mz[0] * z[2];
            Z[3] += mz[0] * z[3], Z[4] += mz[0] * z[4], Z[5] += mz[0] * z[5];
            Z[6] += mz[1] * z[1], Z[7] += mz[1] * z[2], Z[8] += mz[1] * z[3];
            Z[9] += mz[1] * z[4], Z[10] += mz[1] * z[5];
            Z[11] += mz[2] * z[2], Z[12] += mz[2] * z[3], Z[13] += mz[2] * z[4];
            Z[14] += mz[2] * z[5];
            Z[15] += mz[3] * z[3], Z[16] += mz[3] * z[4], Z[17] += mz[3] * z[5];
            Z[18] += mz[4] * z[4], Z[19] += mz[4] * z[5];
            Z[20] += mz[5] * z[5];
        }
    }
    if (!any)
        return 1;

    /* mu u u^T on the columns of one frame alone */
    double alpha[6 * 64];
    for (int64_t x = 0; x < m; x++) {
        const int64_t i = C->xjoint[x0 + x];
        const double *wi = C->w + 3 * i, *oi = C->ot + 3 * i, sign = C->xside[x0 + x] ? -1 : 1;
        double *al = alpha + 6 * x;
        if (C->type[i] == 0) {
            const double delta[3] = {oa[0] - oi[0], oa[1] - oi[1], oa[2] - oi[2]};
            cross3(wi, delta, al + 3);
            al[0] = sign * wi[0], al[1] = sign * wi[1], al[2] = sign * wi[2];
            al[3] *= sign, al[4] *= sign, al[5] *= sign;
        } else {
            al[0] = al[1] = al[2] = 0.0;
            al[3] = sign * wi[0], al[4] = sign * wi[1], al[5] = sign * wi[2];
        }
    }
    for (int64_t y = 0; y < m; y++) {
        const double *al = alpha + 6 * y;
        double Za[6] = {0, 0, 0, 0, 0, 0}; /* Z alpha_y, Z packed upper */
        int at = 0;
        for (int i = 0; i < 6; i++)
            for (int j = i; j < 6; j++, at++) {
                Za[i] += Z[at] * al[j];
                if (j > i)
                    Za[j] += Z[at] * al[i];
            }
        const int64_t cy = C->idx_q[C->xjoint[x0 + y]];
        for (int64_t x = 0; x <= y; x++) {
            const double *ax = alpha + 6 * x;
            ddb[n * C->idx_q[C->xjoint[x0 + x]] + cy] +=
                ax[0] * Za[0] + ax[1] * Za[1] + ax[2] * Za[2] + ax[3] * Za[3] + ax[4] * Za[4]
                + ax[5] * Za[5];
        }
    }
    /* -gamma (J_a^T J_b + J_b^T J_a) */
    const double trace = M[0] + M[4] + M[8];
    const int64_t *sa = C->support + C->sstart[ja], *sb = C->support + C->sstart[jb];
    const int64_t na = C->sstart[ja + 1] - C->sstart[ja];
    const int64_t nb = C->sstart[jb + 1] - C->sstart[jb];
    double cb[3 * 64], wmb[3 * 64]; /* per joint of b's: c_j and w_j x m_b */
    for (int64_t y = 0; y < nb; y++) {
        const int64_t j = sb[y];
        const double *wj = C->w + 3 * j, *oj = C->ot + 3 * j;
        if (C->type[j] == 0) {
            const double delta[3] = {ob[0] - oj[0], ob[1] - oj[1], ob[2] - oj[2]};
            cross3(wj, delta, cb + 3 * y);
            cross3(wj, mb, wmb + 3 * y);
        } else {
            cb[3 * y] = wj[0], cb[3 * y + 1] = wj[1], cb[3 * y + 2] = wj[2];
        }
    }
    for (int64_t x = 0; x < na; x++) {
        const int64_t i = sa[x], ci = C->idx_q[i];
        const double *wi = C->w + 3 * i, *oi = C->ot + 3 * i;
        const int ri = C->type[i] == 0;
        double c[3], wma[3] = {0, 0, 0}, Mw[3] = {0, 0, 0};
        if (ri) {
            const double delta[3] = {oa[0] - oi[0], oa[1] - oi[1], oa[2] - oi[2]};
            cross3(wi, delta, c);
            cross3(wi, ma, wma);
            for (int r = 0; r < 3; r++)
                Mw[r] = M[3 * r] * wi[0] + M[3 * r + 1] * wi[1] + M[3 * r + 2] * wi[2];
        } else {
            c[0] = wi[0], c[1] = wi[1], c[2] = wi[2];
        }
        for (int64_t y = 0; y < nb; y++) {
            const int64_t j = sb[y], cj = C->idx_q[j];
            const double *wj = C->w + 3 * j, *c2 = cb + 3 * y;
            double E = Gamma * dot3(c, c2) + (ri ? dot3(c2, wma) : 0.0);
            if (C->type[j] == 0)
                E += dot3(c, wmb + 3 * y) + (ri ? dot3(wi, wj) * trace - dot3(wj, Mw) : 0.0);
            if (ci < cj)
                ddb[n * ci + cj] -= E;
            else if (ci > cj)
                ddb[n * cj + ci] -= E;
            else
                ddb[n * ci + ci] -= 2 * E;
        }
    }
    return 1;
}

/* beta and its derivatives (dbeta nq, ddbeta nq x nq, row-major) at the placed
   configuration (the header); 0 where a term has no value. */
static int distance_terms(distance *C, double *beta, double *db, double *ddb)
{
    const int64_t n = C->nq;
    double value = 1.0;
    memset(db, 0, (size_t)n * sizeof(double));
    memset(ddb, 0, (size_t)(n * n) * sizeof(double));
    memset(C->phi, 0, (size_t)(4 * C->F) * sizeof(double)); /* phi and phiI */
    for (int64_t g0 = 0; g0 < C->G; g0++)
        if (!pair_group(C, g0, &value, ddb))
            return 0;
    for (int64_t f = 0; f < C->F; f++) {
        const double *y = C->pos + 3 * f, gI = C->phiI[f];
        double *phi = C->phi + 3 * f, Phi[6] = {gI, 0, 0, gI, 0, gI};
        int any = gI != 0.0 || !(C->reach > 0);
        for (int64_t e = C->fstart[f]; e < C->fstart[f + 1]; e++) {
            const int ok = world_term(C, C->entry[e], y, &value, phi, Phi);
            if (!ok)
                return 0;
            any |= ok == 2;
        }
        if (!any) /* nothing within reach: nothing to carry */
            continue;
        const int64_t j = C->joint[f], *sup = C->support + C->sstart[j];
        const int64_t m = C->sstart[j + 1] - C->sstart[j];
        const double *Jcol = C->Jf + 3 * n * f;
        for (int64_t b = 0; b < m; b++) {
            const int64_t cb = C->idx_q[sup[b]];
            const double *Jb = Jcol + 3 * cb;
            double q[3], v[3];
            db[cb] += dot3(Jb, phi);
            q[0] = Phi[0] * Jb[0] + Phi[1] * Jb[1] + Phi[2] * Jb[2];
            q[1] = Phi[1] * Jb[0] + Phi[3] * Jb[1] + Phi[4] * Jb[2];
            q[2] = Phi[2] * Jb[0] + Phi[4] * Jb[1] + Phi[5] * Jb[2];
            cross3(Jb, phi, v); /* phi . (w_a x J_b) = w_a . (J_b x phi) */
            for (int64_t a = 0; a <= b; a++) {
                const int64_t ia = sup[a], ca = C->idx_q[ia];
                double add = dot3(Jcol + 3 * ca, q);
                if (C->type[ia] == 0)
                    add += dot3(C->w + 3 * ia, v);
                ddb[n * ca + cb] += add;
            }
        }
    }
    for (int64_t i = 0; i < n; i++)
        for (int64_t j = i + 1; j < n; j++)
            ddb[n * j + i] = ddb[n * i + j];
    *beta = value;
    return 1;
}

/* beta alone at the placed configuration; NaN where a term has no value. */
static double distance_value(const distance *C)
{
    double value = 1.0;
    for (int64_t k = 0; k < C->K; k++) {
        const double *pa = C->pos + 3 * C->a[k], *pb = C->pos + 3 * C->b[k];
        const double d[3] = {pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]};
        const double g = C->s[k] * dot3(d, d) - 1.0;
        if (!(g > 0))
            return NAN;
        value += cut_value(C, g, C->pcut + 2 * k);
    }
    for (int64_t f = 0; f < C->F; f++)
        for (int64_t e = C->fstart[f]; e < C->fstart[f + 1]; e++) {
            const int64_t sh = C->entry[e];
            const double *y = C->pos + 3 * f, *w = C->param + 17 * sh;
            const double r[3] = {y[0] - w[0], y[1] - w[1], y[2] - w[2]};
            if (dot3(r, r) >= C->bound[sh])
                continue;
            const double g = barrier_value(C, C->kind[sh], w, y);
            if (!(g > 0))
                return NAN;
            value += cut_value(C, g, C->cut + 2 * sh);
        }
    return value;
}

/* beta[b], dbeta[b] (nq) and ddbeta[b] (nq x nq) at the configurations X[b] (B x nq). */
int ms_distance_jets(const int64_t *I, const double *D, int64_t B, const double *X,
                     double *beta, double *dbeta, double *ddbeta, double *work)
{
    distance C;
    distance_open(&C, I, D, work);
    const int64_t n = C.nq;
    for (int64_t b = 0; b < B; b++) {
        double *db = dbeta + n * b, *ddb = ddbeta + n * n * b;
        if (!(distance_place(&C, X + n * b, 1) && distance_terms(&C, beta + b, db, ddb))) {
            beta[b] = NAN;
            for (int64_t i = 0; i < n; i++)
                db[i] = NAN;
            for (int64_t i = 0; i < n * n; i++)
                ddb[i] = NAN;
        }
    }
    return 0;
}

/* beta[b] alone at the configurations X[b] (B x nq). */
int ms_distance_values(const int64_t *I, const double *D, int64_t B, const double *X,
                       double *beta, double *work)
{
    distance C;
    distance_open(&C, I, D, work);
    for (int64_t b = 0; b < B; b++)
        beta[b] = distance_place(&C, X + C.nq * b, 0) ? distance_value(&C) : NAN;
    return 0;
}
